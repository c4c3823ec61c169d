"""Case 3: angle of repose of a heap formed by lifting a cylinder off a rough floor.

What is published: in DEM the angle of repose is set mainly by sliding and rolling
friction, rising with both (Zhou, Xu, Yu & Zulli, Phys. Rev. E 64 (2001) 021301; Zhou et
al., Powder Technol. 125 (2002) 45; Ai, Chen, Rotter & Ooi, Powder Technol. 206 (2011)
269); calibrated DEM of real materials spans 34-47 degrees as mu, mu_r and e vary. For
spheres without rolling resistance these studies give no angle to compare with: Zhou et
al. (2001) find that sliding and rolling friction are what forms a pile at all, and the
correlation of Zhou et al. (2002), theta ~ mu_s^0.27 mu_r^0.22, vanishes at mu_r = 0.
The measurement for such spheres is the angle at which a flowing layer comes to rest on
a rough incline: theta_r = 19.3 degrees for monodisperse spheres of mu = 0.5 with no
rolling resistance, steady flow lasting up to about 26 degrees (Silbert, Ertas, Grest,
Halsey, Levine & Plimpton, Phys. Rev. E 64 (2001) 051302). The surface of a heap left by
a collapsing column is such a layer come to rest, so that is the reference here.

Set-up: monodisperse grains (d = 1) fill a tube of radius ``tube_radius`` standing on a
floor roughened by a fixed hexagonal monolayer of the same grains 1.1 d apart; once
settled the tube is lifted at ``lift_speed`` (geometry by set_wall_transform, surface
velocity by set_wall_velocity) and the heap is left to come to rest. The angle is
measured from the free surface: in each of 8 azimuthal sectors, the top of the heap in
radial bins of one d, fitted by a line between 25 % and 75 % of the heap radius (the
cap and the toe left out). The reported angle is the mean over sectors, its
uncertainty their standard deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from peclet.core import geom
from peclet.validation._common import (BULK_RESTITUTION, D, DT, ITERATIONS, RADIUS, add_wall, cylinder_lattice, line_fit,
                                       new_simulation, set_grains, settle)

SOURCE = ("Zhou, Xu, Yu & Zulli, Phys. Rev. E 64 (2001) 021301; Zhou et al., Powder Technol. 125 (2002) 45; "
          "Ai, Chen, Rotter & Ooi, Powder Technol. 206 (2011) 269; "
          "Silbert, Ertas, Grest, Halsey, Levine & Plimpton, Phys. Rev. E 64 (2001) 051302")

#: mu = 0.5, mu_r = 0 monodisperse spheres: theta_r = 19.3 degrees (Silbert et al. 2001),
#: widened by the 2-degree uncertainty of a surface fit on a heap of ~15 d
NO_ROLLING_ANGLE = 19.3
NO_ROLLING_BAND = (NO_ROLLING_ANGLE - 2.0, NO_ROLLING_ANGLE + 2.0)
#: the angle must rise with rolling resistance: by at least this much from mu_r = 0 to 0.1
MIN_RISE_ROLLING = 3.0
#: convergence: angle at dt and dt/2 agree within this (degrees)
DT_TOL = 2.0


def rough_floor(half_width: float, rng: np.random.Generator, spacing: float = 1.1 * D) -> np.ndarray:
    """Centres of a hexagonal monolayer of grains resting on y = 0, ``spacing`` apart (a
    little over d, so the fixed grains do not touch and a grain on top sits in a pocket)."""
    a = spacing
    rows = int(2 * half_width / (a * math.sqrt(3) / 2)) + 1
    pts = []
    for j in range(rows):
        z = -half_width + j * a * math.sqrt(3) / 2
        off = 0.5 * a if j % 2 else 0.0
        xs = np.arange(-half_width + off, half_width + 1e-9, a)
        pts.append(np.column_stack([xs, np.full_like(xs, RADIUS), np.full_like(xs, z)]))
    p = np.concatenate(pts)
    return p[np.hypot(p[:, 0], p[:, 2]) <= half_width]


@dataclass
class Heap:
    friction: float
    rolling: float
    dt: float
    n_grains: int
    angle_deg: float
    angle_std: float
    sector_angles: np.ndarray
    heap_radius: float
    heap_height: float
    profile_r: np.ndarray      # radial bins
    profile_h: np.ndarray      # mean top height per radial bin (over sectors)
    positions: np.ndarray
    seconds: float


def heap_angle(positions: np.ndarray, floor_top: float = D, sectors: int = 8, bin_width: float = D):
    """Angle of the heap's free surface (mean over azimuthal sectors, and their std)."""
    p = np.asarray(positions, float)
    r = np.hypot(p[:, 0], p[:, 2])
    phi = np.arctan2(p[:, 2], p[:, 0])
    top = p[:, 1] + RADIUS - floor_top
    # heap radius: the largest r where the surface is still a grain above the floor
    edges = np.arange(0.0, r.max() + bin_width, bin_width)
    centres = 0.5 * (edges[:-1] + edges[1:])
    idx = np.clip(np.digitize(r, edges) - 1, 0, len(centres) - 1)
    h_all = np.full(len(centres), np.nan)
    for i in range(len(centres)):
        m = idx == i
        if m.sum() >= 3:
            h_all[i] = np.max(top[m])
    valid = np.isfinite(h_all) & (h_all > 1.5 * D)
    r_heap = float(centres[valid].max()) if valid.any() else 0.0
    lo, hi = 0.25 * r_heap, 0.75 * r_heap
    angles = []
    prof = np.zeros((sectors, len(centres))) * np.nan
    for s in range(sectors):
        a0 = -math.pi + 2 * math.pi * s / sectors
        sel = (phi >= a0) & (phi < a0 + 2 * math.pi / sectors)
        hs = np.full(len(centres), np.nan)
        for i in range(len(centres)):
            m = sel & (idx == i)
            if m.any():
                hs[i] = np.max(top[m])
        prof[s] = hs
        fit_m = (centres >= lo) & (centres <= hi) & np.isfinite(hs)
        if fit_m.sum() >= 3:
            f = line_fit(centres[fit_m], hs[fit_m])
            angles.append(math.degrees(math.atan(-f.slope)))
    angles = np.asarray(angles)
    filled = np.isfinite(prof)
    n_f = filled.sum(axis=0)
    mean_prof = np.where(n_f > 0, np.where(filled, prof, 0.0).sum(axis=0) / np.maximum(n_f, 1), np.nan)
    return (float(angles.mean()), float(angles.std(ddof=1)) if len(angles) > 1 else math.nan, angles,
            r_heap, float(np.max(h_all[np.isfinite(h_all)])), centres, mean_prof)


