"""Case 5: a rotating drum, its flow regime against the Froude number.

What is published (Mellmann, Powder Technol. 118 (2001) 251): with
Fr = omega^2 R / g, a partly filled drum passes from slumping (Fr ~ 1e-5 - 1e-3) to
rolling (1e-4 - 1e-2), cascading (1e-3 - 0.1), cataracting (0.1 - 1) and centrifuging
(Fr >= 1). The ranges overlap and depend on the fill and the wall friction. The
pass criteria here: no centrifuging below Fr ~ 0.5-1, the dynamic angle of
repose rises with Fr through the rolling range, and the slumping-to-rolling transition
appears.

Set-up: a drum of inner radius R turning about z, axial length L with periodic ends (no
end walls), 35 % filled with grains of d = 1 (radii within +-10 %), the page's grain
material and a wall friction of 1.0 (a drum without lifters needs a grippy wall or the
bed slips as a whole). The drum is a body of revolution, so its wall never moves: it is
spun with set_wall_velocity alone (ang_vel along z about the axis). Each Fr continues
from the state left by the previous one.

Measured over a window after a transient: the dynamic angle of repose (a line fitted to
the free surface over the middle of the drum: in x bins of one d the top grain of each
z slice, median over slices), the fraction of grains flowing (moving faster than
0.05 sqrt(g d) relative to the drum's rigid rotation), the distance of the bed's centre
of mass from the axis over R, the fraction of grains in flight (more than 2 d above the
fitted surface), and the slip of the wall layer against the drum: at its contact points
(Coulomb friction with mu_w = 1 should hold them to the wall at low Fr) and at its centres
(which also counts the layer rolling, as spheres without rolling resistance do). Regimes are called by
fixed rules: centrifuging if the centre of mass is within 0.2 R of the axis;
cataracting if more than 2 % of the grains fly; slumping if at some moment fewer than
1 % of the grains flow (the bed rests between avalanches); else rolling (rolling and
cascading are one continuous flowing regime here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from peclet.core import geom
from peclet.validation._common import (BULK_FRICTION, BULK_RESTITUTION, D, DT, G, ITERATIONS, RADIUS, add_wall,
                                       line_fit, new_simulation, polydisperse_radii, qaxis, set_grains,
                                       settle, side_by_side)

SOURCE = "Mellmann, Powder Technol. 118 (2001) 251"

#: Mellmann's Fr ranges
MELLMANN = {"slumping": (1e-5, 1e-3), "rolling": (1e-4, 1e-2), "cascading": (1e-3, 1e-1),
            "cataracting": (1e-1, 1.0), "centrifuging": (1.0, math.inf)}
WALL_FRICTION = 1.0
FILL = 0.35
RADIUS_SPREAD = 0.10
#: regime rules
CENTRIFUGE_COM = 0.2
CATARACT_FLYING = 0.02
SPIN_UP_ANGLE = 0.8       # rad turned before the first measurement of a sweep
FLOW_SPEED = 0.05         # a grain flows if it moves this fast relative to the drum's rotation
SLUMP_FLOWING = 0.01      # slumping: at some moment fewer than 1 % of the grains flow
#: the dynamic angle must rise across the rolling range (Fr 1e-3 -> 1e-2) by at least this
MIN_RISE_DEG = 1.0
#: no centrifuging at or below this Fr (Mellmann: centrifuging from Fr ~ 1)
NO_CENTRIFUGE_BELOW = 0.5
#: no slip: mu_w = 1 exceeds tan(angle), so in the rolling regime the wall contacts must
#: stick: the contact points of the wall layer move with the drum surface within this
SLIP_TOL = 0.05
#: convergence: dynamic angle at dt and dt/2 agree within this (degrees)
DT_TOL = 2.0


def omega_for(froude: float, radius: float, g: float = G) -> float:
    return math.sqrt(froude * g / radius)


@dataclass
class DrumState:
    froude: float
    omega: float
    dt: float
    angle_deg: float
    angle_swing_deg: float
    angle_series: np.ndarray
    com_over_R: float
    flying: float
    regime: str
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flowing: np.ndarray = field(default_factory=lambda: np.zeros(0))  # fraction of grains flowing
    wall_slip: float = math.nan    # 1 - (contact-point speed of the bottom wall layer) / (drum surface speed)
    centre_slip: float = math.nan  # the same for the grain centres: it includes the layer's rolling


def surface_angle(positions: np.ndarray, R: float, length: float, band: float = 0.5):
    """Angle (degrees) of the free surface over |x| < band R, and the fitted line."""
    p = np.asarray(positions, float)
    xb = np.arange(-band * R, band * R + 1e-9, D)
    zb = np.linspace(-0.5 * length, 0.5 * length, max(2, int(length / (2 * D))) + 1)
    ix = np.digitize(p[:, 0], xb) - 1
    iz = np.clip(np.digitize(p[:, 2], zb) - 1, 0, len(zb) - 2)
    xs, ys = [], []
    for i in range(len(xb) - 1):
        m = ix == i
        if not m.any():
            continue
        tops = [p[m & (iz == k), 1].max() for k in range(len(zb) - 1) if (m & (iz == k)).any()]
        xs.append(0.5 * (xb[i] + xb[i + 1]))
        ys.append(float(np.median(tops)))
    if len(xs) < 3:
        return math.nan, (0.0, 0.0)
    f = line_fit(xs, ys)
    return math.degrees(math.atan(f.slope)), (f.slope, f.intercept)


def classify(min_flowing: float, com: float, flying: float) -> str:
    if com < CENTRIFUGE_COM:
        return "centrifuging"
    if flying > CATARACT_FLYING:
        return "cataracting"
    if min_flowing < SLUMP_FLOWING:
        return "slumping"
    return "rolling"


class Drum:
    """A filled, settled drum that can be run at a sequence of Froude numbers."""

    def __init__(self, radius: float = 12.0, length: float = 6.0, dt: float = DT, seed: int = 11,
                 threads: int | None = None, wall_friction: float = WALL_FRICTION,
                 iterations=ITERATIONS, tangential_restitution: float = 0.0, rolling_friction: float = 0.0,
                 friction: float = BULK_FRICTION, cohesion=None, fill: float = FILL):
        self.R, self.L, self.dt = radius, length, dt
        self.runs = 0
        rng = np.random.default_rng(seed)
        R = radius
        b = geom.SceneBuilder()
        # a y-axis cylinder turned onto z, longer than the periodic cell: no end caps seen
        root = b.add_leaf("cylinder", [R, 2.0 * length], rotation=list(qaxis([1, 0, 0], 0.5 * math.pi)))
        # fill: a lattice in the lower part of the drum holding the fill fraction once settled
        spacing = 1.1 * D
        n_target = int(fill * math.pi * R * R * length * 0.6 / (math.pi / 6.0))
        xs = np.arange(-R + 0.6, R - 0.6 + 1e-9, spacing)
        zs = np.arange(-0.5 * length + 0.5 * spacing, 0.5 * length - 0.49 * spacing, spacing)
        ys = np.arange(-R + 0.6, R - 0.6 + 1e-9, spacing)
        X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
        pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < R - 0.6]
        pts = pts[np.argsort(pts[:, 1], kind="stable")][:n_target]
        pts = pts + rng.normal(0.0, 0.02, pts.shape)
        self.n = len(pts)
        sim = new_simulation(self.n, (-R - 2.0, -R - 2.0, -0.5 * length), (R + 2.0, R + 2.0, 0.5 * length),
                             threads=threads, periodic=(False, False, True), iterations=iterations,
                             tangential_restitution=tangential_restitution, rolling_friction=rolling_friction,
                             friction=friction)
        self.wall = add_wall(sim, b, root, invert=True, restitution=BULK_RESTITUTION, friction=wall_friction)
        if cohesion is not None:  # between the grains only: the drum's wall keeps its own coefficients
            sim.set_pair_material(0, 0, BULK_RESTITUTION, friction, rolling_friction, cohesion=cohesion)
        self.sim = sim
        set_grains(sim, pts, polydisperse_radii(self.n, RADIUS_SPREAD, rng))
        settle(sim, dt, max_time=30.0, min_time=5.0, speed=0.05)

    def run(self, froude: float, *, transient_angle: float = 0.15, measure_angle: float = 0.3,
            min_time: float = 10.0, max_time: float = 400.0, sample: float = 0.5) -> DrumState:
        """Spin at ``froude``, let the flow adapt, then measure it over a window."""
        self.runs += 1
        sim, R, dt = self.sim, self.R, self.dt
        om = omega_for(froude, R)
        sim.set_wall_velocity(self.wall, (0.0, 0.0, 0.0), (0.0, 0.0, om), (0.0, 0.0, 0.0))
        t_tr = min(max(transient_angle / om, min_time), max_time)
        t_me = min(max(measure_angle / om, min_time), max_time)
        sim.run(int(round(t_tr / dt)), dt)
        every = max(1, int(round(sample / dt)))
        angles, coms, fly, times, flowing, slip, centre_slip = [], [], [], [], [], [], []
        t = 0.0
        while t < t_me - 1e-9:
            sim.run(every, dt)
            t += every * dt
            q = np.asarray(sim.get_positions(), float)
            a, (s, c) = surface_angle(q, R, self.L)
            angles.append(a)
            com = q[:, :2].mean(axis=0)
            coms.append(float(np.hypot(*com)) / R)
            above = q[:, 1] - (s * q[:, 0] + c)
            fly.append(float((above > 2.0 * D).mean()))
            v = np.asarray(sim.get_velocities(), float)
            rigid = np.column_stack([-om * q[:, 1], om * q[:, 0], np.zeros(len(q))])
            u = np.linalg.norm(v - rigid, axis=1)
            flowing.append(float((u > FLOW_SPEED).mean()))
            # the wall layer at the bottom, under the bed (|x| < R / 2): its speed against
            # the drum surface's
            rr = np.hypot(q[:, 0], q[:, 1])
            shell = (rr > R - D) & (q[:, 1] < 0.0) & (np.abs(q[:, 0]) < 0.5 * R)
            if shell.any():
                ut = (q[shell, 0] * v[shell, 1] - q[shell, 1] * v[shell, 0]) / rr[shell]
                spin = np.asarray(sim.get_angular_velocities(), float)[shell, 2]
                rad = np.asarray(sim.get_radii(), float)[shell]
                # the contact point, a radius beyond the centre, moves at u_t + spin r
                slip.append(1.0 - float(np.mean((ut + spin * rad) / (om * R))))
                centre_slip.append(1.0 - float(np.mean(ut / (om * rr[shell]))))
            times.append(t)
        ang = np.asarray(angles)
        ok = np.isfinite(ang)
        swing = float(ang[ok].max() - ang[ok].min()) if ok.any() else math.nan
        com_m = float(np.mean(coms))
        fly_m = float(np.mean(fly))
        flow = np.asarray(flowing)
        return DrumState(froude, om, dt, float(np.nanmean(ang)), swing, ang, com_m, fly_m,
                         classify(float(flow.min()), com_m, fly_m), np.asarray(times), flow,
                         float(np.mean(slip)) if slip else math.nan,
                         float(np.mean(centre_slip)) if centre_slip else math.nan)


def sweep(froudes, *, radius: float = 12.0, length: float = 6.0, dt: float = DT, threads: int | None = None,
          drum: Drum | None = None, rolling_friction: float = 0.0, **kw) -> list[DrumState]:
    """Run a drum through ``froudes`` in the order given, each from the previous state."""
    d = drum or Drum(radius, length, dt, threads=threads, rolling_friction=rolling_friction)
    out = []
    for fr in froudes:
        args = dict(kw)
        if d.runs == 0:
            # from a flat bed the drum must first turn the surface past its angle of repose
            args["transient_angle"] = max(args.get("transient_angle", 0.15), SPIN_UP_ANGLE)
        out.append(d.run(fr, **args))
    return out


def angle_rise(seed: int, *, radius: float = 12.0, length: float = 6.0, window: float = 120.0,
               threads: int | None = None) -> float:
    """The rise of the dynamic angle across the rolling decade in one fill: the drum of
    fill ``seed`` spun at Fr = 1e-2, then at 1e-3 from that state, each for a transient
    and a measuring window of at least ``window`` time units; 1e-2's angle minus 1e-3's."""
    fast, slow = sweep((1e-2, 1e-3), drum=Drum(radius, length, seed=seed, threads=threads), min_time=window)
    return fast.angle_deg - slow.angle_deg


def angle_rises(seeds, *, processes: int | None = None, **kw) -> list[float]:
    """:func:`angle_rise` of each fill, side by side in processes of one thread each
    (``_common.side_by_side``: the same numbers as one after another)."""
    return side_by_side(angle_rise, [dict(kw, seed=s) for s in seeds], processes)
