"""Helpers shared by the validation cases: units, quaternions, walls, packing, fits."""

from __future__ import annotations

import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from peclet import dem
from peclet.dem import analysis
from peclet.builders import quat_about, quat_mul, rotate
from peclet.core import geom

# Every case except the mixer (which keeps the stirred-column page's units) is written in
# grain units: lengths in mean grain diameters d, gravity g = 1, so times are in
# sqrt(d / g) and speeds in sqrt(g d). A grain of diameter d has unit mass, so the
# particle density is rho_p = 6 / pi per d^3. The stirred-column page runs with
# r = 0.4, g = 9.81 and dt = 2e-3, which is dt = 0.0070 sqrt(d / g) in these units; the
# cases use DT = 0.01 and check convergence at DT / 2.
D = 1.0
RADIUS = 0.5 * D
G = 1.0
DT = 0.01
RHO_P = 6.0 / math.pi  # mass per d^3 of a unit-mass grain of diameter d

#: grain-grain and grain-wall material of the bulk cases: the stirred-column page's
BULK_RESTITUTION = 0.2
BULK_FRICTION = 0.5
ITERATIONS = (4, 4)


# quaternion helpers (x, y, z, w), shared with the builders
qaxis = quat_about
qmul = quat_mul
qrot = rotate


def add_wall(sim: dem.Simulation, builder: geom.SceneBuilder, root: int, *, invert: bool,
             restitution: float, friction: float) -> int:
    """Hand a SceneBuilder tree to the simulation as one analytic wall."""
    ni, nr, _, _ = builder.encode()
    return sim.add_analytic_wall(np.asarray(ni, np.int32), np.asarray(nr, np.float32), root, invert,
                                 restitution, friction)


def new_simulation(capacity: int, lo, hi, *, threads: int | None = None, gravity: float = G,
                   restitution: float = BULK_RESTITUTION, friction: float = BULK_FRICTION,
                   tangential_restitution: float = 0.0, rolling_friction: float = 0.0,
                   iterations=ITERATIONS, periodic=(False, False, False)) -> dem.Simulation:
    """A Simulation in grain units with gravity along -y and the given grain material."""
    sim = dem.Simulation(capacity)
    if threads is not None:
        sim.set_num_threads(threads)
    sim.set_domain(lo, hi)
    sim.enable_periodicity(*periodic)
    sim.set_gravity(0.0, -gravity, 0.0)
    sim.set_sphere_shape(RADIUS)
    sim.set_global_scale(1.0)
    sim.set_material_params(restitution, tangential_restitution, friction)
    sim.set_rolling_friction(rolling_friction)
    sim.set_solver_iterations(*iterations)
    return sim


def set_grains(sim: dem.Simulation, positions, radii=None) -> None:
    """Positions (N, 3), and radii with masses of one density (unit mass at r = RADIUS).

    ``set_positions`` with a new N resets every per-grain value, so radii and masses are
    set again every time the count changes.
    """
    p = np.ascontiguousarray(np.asarray(positions, np.float32))
    sim.set_positions(p)
    if radii is None:
        sim.set_inv_mass(np.ones(len(p), np.float32))   # said, not left to the default
        return
    r = np.ascontiguousarray(np.asarray(radii, np.float32))
    sim.set_radii(r)
    sim.set_inv_mass(np.ascontiguousarray(((RADIUS / r) ** 3).astype(np.float32)))


def polydisperse_radii(n: int, spread: float, rng: np.random.Generator) -> np.ndarray:
    """Radii uniform in RADIUS * [1 - spread, 1 + spread] (their mean diameter is D)."""
    if spread <= 0:
        return np.full(n, RADIUS, np.float32)
    return (RADIUS * rng.uniform(1.0 - spread, 1.0 + spread, n)).astype(np.float32)