def lifted_cylinder(friction: float, rolling: float, *, dt: float = DT, tube_radius: float = 7.0,
                    fill_height: float = 14.0, lift_speed: float = 0.5, floor_half_width: float = 20.0,
                    rest_time: float = 15.0, seed: int = 3, threads: int | None = None,
                    iterations=ITERATIONS, tangential_restitution: float = 0.0, cohesion=None) -> Heap:
    """Form a heap by lifting a filled tube and measure its angle of repose; ``cohesion``
    (a LiquidBridge or Adhesion) between the grains, the rough floor's included."""
    import time as _time
    t0 = _time.time()
    rng = np.random.default_rng(seed)
    floor = rough_floor(floor_half_width, rng)
    spacing = 1.08 * D
    phi_lattice = (math.pi / 6.0) / spacing ** 3
    grains = cylinder_lattice(tube_radius, D, D + fill_height * 0.6 / phi_lattice, spacing, rng)
    floor_top = float(floor[:, 1].max()) + RADIUS   # where a grain on the floor layer reaches
    p = np.concatenate([floor, grains])
    n_floor = len(floor)
    top = float(p[:, 1].max()) + 5.0
    box = floor_half_width + 4.0
    sim = new_simulation(len(p), (-box, -2.0, -box), (box, top + 3 * fill_height + 10.0, box), threads=threads,
                         friction=friction, rolling_friction=rolling, iterations=iterations,
                         tangential_restitution=tangential_restitution)
    if cohesion is not None:
        sim.set_pair_material(0, 0, BULK_RESTITUTION, friction, rolling, cohesion=cohesion)
    # the flat floor under the rough layer, and a fence far out so strays stay in the domain
    b = geom.SceneBuilder()
    flat = b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    add_wall(sim, b, flat, invert=False, restitution=BULK_RESTITUTION, friction=friction)
    bf = geom.SceneBuilder()
    fence = bf.add_leaf("box", [box - 1.0, 1.0e3, box - 1.0])
    add_wall(sim, bf, fence, invert=True, restitution=BULK_RESTITUTION, friction=friction)
    bt = geom.SceneBuilder()
    tube_h = top + 2.0
    tube = bt.add_leaf("hollow_cylinder", [tube_radius + 1.0, tube_h, 1.0], translation=[0.0, 0.5 * tube_h, 0.0])
    w_tube = add_wall(sim, bt, tube, invert=False, restitution=BULK_RESTITUTION, friction=friction)
    set_grains(sim, p)
    im = np.ones(len(p), np.float32)
    im[:n_floor] = 0.0
    sim.set_inv_mass(im)
    settle(sim, dt, max_time=30.0, min_time=5.0, speed=0.05)
    # lift the tube: geometry and surface velocity from the same speed, every step
    # until its lower rim clears every grain by a diameter
    y = 0.0
    sim.set_wall_velocity(w_tube, (0.0, lift_speed, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    check = max(1, int(round(0.5 / dt)))
    i = 0
    while True:
        y += lift_speed * dt
        sim.set_wall_transform(w_tube, (0.0, y, 0.0), (0.0, 0.0, 0.0, 1.0))
        sim.step(dt)
        i += 1
        if i % check == 0 and y > float(np.asarray(sim.get_positions())[n_floor:, 1].max()) + D:
            break
    sim.set_wall_velocity(w_tube, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    sim.set_wall_transform(w_tube, (0.0, 1.0e3, 0.0), (0.0, 0.0, 0.0, 1.0))
    settle(sim, dt, max_time=4 * rest_time, min_time=rest_time, speed=0.02)
    q = np.asarray(sim.get_positions())[n_floor:]
    ang, sd, sect, r_heap, h_heap, rc, hc = heap_angle(q, floor_top=floor_top)
    return Heap(friction, rolling, dt, len(q), ang, sd, sect, r_heap, h_heap, rc, hc, q, _time.time() - t0)
