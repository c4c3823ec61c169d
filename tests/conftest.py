"""Fixtures shared by every test directory."""

from __future__ import annotations

import multiprocessing
import threading

import pytest


@pytest.fixture
def forked_result():
    """run(target, *args, what=...) runs target(*args, queue) in a forked child and returns
    what it put on the queue; the test fails if nothing comes back (the child hung) or the
    child does not exit cleanly. Skips where there is no fork."""
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")

    def run(target, *args, what="the forked child"):
        ctx = multiprocessing.get_context("fork")
        queue = ctx.Queue()
        child = ctx.Process(target=target, args=(*args, queue))
        child.start()
        try:  # read before joining: the child cannot exit until what it put has left the pipe
            got = queue.get(timeout=300)
        except Exception:  # noqa: BLE001 - queue.Empty: nothing came back
            child.kill()
            pytest.fail(f"{what} hung")
        child.join(timeout=60)
        assert child.exitcode == 0
        return got

    return run


@pytest.fixture
def run_in_threads():
    """run(*functions, what=...) calls each function on a Python thread of its own, all at
    once, and waits for them; the test fails if one is still running after 300 s."""
    def run(*functions, what="a thread"):
        workers = [threading.Thread(target=f) for f in functions]
        for w in workers:
            w.start()
        for w in workers:
            w.join(timeout=300)
        if any(w.is_alive() for w in workers):
            pytest.fail(f"{what} hung")

    return run
