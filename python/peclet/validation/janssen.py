"""Case 4: the Janssen effect, the base pressure of a tall narrow column saturating.

Law (Janssen, Z. Vereins Dtsch. Ing. 39 (1895) 1045; in the form used by Vanel &
Clement, Eur. Phys. J. B 11 (1999) 525 and by Landry, Grest, Silbert & Plimpton, Phys.
Rev. E 67 (2003) 041303): with wall friction fully mobilised and a constant ratio K of
horizontal to vertical stress, the vertical stress at depth z in a column of diameter D
is sigma(z) = rho_b g lambda (1 - exp(-z / lambda)), with the saturation length

    lambda = D / (4 mu_w K).

The base carries the apparent mass M_a = M_sat (1 - exp(-M / M_sat)) of a filled mass M,
with M_sat = rho_b (pi D^2 / 4) lambda. K is not a universal constant; the band this case
accepts is K ~ 0.4-0.9, and lambda must scale as 1 / mu_w.

Protocol. Janssen's law holds where the wall friction is fully mobilised, and in a poured
column it is not: while it is built, the grains come to rest against the wall with the
friction they happen to have (here K came out 0.24-0.28, and the first column diameters
of fill rested almost wholly on the floor). The experiments mobilise it on purpose:
Vanel & Clement (1999) displace the bottom slightly relative to the filled column before
reading the apparent mass, and Ovarlez, Fond & Clement, Phys. Rev. E 67 (2003) 060302,
move the column at a slow constant speed and read it in the steady regime. DEM studies
displace the piston at a constant rate, quasi-statically ("Discrete element simulations
of floor pressure due to a granular material", NJIT, web.njit.edu/~sac3/Granular.html).
So here, after each batch, the floor is lowered slowly (``lower_speed``, by
``lower_depth``) and M_a is the floor force averaged over the second half of the lowering,
when the column slides down the wall at the floor's speed.

Set-up: a tube of radius R (wall friction mu_w) on a separate flat floor, filled in
batches of grains (d = 1, radii within +-10 %) rained in above the bed, each batch left
to settle and then lowered with the floor as above (``get_wall_force`` on the floor gives
M_a). The filled mass M and the bed height give rho_b. The fit of M_a(M) gives M_sat,
hence lambda = M_sat / (rho_b pi R^2) and K = D / (4 mu_w lambda). While the floor moves
the ratio of the side wall's friction to its normal force is the friction the wall
mobilises (``wall_mobilisation``, as a fraction of mu_w): grains that roll along the wall
instead of sliding mobilise less than mu_w. After the last batch the column settles until
its fastest grain stays slower than 0.01 sqrt(g d) for 2 time units, and must then stay
at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from peclet.core import geom
from peclet.validation._common import (BULK_FRICTION, BULK_RESTITUTION, D, DT, G, ITERATIONS, RADIUS, add_wall,
                                       cylinder_lattice, line_fit, new_simulation, polydisperse_radii,
                                       set_grains, settle)

SOURCE = ("Janssen (1895); Vanel & Clement, Eur. Phys. J. B 11 (1999) 525; "
          "Landry, Grest, Silbert & Plimpton, Phys. Rev. E 67 (2003) 041303")

#: the band this case accepts for the Janssen ratio K
K_BAND = (0.4, 0.9)
#: lambda(mu_w_low) / lambda(mu_w_high) against mu_w_high / mu_w_low: agree within this
SCALING_TOL = 0.25
#: the saturated law must describe the data: rms residual of the fit / M_sat below this
FIT_TOL = 0.05
#: convergence: lambda at dt and dt/2 agree within this
DT_TOL = 0.15
#: a settled bed stays at rest: no grain faster than this (sqrt(g d)) over 2 time units
REST_SPEED = 0.05
#: the floor is lowered at this speed (sqrt(g d)) by this depth (d) after each batch: slow
#: enough to be quasi-static (half the speed changed K by 1.4 %), long enough for the
#: column to slide at the floor's speed over the second half (lowered by 0.05 d, the
#: test's column gave K = 0.93 and two other seeds 0.81-0.82; by 0.1 d it gives 0.82)
LOWER_SPEED = 0.02
LOWER_DEPTH = 0.1

RADIUS_SPREAD = 0.10


@dataclass
class JanssenRun:
    wall_friction: float
    dt: float
    column_radius: float
    filled_mass: np.ndarray     # M after each batch
    apparent_mass: np.ndarray   # M_a = floor force / g while the floor is lowered
    heights: np.ndarray         # bed height above the floor after each batch
    rho_b: float
    m_sat: float
    saturation_length: float    # lambda
    K: float
    fit_rms: float              # rms residual of the fit / M_sat
    weight_check: float         # (floor + side wall vertical force) / weight, at rest at the end
    seconds: float
    settle_times: np.ndarray    # per batch, to 95 % of the grains below 0.01 sqrt(g d)
    rest_time: float            # after the last batch, to 2 time units with no grain above 0.01 sqrt(g d)
    max_overlap: float          # largest overlap at the end, in d
    rest_speed: float           # fastest grain over 2 time units once the column is at rest
    wall_mobilisation: np.ndarray  # per batch: side wall friction / normal force / mu_w, floor moving


def fit_saturation(M, Ma) -> tuple[float, float]:
    """Least-squares M_sat of M_a = M_sat (1 - exp(-M / M_sat)); returns (M_sat, rms)."""
    M = np.asarray(M, float)
    Ma = np.asarray(Ma, float)

    def sse(ms):
        return float(((Ma - ms * (1.0 - np.exp(-M / ms))) ** 2).sum())

    lo, hi = math.log(max(Ma.max(), 1e-9) * 0.5), math.log(max(Ma.max(), 1e-9) * 1.0e3)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    for _ in range(200):
        if sse(math.exp(c)) < sse(math.exp(d)):
            b = d
        else:
            a = c
        c, d = b - g * (b - a), a + g * (b - a)
    ms = math.exp(0.5 * (a + b))
    return ms, math.sqrt(sse(ms) / len(M))


def fill_column(wall_friction: float, *, column_radius: float = 4.0, fill_height: float = 30.0,
                batch_height: float = 3.0, dt: float = DT, grain_friction: float = BULK_FRICTION,
                seed: int = 5, threads: int | None = None, iterations=ITERATIONS,
                lower_speed: float = LOWER_SPEED, lower_depth: float = LOWER_DEPTH) -> JanssenRun:
    """Fill the column batch by batch; after each batch lower the floor and record M_a."""
    import time as _time
    t0 = _time.time()
    rng = np.random.default_rng(seed)
    R = column_radius
    H = fill_height + 4 * batch_height + 10.0
    # room below the floor, which goes down by lower_depth per batch (a batch settles to
    # about 0.6 of its height, so there are about 1.6 fill_height / batch_height of them)
    room = 2.0 + (math.ceil(fill_height / batch_height) + 2) * lower_depth
    sim = new_simulation(int(3 * math.pi * R * R * H), (-R - 2.0, -room, -R - 2.0),
                         (R + 2.0, H + 5.0, R + 2.0), threads=threads, friction=grain_friction, iterations=iterations)
    bf = geom.SceneBuilder()
    floor_root = bf.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    w_floor = add_wall(sim, bf, floor_root, invert=False, restitution=BULK_RESTITUTION, friction=grain_friction)
    bs = geom.SceneBuilder()
    tube = bs.add_leaf("hollow_cylinder", [R + 1.0, H + 2.0, 1.0], translation=[0.0, 0.5 * H, 0.0])
    w_side = add_wall(sim, bs, tube, invert=False, restitution=BULK_RESTITUTION, friction=wall_friction)

    spacing = 1.12 * D
    p = np.zeros((0, 3))
    r = np.zeros(0, np.float32)
    Ms, Mas, hs, t_settle, mobilised = [], [], [], [], []
    y_floor, top = 0.0, 0.0
    n_lower = max(2, int(round(lower_depth / lower_speed / dt)))
    while top - y_floor < fill_height - 1e-9:
        layer = cylinder_lattice(R, top + 0.5, top + 0.5 + batch_height * 1.6, spacing, rng)
        p = np.concatenate([np.asarray(sim.get_positions(), float).reshape(-1, 3), layer])
        r = np.concatenate([r, polydisperse_radii(len(layer), RADIUS_SPREAD, rng)])
        set_grains(sim, p, r)
        t_settle.append(settle(sim, dt, max_time=20.0, min_time=3.0, speed=0.01))
        # lower the floor (geometry and surface velocity from the same speed); read the
        # loads over the second half, when the column slides at the floor's speed
        sim.set_wall_velocity(w_floor, (0.0, -lower_speed, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        fy_floor, wall_t, wall_n, n_avg = 0.0, 0.0, 0.0, 0
        for k in range(n_lower):
            y_floor -= lower_speed * dt
            sim.set_wall_transform(w_floor, (0.0, y_floor, 0.0), (0.0, 0.0, 0.0, 1.0))
            sim.step(dt)
            if 2 * k >= n_lower:
                fy_floor += -float(sim.get_wall_force(w_floor)[1])
                c = sim.get_contacts()
                on_side = c.wall == w_side
                wall_t += float(c.force_tangential[on_side, 1].sum())
                wall_n += float(c.force_normal[on_side].sum())
                n_avg += 1
        sim.set_wall_velocity(w_floor, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        q = np.asarray(sim.get_positions())
        mass = float((1.0 / np.asarray(sim.get_inv_mass(), float)).sum())
        rr = np.hypot(q[:, 0], q[:, 2])
        top = float(np.mean(q[rr < R - 1.0, 1][np.argsort(q[rr < R - 1.0, 1])[-max(5, len(q) // 50):]])) + RADIUS
        Ms.append(mass)
        Mas.append(fy_floor / n_avg / G)
        hs.append(top - y_floor)
        mobilised.append(wall_t / wall_n / wall_friction if wall_n > 0 else math.nan)
    # at rest: the fastest grain below 0.01 sqrt(g d) for a whole window of 2 time units
    # (a surface grain held in a groove by two contacts rolls along it, slowly, and one on a
    # perch rolls off: settle() alone can stop while one of them is passing through rest);
    # then floor and wall carry the weight, and no grain moves over the next 2 time units
    t_rest, window = 0.0, int(round(2.0 / dt / 10))
    while t_rest < 40.0:
        fastest = 0.0
        for _ in range(window):
            sim.run(10, dt)
            fastest = max(fastest, float(np.linalg.norm(np.asarray(sim.get_velocities()), axis=1).max()))
        t_rest += 10 * window * dt
        if fastest < 0.01:
            break
    fy_floor, fy_side, n_avg = 0.0, 0.0, 50
    for _ in range(n_avg):
        sim.step(dt)
        fy_floor += -float(sim.get_wall_force(w_floor)[1])
        fy_side += -float(sim.get_wall_force(w_side)[1])
    weight_check = (fy_floor + fy_side) / n_avg / (mass * G)
    rest_speed = 0.0
    for _ in range(window):
        sim.run(10, dt)
        rest_speed = max(rest_speed, float(np.linalg.norm(np.asarray(sim.get_velocities()), axis=1).max()))
    Ms_a, Mas_a, hs_a = np.asarray(Ms), np.asarray(Mas), np.asarray(hs)
    rho_b = line_fit(hs_a, Ms_a).slope / (math.pi * R * R)
    m_sat, rms = fit_saturation(Ms_a, Mas_a)
    lam = m_sat / (rho_b * math.pi * R * R)
    K = 2.0 * R / (4.0 * wall_friction * lam)
    return JanssenRun(wall_friction, dt, R, Ms_a, Mas_a, hs_a, rho_b, m_sat, lam, K, rms / m_sat,
                      weight_check, _time.time() - t0, np.asarray(t_settle), t_rest, sim.max_overlap() / D,
                      rest_speed, np.asarray(mobilised))
