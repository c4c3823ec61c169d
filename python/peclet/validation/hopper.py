"""Case 2: discharge of a flat-bottomed silo through a circular orifice (Beverloo).

Law (Beverloo, Leniger & van de Velde, Chem. Eng. Sci. 15 (1961) 260; constants as
restated by Nedderman, "Statics and kinematics of granular materials" (1992) and by
Mankoc et al., Granular Matter 9 (2007) 407):

    W = C rho_b sqrt(g) (D0 - k d)^(5/2),     C ~ 0.55-0.65 (0.58),  k ~ 1.3-1.6 (1.4-1.5)

for the mass flow rate W through a circular orifice of diameter D0 in the flat floor of
a silo of bulk density rho_b, independent of the fill height once it exceeds about a
silo diameter (Janssen saturation), and of the silo diameter when the walls are far
from the orifice. The fit: W^(2/5) is linear in D0; its slope gives C and its
intercept k d. The exponent is also fitted freely (log W against log(D0 - k d), k free
within its published band 1-2: see ``beverloo_fit``), expected 2.5 +- 0.3.

Set-up: grains of mean diameter d = 1 (radii uniform within +-10 %, one density), the
stirred-column page's material (e = 0.2, mu = 0.5, walls the same), g = 1. The silo is
a union of two exact solids: its side, a tube, and its floor, a plate with a hole
(both ``hollow_cylinder``). Grains that fall a few d below the floor are counted and
put back on top of the bed, so the fill height stays constant. The bulk density is
measured in the settled bed before the orifice opens.

The other way to write a container is to invert a union of void regions (silo, orifice,
the space below). Its min() is only a bound on the distance: where the regions meet it
reads a false lid unless they overlap by more than a grain diameter (BRIEF.md section 2),
and even then it squares off the orifice's rim. The narrow phase reads the exact distance
there instead (docs/geometry.md), so both constructions discharge alike; ``silo_tree``
builds both, and the validation runs flow through both. ``cone_tree`` builds a silo on a
conical hopper, as ``peclet.builders.conical_hopper`` does and as a new user first writes
it (issue 28), for the same comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from peclet.core import geom
from peclet.validation._common import (BULK_FRICTION, BULK_RESTITUTION, D, DT, G, ITERATIONS, RADIUS, RHO_P,
                                       add_wall,
                                       cylinder_lattice, line_fit, new_simulation, polydisperse_radii,
                                       set_grains, settle)

SOURCE = ("Beverloo, Leniger & van de Velde, Chem. Eng. Sci. 15 (1961) 260; Nedderman (1992); "
          "Mankoc et al., Granular Matter 9 (2007) 407")

#: published bands (Beverloo et al. 1961; Nedderman 1992): the pass criteria
C_BAND = (0.5, 0.7)
K_BAND = (1.0, 2.0)
EXPONENT = 2.5
EXPONENT_TOL = 0.3
#: flow rate independent of fill height: rates at two fill heights agree within this, for
#: beds deeper than 1.2 silo diameters (Janssen saturation; Nedderman 1992): checked with a
#: 6 d orifice in a silo of radius 6 d filled 15 and 25 d deep, each rate measured over 30
#: time units (a 12-unit window scatters by about 5 %, too close to the tolerance)
FILL_TOL = 0.10
FILL_SILO_RADIUS = 6.0
FILL_ORIFICE = 6.0
FILL_HEIGHTS = (15.0, 25.0)
FILL_TIMES = dict(t_transient=3.0, t_measure=30.0)
#: convergence: W at dt and dt/2 agree within this, each measured over 30 time units (over
#: 12, a 6 d orifice's rate at seeds 1-4 scattered by -14 % to +7 % between dt and dt/2,
#: when recycling still cleared the warm starts; over 30, by -2.7 %, +6.1 % and -0.7 % at
#: seeds 1-3 with them kept)
DT_TOL = 0.10
DT_TIMES = dict(t_transient=3.0, t_measure=30.0)

PLATE = 0.5 * D          # floor plate thickness
RADIUS_SPREAD = 0.10     # grain radii uniform within +-10 %


def silo_tree(silo_radius: float, orifice: float, height: float, construction: str = "solid",
              overlap: float = 2.0 * D):
    """(builder, root, invert) for a flat-bottomed silo with a centred circular orifice.

    The floor's top face is y = 0 and the plate is ``PLATE`` thick.

    * ``"solid"``: the union of a tube (the side) and a plate with a hole (the floor),
      not inverted. Both primitives are exact and add_analytic_wall splits the union into
      two constraints, so the orifice rim is exact.
    * ``"void"``: the inverted union of three void regions: the silo's inside, the orifice
      (a cylinder reaching ``overlap`` above the floor and below the plate) and a wide
      space below. ``overlap`` must exceed a grain diameter (see the module notes).
    * ``"builder"``: the project's ``peclet.builders.hopper`` (tube, plate with a hole and
      a collecting bin 10 d deep), with this module's plate and wall thickness.
    * ``"cone"``, ``"cone_difference"``: a conical hopper (``cone_tree``); for the latter
      ``overlap`` is how far its inner cone reaches past the outer cone's ends.
    """
    b = geom.SceneBuilder()
    if construction == "solid":
        wall_t = 1.0 * D
        r_out = silo_radius + wall_t
        side = b.add_leaf("hollow_cylinder", [r_out, height + PLATE, wall_t],
                          translation=[0.0, 0.5 * (height - PLATE), 0.0])
        plate = b.add_leaf("hollow_cylinder", [r_out, PLATE, r_out - 0.5 * orifice],
                           translation=[0.0, -0.5 * PLATE, 0.0])
        return b, b.add_union(side, plate), False
    if construction == "void":
        inside = b.add_leaf("cylinder", [silo_radius, 0.5 * height], translation=[0.0, 0.5 * height, 0.0])
        hole_h = PLATE + 2.0 * overlap
        hole = b.add_leaf("cylinder", [0.5 * orifice, 0.5 * hole_h],
                          translation=[0.0, overlap - 0.5 * hole_h, 0.0])
        below = b.add_leaf("box", [silo_radius + 2.0, 10.0, silo_radius + 2.0],
                           translation=[0.0, -PLATE - 10.0, 0.0])
        return b, b.add_union(b.add_union(inside, hole), below), True
    if construction == "builder":
        from peclet import builders
        tree = builders.hopper(silo_radius, height, 0.5 * orifice, wall_thickness=1.0 * D,
                               floor_thickness=PLATE, bin_height=10.0)
        return tree.builder, tree.root, tree.invert
    if construction in CONE_CONSTRUCTIONS:
        tree = cone_tree(silo_radius, orifice, height, construction, extension=overlap)
        return tree.builder, tree.root, tree.invert
    raise ValueError(f"construction must be 'solid', 'void', 'builder' or one of {CONE_CONSTRUCTIONS}, "
                     f"got {construction!r}")


#: conical hoppers: the orifice in the plane y = 0 (as the flat silo's floor), the cone's half
#: angle, its wall thickness (normal to the wall)
CONE_HALF_ANGLE = 30.0
CONE_WALL = 1.0 * D
CONE_CONSTRUCTIONS = ("cone", "cone_difference")


def cone_tree(silo_radius: float, orifice: float, height: float, construction: str = "cone",
              extension: float = 1.0 * D):
    """A silo ending in a conical hopper (orifice diameter ``orifice`` at y = 0, half angle
    CONE_HALF_ANGLE, a cylindrical tube ``height`` tall above the cone), as a WallTree whose
    ``geometry`` has the dimensions:

    * ``"cone"``: ``peclet.builders.conical_hopper``;
    * ``"cone_difference"``: as a new user first builds it (issue 28): the funnel is
      difference(outer cone, inner cone extended ``extension`` past both its ends); with 1 d
      its bound reads a lid one grain radius from the orifice's plane, 0.5 d below it.
    """
    from peclet import builders
    tree = builders.conical_hopper(silo_radius, height, 0.5 * orifice, CONE_HALF_ANGLE, wall_thickness=CONE_WALL)
    if construction == "cone":
        return tree
    g = tree.geometry
    ta = math.tan(math.radians(g.half_angle_deg))
    dr = g.wall_thickness / math.cos(math.radians(g.half_angle_deg))
    ext = float(extension)
    b = geom.SceneBuilder()
    mid = [0.0, 0.5 * g.cone_height, 0.0]
    outer = b.add_leaf("cone", [g.orifice_radius + dr, g.silo_radius + dr, 0.5 * g.cone_height], translation=mid)
    inner = b.add_leaf("cone", [g.orifice_radius - ext * ta, g.silo_radius + ext * ta, 0.5 * g.cone_height + ext],
                       translation=mid)
    root = b.add_union(b.add_difference(outer, inner),
                       b.add_leaf("hollow_cylinder", [g.silo_radius + g.wall_thickness, g.silo_height, g.wall_thickness],
                                  translation=[0.0, g.cone_height + 0.5 * g.silo_height, 0.0]))
    return builders.WallTree(b, root, invert=False, geometry=g)


@dataclass
class Discharge:
    orifice: float
    dt: float
    construction: str
    n_grains: int
    fill_height: float
    rho_b: float
    times: np.ndarray
    mass_out: np.ndarray       # cumulative discharged mass at `times`
    rate: float                # steady mass flow rate (linear fit after the transient)
    rate_err: float            # standard deviation of block rates / sqrt(blocks)
    heights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # bed top at `times`
    seconds: float = 0.0


def _bed_top(p: np.ndarray, inside: np.ndarray, per_slice: float, y_body: float = 0.0,
             slice_h: float = 0.5 * D) -> float:
    """Height of the bed's surface: the first slice (from the bottom of the silo's
    cylindrical part, y_body, up) holding fewer than half the grains of a slice of the
    settled bed. Sparse grains falling from the top are thereby not taken for the bed."""
    y = p[inside, 1]
    if len(y) == 0:
        return 0.0
    edges = np.arange(0.0, y.max() + slice_h, slice_h)
    counts, _ = np.histogram(y, edges)
    start = int((y_body + 2.0 * D) / slice_h)
    for i in range(start, len(counts)):
        if counts[i] < 0.5 * per_slice:
            return float(edges[i])
    return float(edges[-1])


def _slots(silo_radius: float, clearance: float) -> np.ndarray:
    """A hexagonal lattice of points `clearance` apart across the silo's cross-section."""
    lim = silo_radius - 0.6 * D
    pts = []
    j = 0
    z = -lim
    while z <= lim:
        off = 0.5 * clearance if j % 2 else 0.0
        for x in np.arange(-lim + off, lim + 1e-9, clearance):
            if math.hypot(x, z) < lim:
                pts.append((x, z))
        z += clearance * math.sqrt(3.0) / 2.0
        j += 1
    return np.asarray(pts)


