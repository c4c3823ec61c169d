"""Threaded evaluation of a scene around what a user may do: fork, and call from threads.

Outside a simulation's steps, kernels run on one crew of threads the process shares
(cpp/include/peclet/core/parallel.h). A forked child must be able to evaluate as its
parent did (libgomp's thread pool never came back in such a child), and two Python
threads evaluating at once must both finish. Every answer is checked against the same
evaluation on one thread.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import peclet
from peclet.core import geom

pytestmark = pytest.mark.skipif(not peclet.has_openmp or peclet.max_threads() < 2,
                                reason="evaluation runs on one thread here")


def _scene():
    b = geom.SceneBuilder()
    drum = b.add_leaf("cylinder", [4.0, 6.0])
    ball = b.add_leaf("sphere", [1.5], translation=(0.0, 2.0, 0.0))
    return b.compile(b.add_difference(drum, ball))


def _points(n, seed):
    return np.random.default_rng(seed).uniform(-8.0, 8.0, (n, 3)).astype(np.float32)


def _child_evaluates(points, queue):
    values, gradients = _scene().evaluate(points, threads=2)
    queue.put(values.tobytes() + gradients.tobytes())


def test_a_forked_child_evaluates_on_several_threads(forked_result):
    points = _points(50_000, 3)
    scene = _scene()
    scene.evaluate(points, threads=2)  # the parent's threads exist now
    expected = scene.evaluate(points, threads=1)
    got = forked_result(_child_evaluates, points, what="the forked child evaluating the scene")
    n = len(points)
    assert np.array_equal(np.frombuffer(got[: 4 * n], np.float32), expected[0])
    assert np.array_equal(np.frombuffer(got[4 * n :], np.float32).reshape(n, 3), expected[1])


def test_threads_evaluating_at_once_all_finish_with_the_serial_answer(run_in_threads):
    scene = _scene()
    batches = [_points(30_000, seed) for seed in range(4)]
    expected = [scene.distance(p, threads=1) for p in batches]
    got = [None] * len(batches)

    def run(k):
        for _ in range(5):
            got[k] = scene.distance(batches[k], threads=2)

    run_in_threads(*(functools.partial(run, k) for k in range(len(batches))), what="an evaluating thread")
    for g, e in zip(got, expected):
        assert np.array_equal(g, e)