def cylinder_lattice(radius: float, y0: float, y1: float, spacing: float, rng: np.random.Generator,
                     jitter: float = 0.02, centre=(0.0, 0.0)) -> np.ndarray:
    """Cubic lattice points with centres in a y-axis cylinder (clearance: half a spacing)."""
    xs = np.arange(-radius + 0.5 * spacing, radius - 0.5 * spacing + 1e-9, spacing)
    ys = np.arange(y0 + 0.5 * spacing, y1 - 0.5 * spacing + 1e-9, spacing)
    X, Y, Z = np.meshgrid(xs, ys, xs, indexing="ij")
    p = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    p = p[np.hypot(p[:, 0], p[:, 2]) <= radius - 0.5 * spacing]
    p = p + rng.normal(0.0, jitter, p.shape)
    p[:, 0] += centre[0]
    p[:, 2] += centre[1]
    return p


def settle(sim: dem.Simulation, dt: float, *, max_time: float, check_every: float = 1.0,
           speed: float = 0.01, min_time: float = 0.0) -> float:
    """Run until 95 % of the free grains are slower than ``speed`` (sqrt(g d)), or max_time.

    A percentile, not the maximum (nor the rms): in this solver a settled bed keeps a few grains whose
    velocity grows while the position pass holds them in place (see the Janssen case and
    ISSUES.md), so the fastest grain is not a measure of rest. Returns the time spent.
    """
    t = 0.0
    n = max(1, int(round(check_every / dt)))
    im = np.asarray(sim.get_inv_mass())
    free = im > 0
    while t < max_time:
        sim.run(n, dt)
        t += n * dt
        v = np.asarray(sim.get_velocities())[free]
        if t >= min_time and (len(v) == 0 or float(np.percentile(np.linalg.norm(v, axis=1), 95.0)) < speed):
            break
    return t


@dataclass
class LineFit:
    slope: float
    intercept: float
    slope_err: float
    intercept_err: float


def line_fit(x, y) -> LineFit:
    """Least-squares line y = slope x + intercept with standard errors."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    A = np.column_stack([x, np.ones_like(x)])
    coef, res, _, _ = np.linalg.lstsq(A, y, rcond=None)
    n = len(x)
    if n > 2:
        s2 = float(((y - A @ coef) ** 2).sum()) / (n - 2)
        cov = s2 * np.linalg.inv(A.T @ A)
        err = np.sqrt(np.diag(cov))
    else:
        err = np.array([np.nan, np.nan])
    return LineFit(float(coef[0]), float(coef[1]), float(err[0]), float(err[1]))


def lacey_index(tracer: np.ndarray, bins: np.ndarray, n_bins: int, min_per_bin: int = 20):
    """Lacey's index (peclet.dem.analysis.lacey_index) over fixed bins, from a bin index
    per grain: ``tracer`` bool per grain, ``bins`` its bin. Bins with fewer than
    ``min_per_bin`` grains are left out. Returns (M, bins used, mean grains per bin)."""
    n = np.bincount(bins, minlength=n_bins)
    k = np.bincount(bins, weights=tracer.astype(float), minlength=n_bins)
    used = n >= min_per_bin
    return (analysis.lacey_index(n, k, float(tracer.mean()), min_per_bin), int(used.sum()),
            float(n[used].mean()))


def side_by_side(function, calls, processes: int | None = None) -> list:
    """``[function(**kw, threads=1) for kw in calls]``, the calls in ``processes`` processes
    (default: one per core) of one thread each.

    A validation case of a thousand grains keeps two threads poorly busy, and the results
    do not depend on the thread count (the determinism contract), so independent runs
    side by side give the same numbers sooner. ``function`` must be importable (a
    module-level function of a case module). The processes are spawned, not forked (a
    parent holding a crew of threads must not be copied), so a script calling this must
    do so under ``if __name__ == "__main__":``.
    """
    calls = [dict(kw, threads=1) for kw in calls]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    n = max(1, min(processes or cores, len(calls)))
    if n == 1:
        return [function(**kw) for kw in calls]
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(function, **kw) for kw in calls]
        return [f.result() for f in futures]