def discharge(orifice: float, *, silo_radius: float = 8.0, fill_height: float = 12.0, dt: float = DT,
              t_transient: float = 4.0, t_measure: float = 16.0, recycle: bool = True,
              construction: str = "solid", overlap: float = 2.0 * D, sample: float = 0.25,
              seed: int = 1, threads: int | None = None, iterations=ITERATIONS,
              friction: float = BULK_FRICTION, rolling_friction: float = 0.0) -> Discharge:
    """Fill, settle, open the orifice and measure the mass flow rate.

    With ``recycle`` the fill height is held by putting discharged grains back on top;
    without it the silo drains and ``heights`` records the bed top over time.
    ``friction`` is the grains' and the walls' Coulomb coefficient, ``rolling_friction``
    the grains' rolling resistance (the case's own material unless a calibration varies it).
    """
    import time as _time
    t0 = _time.time()
    rng = np.random.default_rng(seed)
    H = fill_height * 2.0 + 8.0
    b, root, invert = silo_tree(silo_radius, orifice, H, construction, overlap)
    spacing = 1.12 * D
    phi_lattice = (math.pi / 6.0) * D ** 3 / spacing ** 3
    # a conical hopper's cylindrical part starts above the cone: the bed's fill height, bulk
    # density and top are measured there
    cone = cone_tree(silo_radius, orifice, H).geometry if construction in CONE_CONSTRUCTIONS else None
    y_body = 0.0 if cone is None else cone.cone_height
    p = cylinder_lattice(silo_radius, 0.0, y_body + fill_height * 0.6 / phi_lattice, spacing, rng)
    if cone is not None:
        p = p[cone.inside(p, clearance=0.6 * D)]
    n = len(p)
    r = polydisperse_radii(n, RADIUS_SPREAD, rng)
    lo = (-silo_radius - 3.0, -PLATE - 12.0, -silo_radius - 3.0)
    hi = (silo_radius + 3.0, H + 4.0, silo_radius + 3.0)
    sim = new_simulation(n, lo, hi, threads=threads, iterations=iterations, friction=friction,
                         rolling_friction=rolling_friction)
    add_wall(sim, b, root, invert=invert, restitution=BULK_RESTITUTION, friction=friction)
    # a plug closes the orifice while the bed settles; it is moved away to open it
    bp = geom.SceneBuilder()
    plug_root = bp.add_leaf("cylinder", [0.5 * orifice + 1.0, 0.5 * PLATE], translation=[0.0, -0.5 * PLATE, 0.0])
    plug = add_wall(sim, bp, plug_root, invert=False, restitution=BULK_RESTITUTION, friction=friction)
    set_grains(sim, p, r)
    settle(sim, dt, max_time=30.0, min_time=6.0, speed=0.05)
    q = np.asarray(sim.get_positions())
    mass = 1.0 / np.asarray(sim.get_inv_mass(), float)
    y_in = q[:, 1][q[:, 1] > 0]
    top0 = float(np.percentile(y_in, 99.0))
    per_slice = float(((y_in > y_body + 2.0) & (y_in < top0 - 2.0)).sum()) * 0.5 * D / (top0 - 4.0 - y_body)
    # bulk density in the core of the settled bed, clear of the walls, floor and surface
    rr = np.hypot(q[:, 0], q[:, 2])
    core = (rr < silo_radius - 2.0) & (q[:, 1] > y_body + 2.0) & (q[:, 1] < top0 - 2.0)
    vol = math.pi * (silo_radius - 2.0) ** 2 * (top0 - 4.0 - y_body)
    rho_b = float(mass[core].sum() / vol)
    sim.set_wall_transform(plug, (0.0, -1.0e3, 0.0), (0.0, 0.0, 0.0, 1.0))   # open

    every = max(1, int(round(sample / dt)))
    all_slots = _slots(silo_radius, 1.15 * D)
    y_insert = top0 + 1.5 * D
    y_out = -PLATE - 4.0
    out_mass = 0.0
    times, cum, tops = [0.0], [0.0], [top0]
    t = 0.0
    while t < t_transient + t_measure - 1e-9:
        sim.run(every, dt)
        t += every * dt
        q = np.asarray(sim.get_positions())
        gone = q[:, 1] < y_out
        if gone.any():
            idx = np.flatnonzero(gone)
            out_mass += float(mass[idx].sum())
            if recycle:
                y_insert = _bed_top(q, ~gone & (q[:, 1] > 0), per_slice, y_body) + 1.5 * D
                slots = all_slots[rng.permutation(len(all_slots))]
                per = len(slots)
                new = np.empty((len(idx), 3))
                for j in range(len(idx)):
                    s = slots[j % per]
                    new[j] = (s[0], y_insert + 1.15 * D * (j // per), s[1])
                # the same grains, at rest on top; the bed keeps its warm starts
                radii, inv_mass = np.asarray(sim.get_radii())[idx], np.asarray(sim.get_inv_mass())[idx]
                sim.remove_grains(idx)
                sim.add_grains(new, radii=radii, inv_mass=inv_mass)
                mass = np.concatenate([np.delete(mass, idx), mass[idx]])
            else:
                sim.remove_grains(idx)
                mass = np.delete(mass, idx)
            q = np.asarray(sim.get_positions())
        times.append(t)
        cum.append(out_mass)
        tops.append(_bed_top(q, q[:, 1] > 0, per_slice, y_body))
    times_a, cum_a = np.asarray(times), np.asarray(cum)
    sel = times_a >= t_transient - 1e-9
    fit = line_fit(times_a[sel], cum_a[sel])
    # block rates for an error estimate
    nb = 4
    edges = np.linspace(t_transient, t_transient + t_measure, nb + 1)
    rates = []
    for a, bnd in zip(edges[:-1], edges[1:]):
        m = (times_a >= a - 1e-9) & (times_a <= bnd + 1e-9)
        if m.sum() >= 2:
            rates.append(line_fit(times_a[m], cum_a[m]).slope)
    err = float(np.std(rates, ddof=1) / math.sqrt(len(rates))) if len(rates) > 1 else math.nan
    return Discharge(orifice, dt, construction, n, fill_height, rho_b, times_a, cum_a, fit.slope, err,
                     np.asarray(tops), _time.time() - t0)


@dataclass
class BeverlooFit:
    C: float
    k: float
    exponent: float          # free exponent, k free within the published band K_BAND
    k_free: float            # the k of that fit
    exponent_unconstrained: float  # free exponent with k free in [0, D0_min - 0.5]
    k_unconstrained: float


def _free_exponent(D0, W, ks, d):
    best = None
    for kk in ks:
        x = np.log(D0 - kk * d)
        f = line_fit(x, np.log(W))
        res = float(((np.log(W) - (f.slope * x + f.intercept)) ** 2).sum())
        if best is None or res < best[0]:
            best = (res, float(kk), f.slope)
    return best[2], best[1]


def beverloo_fit(orifices, rates, rho_b: float, g: float = G, d: float = D) -> BeverlooFit:
    """C and k from W^(2/5) against D0, and the exponent fitted freely.

    The free fit, log W = log A + n log(D0 - k d) with A, n and k all free, is nearly
    degenerate over D0 = 5-12 d: (D0 - 1.5 d)^2.5 and D0^3.1 differ by a few per cent
    there, so noise picks the pair. k is a physical length (the empty annulus at the
    rim), and the exponent is reported with k free within the published band K_BAND;
    the unconstrained pair is reported too.
    """
    D0 = np.asarray(orifices, float)
    W = np.asarray(rates, float)
    lf = line_fit(D0, W ** 0.4)
    C = lf.slope ** 2.5 / (rho_b * math.sqrt(g))
    k = -lf.intercept / (lf.slope * d)
    n_band, k_band = _free_exponent(D0, W, np.linspace(K_BAND[0], K_BAND[1], 201), d)
    n_any, k_any = _free_exponent(D0, W, np.linspace(0.0, min(D0) / d - 0.5, 401), d)
    return BeverlooFit(C, k, n_band, k_band, n_any, k_any)


def beverloo_rate(orifice: float, rho_b: float, C: float = 0.58, k: float = 1.5, g: float = G,
                  d: float = D) -> float:
    """The law's W for given constants."""
    return C * rho_b * math.sqrt(g) * max(orifice - k * d, 0.0) ** 2.5


def lid_profile(silo_radius: float, orifice: float, overlap: float, construction: str = "void",
                ys=None, exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The wall SDF along the silo axis through the orifice, (ys, values): the bound
    (wall_sdf_at), or with ``exact`` the distance the narrow phase reads (wall_distance_at).

    A grain of radius r can pass only where the distance exceeds r; a false lid shows up as
    a dip of the bound below r between the silo and the orifice.
    """
    from peclet import dem
    b, root, invert = silo_tree(silo_radius, orifice, 20.0, construction, overlap)
    sim = dem.Simulation(1)
    w = add_wall(sim, b, root, invert=invert, restitution=0.0, friction=0.0)
    if ys is None:
        ys = np.linspace(-3.0, 3.0, 601)
    pts = np.column_stack([np.zeros_like(ys), ys, np.zeros_like(ys)]).astype(np.float32)
    return np.asarray(ys), np.asarray((sim.wall_distance_at if exact else sim.wall_sdf_at)(w, pts))
