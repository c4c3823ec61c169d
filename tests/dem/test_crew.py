"""The threads a simulation keeps for its steps (the crew, cpp/include/peclet/core/parallel.h).

A simulation stepping on several threads keeps helper threads between steps. These tests
hold it to what a user may do around them: step two simulations at once from two Python
threads or beside a thread evaluating geometry, step on in a forked child, and step on
after a step was refused. In each case the state must be bit for bit what one thread
computes, and nothing may hang.
"""

from __future__ import annotations

import gc
import multiprocessing
import time

import numpy as np
import pytest

import peclet
from peclet import dem
from dem_scenes import column_digest_run, periodic_box_scene
from peclet.dem import state_digest

DT = 2e-3

pytestmark = pytest.mark.skipif(not peclet.has_openmp, reason="serial build: no threads to keep")


def test_two_simulations_stepping_at_once_from_two_threads(run_in_threads):
    reference = column_digest_run(1, 40, 40)
    digests = []

    def run():
        digests.append(column_digest_run(2, 40, 40))

    run_in_threads(run, run, what="a stepping thread")
    assert digests == [reference, reference]


def test_a_simulation_steps_while_another_thread_evaluates_geometry(run_in_threads):
    from peclet.core import geom
    b = geom.SceneBuilder()
    scene = b.compile(b.add_difference(b.add_leaf("cylinder", [4.0, 6.0]), b.add_leaf("sphere", [1.5])))
    points = np.random.default_rng(2).uniform(-8.0, 8.0, (40_000, 3)).astype(np.float32)
    expected_values = scene.distance(points, threads=1)
    reference = column_digest_run(1, 40, 40)
    got = {}

    def step():
        got["digest"] = column_digest_run(2, 40, 40)  # on the simulation's own threads

    def evaluate():
        got["values"] = [scene.distance(points, threads=2) for _ in range(20)]  # on the shared ones

    run_in_threads(step, evaluate)
    assert got["digest"] == reference
    assert all(np.array_equal(v, expected_values) for v in got["values"])


def _child_steps(sim, queue):
    sim.run(30, DT)
    queue.put(state_digest(sim))
    del sim  # joins the child's own threads
    gc.collect()


def _child_queries(sim, points, queue):
    queue.put(sim.wall_sdf_at(0, points).tobytes())


def _child_drops(sim):
    del sim  # the parent's threads are not in the child: nothing may wait for them
    gc.collect()


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork on this platform")
def test_a_forked_child_steps_on_with_its_own_threads():
    sim = periodic_box_scene(2)
    sim.run(10, DT)  # the parent's simulation has its threads now
    time.sleep(0.1)  # long enough for them to go to sleep
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    for target, args in ((_child_steps, (sim, queue)), (_child_drops, (sim,))):
        child = ctx.Process(target=target, args=args)
        child.start()
        child.join(timeout=300)
        if child.is_alive():
            child.kill()
            pytest.fail(f"the forked child hung in {target.__name__}")
        assert child.exitcode == 0, target.__name__
    expected = periodic_box_scene(1)
    expected.run(40, DT)
    assert queue.get(timeout=10) == state_digest(expected)
    sim.run(30, DT)  # and the parent's threads still serve it
    assert state_digest(sim) == state_digest(expected)


def test_a_forked_child_queries_a_wall_on_many_points(forked_result):
    from dem_scenes import column_scene
    sim, _, w_imp = column_scene(2)
    points = np.random.default_rng(5).uniform(-10.0, 10.0, (20_000, 3)).astype(np.float32)
    expected = sim.wall_sdf_at(0, points)  # on several threads in the parent first
    got = forked_result(_child_queries, sim, points, what="the forked child evaluating the wall")
    assert np.array_equal(np.frombuffer(got, np.float32), expected)


def test_a_refused_step_leaves_the_threads_serving():
    sims = {t: periodic_box_scene(t) for t in (1, 2)}
    for sim in sims.values():
        sim.run(10, DT)
        v = sim.get_velocities()
        bad = v.copy()
        bad[7] = (3e38, 0.0, 0.0)  # finite, but x + v dt is not
        sim.set_velocities(bad)
        with pytest.raises(dem.StepError, match="non-finite"):
            sim.step(10.0)
        sim.set_velocities(v)
        sim.run(20, DT)
    assert state_digest(sims[2]) == state_digest(sims[1])


def test_changing_the_thread_count_between_steps():
    sim, reference = periodic_box_scene(1), periodic_box_scene(1)
    for threads in (2, 3, 1, 4, 2):
        sim.set_num_threads(threads)
        sim.run(5, DT)
    reference.run(25, DT)
    assert np.array_equal(sim.get_positions(), reference.get_positions())
    assert state_digest(sim) == state_digest(reference)
