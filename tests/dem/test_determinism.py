"""The determinism contract: same build, same inputs, the same bits at every thread count.

Each run is summarised by a sha256 over the positions, velocities, spins and orientations
and the last step's wall forces and torques (peclet.dem.state_digest). The page's Step 7
column (shortened: 100 settling + 100 stirring steps) is run at 1, 2, 3 and 4 threads in
this process through set_num_threads and twice at one thread; fresh interpreters whose
thread count comes from OMP_NUM_THREADS (1 to 4, capped at the cores) run 50 + 50 steps; a fully periodic box does the same for contacts
across periodic faces. See docs/determinism.md.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import peclet
from dem_scenes import column_digest_run, periodic_box_scene
from peclet.dem import state_digest

SETTLE, STIR = 100, 100
CHILD_SETTLE, CHILD_STIR = 50, 50  # shorter: each child pays for its own start-up
THREADS = (1, 2, 3, 4)
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def reference():
    """The one-thread digest of the reduced column."""
    return column_digest_run(1, SETTLE, STIR)


def test_column_repeats_bit_for_bit(reference):
    assert column_digest_run(1, SETTLE, STIR) == reference


@pytest.mark.parametrize("threads", THREADS[1:])
def test_column_identical_at_every_thread_count(reference, threads):
    assert column_digest_run(threads, SETTLE, STIR) == reference, \
        f"{threads} threads diverge from 1 thread"


_CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import dem_scenes
    from peclet import dem
    print("RESULT " + json.dumps({
        "digest": dem_scenes.column_digest_run(None, int(sys.argv[2]), int(sys.argv[3])),
        "default_threads": dem.Simulation(1).num_threads,
    }))
""")


def _child_env(threads: int) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_PROC_BIND="false")
    # the child must import the same build of peclet as this process
    roots = [os.path.dirname(os.path.dirname(os.path.abspath(peclet.__file__)))]
    if env.get("PYTHONPATH"):
        roots.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(roots)
    return env


@pytest.fixture(scope="module")
def child_runs():
    import json
    out = {}
    for threads in THREADS:
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(HERE), str(CHILD_SETTLE), str(CHILD_STIR)],
                              env=_child_env(threads), capture_output=True, text=True, timeout=600)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        assert proc.returncode == 0 and lines, f"child with OMP_NUM_THREADS={threads} failed:\n{proc.stderr}"
        out[threads] = json.loads(lines[-1][len("RESULT "):])
    return out


@pytest.mark.slow   # interpreters that each build and run the column; the in-process thread counts are fast
def test_column_identical_in_subprocesses_with_omp_num_threads(child_runs):
    reference = column_digest_run(1, CHILD_SETTLE, CHILD_STIR)
    digests = {t: r["digest"] for t, r in child_runs.items()}
    assert all(d == reference for d in digests.values()), \
        "digest per OMP_NUM_THREADS: " + ", ".join(f"{t}: {d[:12]}" for t, d in digests.items()) + \
        f"; in-process 1 thread: {reference[:12]}"


@pytest.mark.slow   # the same interpreters
def test_default_thread_count_is_omp_num_threads_capped_at_cores(child_runs):
    if not peclet._peclet.has_openmp:
        pytest.skip("serial build: one thread whatever OMP_NUM_THREADS says")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    got = {t: r["default_threads"] for t, r in child_runs.items()}
    assert got == {t: min(t, cores) for t in THREADS}, f"default threads per OMP_NUM_THREADS: {got}, cores {cores}"


def test_periodic_box_identical_at_every_thread_count():
    digests = {}
    for threads in THREADS:
        sim = periodic_box_scene(threads)
        sim.run(150, 2e-3)
        assert sim.stats()["particle_contacts"] > 1000, "too few contacts to exercise the parallel sweeps"
        digests[threads] = state_digest(sim)
    sim = periodic_box_scene(1)
    sim.run(150, 2e-3)
    digests["1 again"] = state_digest(sim)
    assert len(set(digests.values())) == 1, ", ".join(f"{t}: {d[:12]}" for t, d in digests.items())


def test_large_box_identical_at_every_thread_count():
    # 10 648 grains, more than the other scenes, stored in shuffled order: the first
    # step's grains are far from cell order, the later steps' in it
    digests = {}
    for threads in THREADS:
        sim = periodic_box_scene(threads, n_side=22)
        order = np.random.default_rng(11).permutation(sim.num_particles)
        sim.set_positions(np.ascontiguousarray(sim.get_positions()[order]))
        sim.set_velocities(np.ascontiguousarray(sim.get_velocities()[order]))
        sim.run(20, 2e-3)
        digests[threads] = state_digest(sim)
    assert len(set(digests.values())) == 1, ", ".join(f"{t}: {d[:12]}" for t, d in digests.items())
