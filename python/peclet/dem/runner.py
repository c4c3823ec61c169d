"""``peclet.dem.run``: many steps in C++, a Python callback now and then, a progress bar.

A Python loop around ``sim.step(dt)`` pays the interpreter on every step; ``run`` instead
hands chunks of steps to ``Simulation.run`` (a C++ loop with the GIL released) and comes
back to Python only to sample. The chunk is the sampling interval ``every``, so a run of
10 000 steps sampled every 100 is 100 calls into C++.

Moving walls are the exception: ``set_wall_transform`` and ``set_wall_velocity`` must be
called before every step, so a ``before_step`` hook forces chunks of one step. That costs
one Python call per step (a few microseconds: negligible beside a step of a bed of
thousands of grains, noticeable for a few hundred). A wall whose motion is a body of
revolution turning in place (a drum) needs no hook: give it a velocity once.
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple

from peclet._validate import finite_float, whole_number
from peclet.dem._simulation import StepError, refused_in_run

__all__ = ["run", "RunStats"]


class RunStats(NamedTuple):
    steps: int               # steps taken (fewer than asked if a callback stopped the run)
    seconds: float           # wall-clock time, callbacks included
    steps_per_second: float
    stopped_early: bool


def _progress_bar(total: int, enabled: bool, desc: str | None):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is optional: no bar without it
        return None
    return tqdm(total=total, unit="step", desc=desc, dynamic_ncols=True, leave=True)


def run(sim, n_steps: int, dt: float | None = None, every: int = 100,
        callback: Callable | None = None, progress: bool = True,
        before_step: Callable | None = None, desc: str | None = None) -> RunStats:
    """Advance ``sim`` by ``n_steps`` steps of ``dt`` (default: ``sim.set_dt``'s).

    Parameters
    ----------
    every:
        Sampling interval: ``callback(sim, i)`` is called after step ``i`` for
        ``i = every, 2 every, ...`` up to ``n_steps`` (``i`` counts the steps of this call;
        a final partial interval calls nothing). If it returns ``False`` the run stops.
    callback:
        Optional sampler, e.g. a :class:`~peclet.dem.analysis.WallLoadRecorder`.
    progress:
        Show a tqdm bar with steps/s (updated once per chunk); False, or tqdm not
        installed, shows nothing.
    before_step:
        Optional ``before_step(sim, i)`` called before step ``i`` (0-based), e.g. to set
        a wall's transform and velocity. It forces one step per call into C++ (see the
        module notes for the cost).

    Returns a :class:`RunStats`. A :class:`~peclet.dem.StepError` propagates with the
    state of the last good step (the steps before it are kept).
    """
    n = whole_number("n_steps", n_steps, minimum=0)
    k = whole_number("every", every, minimum=1)
    d = sim.get_dt() if dt is None else finite_float("dt", dt, minimum=0.0, strict_minimum=True)
    if not d > 0:
        raise ValueError("run() needs a time step: pass dt or call sim.set_dt first")
    for name, f in (("callback", callback), ("before_step", before_step)):
        if f is not None and not callable(f):
            raise TypeError(f"{name} must be callable, got {type(f).__name__}")

    bar = _progress_bar(n, bool(progress), desc)
    done = 0
    stopped = False
    committed_before = sim.stats()["steps"]
    t0 = time.perf_counter()
    try:
        while done < n:
            chunk = min(k - done % k, n - done)
            try:
                if before_step is None:
                    sim._run_steps(chunk, d)
                else:
                    for j in range(chunk):
                        before_step(sim, done + j)
                        sim._run_steps(1, d)
            except StepError as e:  # numbered within this run
                refused = sim.stats()["steps"] - committed_before
                if bar is not None:
                    bar.update(refused - done)
                raise refused_in_run(refused, n, e) from None
            done += chunk
            if bar is not None:
                bar.update(chunk)
                elapsed = time.perf_counter() - t0
                if elapsed > 0:
                    bar.set_postfix_str(f"{1000.0 * elapsed / done:.2f} ms/step", refresh=False)
            if callback is not None and done % k == 0 and callback(sim, done) is False:
                stopped = True
                break
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - t0
    return RunStats(done, seconds, done / seconds if seconds > 0 else float("inf"), stopped)
