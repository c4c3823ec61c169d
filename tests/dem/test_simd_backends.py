"""The determinism contract across builds: SSE2 and AVX2 lanes compute the same bits.

The solver's eight-lane kernels are one AVX register or two SSE2 halves, chosen when the
library is configured (PECLET_SIMD). Every lane operation is a correctly rounded IEEE
operation in both, so the two builds must agree bit for bit. This test configures and
builds the other backend from this checkout into a temporary directory, runs the same
scenes there in a fresh interpreter and compares state digests with the installed build:
the reduced page column (walls, a turning impeller, friction, restitution) and a periodic
box with rolling resistance. It needs CMake and Ninja (requirements-dev.txt) and a minute
or two of building.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import peclet
from dem_scenes import column_digest_run, periodic_box_scene
from peclet.dem import state_digest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SETTLE, STIR, BOX_STEPS = 50, 50, 100

pytestmark = pytest.mark.slow


def _cpu_has_avx2() -> bool:
    try:
        return any(line.startswith("flags") and " avx2" in line for line in open("/proc/cpuinfo"))
    except OSError:
        return False


def _other_backend() -> str | None:
    if peclet.simd == "avx2":
        return "SSE2"
    if peclet.simd == "sse2" and _cpu_has_avx2():
        return "AVX2"
    return None


def _tool(name: str) -> str:
    beside = Path(sys.executable).parent / name
    found = str(beside) if beside.exists() else shutil.which(name)
    if not found:
        pytest.skip(f"{name} is not installed")
    return found


def _scenes(threads):
    """Digests of this process's build: the column, and the periodic box with rolling."""
    box = periodic_box_scene(threads)
    box.set_rolling_friction(0.05)
    box.run(BOX_STEPS, 2e-3)
    return {"column": column_digest_run(threads, SETTLE, STIR), "rolling box": state_digest(box)}


_CHILD = textwrap.dedent("""
    import json, sys
    sys.path[:0] = [sys.argv[1], sys.argv[2]]
    import peclet, test_simd_backends
    print("RESULT " + json.dumps({"simd": peclet.simd, "digests": test_simd_backends._scenes(int(sys.argv[3]))}))
""")


@pytest.fixture(scope="module")
def other_build(tmp_path_factory):
    backend = _other_backend()
    if backend is None:
        pytest.skip(f"no second backend to compare on this machine (installed: {peclet.simd})")
    import pybind11

    build = tmp_path_factory.mktemp("simd-build")
    configure = [
        _tool("cmake"), "-S", str(REPO), "-B", str(build), "-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={_tool('ninja')}",
        "-DCMAKE_BUILD_TYPE=Release", "-DSKBUILD_PROJECT_NAME=peclet", f"-DSKBUILD_PROJECT_VERSION={peclet.__version__}",
        f"-DPython_EXECUTABLE={sys.executable}", f"-Dpybind11_DIR={pybind11.get_cmake_dir()}", f"-DPECLET_SIMD={backend}",
    ]
    for cmd in (configure, [_tool("cmake"), "--build", str(build)]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
        assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    stage = build / "stage"
    shutil.copytree(REPO / "python" / "peclet", stage / "peclet")
    for so in build.glob("_peclet*"):
        shutil.copy2(so, stage / "peclet" / so.name)
    return backend.lower(), stage


@pytest.mark.parametrize("threads", (1, 2))
def test_other_backend_computes_the_same_bits(other_build, threads):
    backend, stage = other_build
    env = dict(os.environ, OMP_PROC_BIND="false")
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(stage), str(HERE), str(threads)],
                          env=env, capture_output=True, text=True, timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, f"the {backend} build failed to run:\n{proc.stderr[-3000:]}"
    other = json.loads(lines[-1][len("RESULT "):])
    assert other["simd"] == backend, f"asked for {backend}, the build reports {other['simd']}"
    mine = _scenes(threads)
    assert other["digests"] == mine, (
        f"{peclet.simd} and {backend} builds diverge at {threads} threads: "
        + ", ".join(f"{k}: {mine[k][:12]} vs {other['digests'][k][:12]}" for k in mine))
