"""``peclet.dem.run``: many steps in C++, a Python callback now and then, a progress bar.

A Python loop around ``sim.step(dt)`` pays the interpreter on every step; ``run`` instead
hands chunks of steps to ``Simulation.run`` (a C++ loop with the GIL released) and comes
back to Python only to sample. The chunk ends at the next sample of the callback
(``every``) or of the log (``log_every``), so a run of 10 000 steps sampled every 100 is
100 calls into C++.

Moving walls are the exception: ``set_wall_transform`` and ``set_wall_velocity`` must be
called before every step, so a ``before_step`` hook forces chunks of one step. That costs
one Python call per step: negligible beside a step of a bed of thousands of grains,
noticeable for a few hundred. A wall whose motion is a body of
revolution turning in place (a drum) needs no hook: give it a velocity once. The hook's
``i`` counts the steps of this call; a pose that must carry on across calls is a
function of ``sim.time``.

At each sample ``run`` also looks at the last step's contact-search reach and warns once
if grains move too far per step (``peclet.dem.StepSizeWarning``, ``_advice.py``).

The progress bar is tqdm's: its widget in a Jupyter kernel that has ipywidgets (``make
lab`` installs them), its text bar everywhere else, a kernel without ipywidgets included
(where ``tqdm.auto`` would warn and fall back to the same text bar).
"""

from __future__ import annotations

import sys
import time
from typing import Callable, NamedTuple

from peclet._validate import finite_float, whole_number
from peclet.dem import _advice
from peclet.dem._simulation import StepError, refused_in_run

__all__ = ["run", "RunStats"]


class RunStats(NamedTuple):
    steps: int               # steps taken (fewer than asked if a callback stopped the run)
    seconds: float           # wall-clock time, callbacks included
    steps_per_second: float
    stopped_early: bool


def _in_jupyter_kernel() -> bool:
    """A Jupyter kernel (notebook, lab, VS Code) rather than a terminal, IPython or a Qt console."""
    if "ipykernel.zmqshell" not in sys.modules:
        return False
    shell = sys.modules["IPython"].get_ipython() if "IPython" in sys.modules else None
    return shell is not None and "qt" not in type(shell).__name__.lower()


def _bar_class():
    """The tqdm bar for where this runs, or None without tqdm."""
    try:
        from tqdm import tqdm as text_bar
    except ImportError:  # tqdm is optional: no bar without it
        return None
    if _in_jupyter_kernel():
        try:
            from tqdm.notebook import IProgress, tqdm as widget_bar
        except ImportError:
            return text_bar
        if IProgress is not None:  # ipywidgets is there
            return widget_bar
    return text_bar


def _progress_bar(total: int, enabled: bool, desc: str | None):
    bar = _bar_class() if enabled else None
    if bar is None:
        return None
    return bar(total=total, unit="step", desc=desc, dynamic_ncols=True, leave=True)


def run(sim, n_steps: int, dt: float | None = None, every: int = 100,
        callback: Callable | None = None, progress: bool = True,
        before_step: Callable | None = None, desc: str | None = None, *,
        log=None, log_every: int | None = None, log_columns=None) -> RunStats:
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
        Optional ``before_step(sim, i)`` called before step ``i`` (0-based, counted in
        this call), e.g. to set a wall's transform and velocity: derive a pose from
        ``sim.time``, which carries on across calls. It forces one step per call into C++
        (see the module notes for the cost).
    log:
        Optional path of a run log (``.csv`` or ``.parquet``): a row of scalars after
        every ``log_every`` steps (default: ``every``), columns ``log_columns`` (default:
        all; see :mod:`peclet.dem.runlog`). Read it back with :func:`peclet.dem.read_log`.

    Returns a :class:`RunStats`. A :class:`~peclet.dem.StepError` propagates with the
    state of the last good step (the steps before it are kept, and so are the log's rows).
    """
    n = whole_number("n_steps", n_steps, minimum=0)
    k = whole_number("every", every, minimum=1)
    d = sim.get_dt() if dt is None else finite_float("dt", dt, minimum=0.0, strict_minimum=True)
    if not d > 0:
        raise ValueError("run() needs a time step: pass dt or call sim.set_dt first")
    for name, f in (("callback", callback), ("before_step", before_step)):
        if f is not None and not callable(f):
            raise TypeError(f"{name} must be callable, got {type(f).__name__}")
    if log is None and (log_every is not None or log_columns is not None):
        raise ValueError("log_every and log_columns need a log: pass log=path")
    k_log = k if log_every is None else whole_number("log_every", log_every, minimum=1)
    if log is not None:
        from peclet.dem.runlog import RunLog
        run_log = RunLog(log, log_columns)
    else:
        run_log = None

    bar = _progress_bar(n, bool(progress) and getattr(sim, "rank", 0) == 0, desc)  # over MPI: rank 0's
    done = 0
    stopped = False
    committed_before = sim.stats()["steps"]
    t0 = time.perf_counter()
    try:
        while done < n:
            chunk = min(k - done % k, n - done)
            if run_log is not None:
                chunk = min(chunk, k_log - done % k_log)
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
            if run_log is not None and done % k_log == 0:
                run_log.sample(sim)
            if done % k == 0 or done == n:
                _advice.check_step_size(sim, d)
            if callback is not None and done % k == 0 and callback(sim, done) is False:
                stopped = True
                break
    finally:
        if bar is not None:
            bar.close()
        if run_log is not None:
            run_log.close()
    seconds = time.perf_counter() - t0
    return RunStats(done, seconds, done / seconds if seconds > 0 else float("inf"), stopped)
