"""Every Python example of README.md and docs/*.md runs as written, so a doc example cannot
silently break.

Convention for the docs: a ```python block is an example, and runs. The blocks of one
file run in order in one namespace (a later block may use an earlier one's names), in a
fresh working directory, with warnings as errors (a warning a reader would see is a
failure here). A block that is deliberately not runnable starts with the line
``# not run: <why>``; shell commands go in ```sh blocks and output in plain ``` blocks,
which are not Python. Runs are scaled down: ``dem.run`` takes a hundredth of the steps
and samples ten times as often, so every callback still fires.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted((ROOT / "docs").glob("*.md"))
NOT_RUN = "# not run:"
_BLOCK = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```\s*$", re.S | re.M)


def python_blocks(path: Path) -> list[str]:
    """The runnable python blocks of a markdown file, in order; a marked block must say why."""
    blocks = []
    for lang, code in _BLOCK.findall(path.read_text(encoding="utf-8")):
        if lang not in ("python", "py"):
            continue
        first = code.lstrip().splitlines()[0] if code.strip() else ""
        if first.startswith(NOT_RUN):
            assert first[len(NOT_RUN):].strip(), f"{path.name}: '{NOT_RUN}' must say why"
            continue
        blocks.append(code)
    return blocks


def run_doc(path: Path, tmp_path, monkeypatch) -> dict:
    """Execute the file's blocks in order in one namespace (see the module notes)."""
    import matplotlib

    matplotlib.use("Agg")
    from peclet import dem

    real_run = dem.run

    def short_run(sim, n_steps, *args, every=100, log_every=None, **kwargs):
        if log_every is not None:
            kwargs["log_every"] = max(1, log_every // 10)
        return real_run(sim, max(1, n_steps // 100), *args, every=max(1, every // 10), **kwargs)

    monkeypatch.setattr(dem, "run", short_run)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": f"doc_{path.stem}"}
    for k, code in enumerate(python_blocks(path)):
        exec(compile(code, f"{path.name} (python block {k + 1})", "exec"), ns)   # noqa: S102 - our own docs
    return ns


def test_the_docs_have_examples_and_follow_the_convention():
    with_code = [p.name for p in DOCS if python_blocks(p)]
    assert {"toolkit.md", "geometry.md", "solver.md"} <= set(with_code)
    for p in DOCS:   # a fence must name its language, or say it is not code
        for lang, _ in _BLOCK.findall(p.read_text(encoding="utf-8")):
            assert lang in ("", "python", "py", "sh", "bash", "text", "cpp", "toml", "yaml"), (p.name, lang)


#: docs whose examples run many simulations (a sweep, a calibration): the slow tier
SLOW_DOCS = {"ensemble.md"}


@pytest.mark.parametrize("doc", [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW_DOCS else p
                                 for p in DOCS if p.name not in ("toolkit.md", "materials.md") and python_blocks(p)],
                         ids=lambda p: p.name)
def test_doc_examples_run(doc, tmp_path, monkeypatch):
    run_doc(doc, tmp_path, monkeypatch)


def test_toolkit_doc_examples_run(tmp_path, monkeypatch):
    ns = run_doc(ROOT / "docs" / "toolkit.md", tmp_path, monkeypatch)
    sim = ns["sim"]
    assert ns["later"].num_particles == sim.num_particles
    assert (tmp_path / "out" / "run.pvd").exists()
    assert len(ns["rec"]) > 0 and len(ns["peaks"]) > 0
    assert len(ns["log"]) > 0 and {"time", "kinetic_energy", "wall1_ty"} <= set(ns["log"].columns)
    assert len(ns["results"]) == 3 and all("height" in r or "error" in r for r in ns["results"])
    # the impeller's pose follows the time over every dem.run call with turn(), as the
    # page's does, instead of snapping back to the authored pose at the start of each call
    x, y, z, w = sim.get_wall_transform(ns["w_imp"])[1]
    angle = 2.0 * math.atan2(math.copysign(math.hypot(x, y, z), y), w)
    want = ns["OMEGA"] * sim.time
    assert abs(math.remainder(angle - want, 2 * math.pi)) < 1e-4, (angle, want)


def test_materials_doc_examples_run(tmp_path, monkeypatch, capsys):
    ns = run_doc(ROOT / "docs" / "materials.md", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "bonded contacts" in out and int(out.split(" bonded")[0].split()[-1]) > 0
    assert ns["poured"].not_inserted == 0 and len(ns["poured"].indices) == 200
    assert abs(ns["packing"].packing_fraction - 0.55) < 0.01


def test_readme_example_prints_what_its_comment_says(capsys):
    blocks = python_blocks(ROOT / "README.md")
    assert len(blocks) == 1
    exec(compile(blocks[0], "README.md", "exec"), {})   # noqa: S102 - our own documentation
    assert capsys.readouterr().out.strip() == "1.000"
