"""Ready-made walls (column, pitched-blade impeller, drum, hopper), a lattice fill, and bed
preparation: a packing grown in place (:func:`grow_packing`) and grains poured in over time
(:func:`pour`), polydisperse from a :class:`SizeDistribution`.

Each builder returns a :class:`WallTree`: it unpacks as ``(node_ints, node_reals, root)``,
the arrays ``Simulation.add_analytic_wall`` takes, and also carries the
:class:`~peclet.core.geom.SceneBuilder` it was built with and the ``invert`` flag the wall
needs (containers are inverted solids)::

    col = builders.column(20.0, 24.0)
    w_col = col.add_to(sim, restitution=0.2, friction=0.5)
    # or, spelled out:
    w_col = sim.add_analytic_wall(*col, True, 0.2, 0.5)

Every tree is in the page's convention: the y axis is up and is the axis of columns,
impellers and silos; a drum turns about z.

Joining regions. Inside a union, ``min`` is only a bound on the distance, so a container
made by inverting a union of void regions (a silo void plus an orifice void) has a bound
that reads too small a distance where the voids meet (a false lid). The
narrow phase no longer reads that bound: it resolves such contacts to the true nearest
point of the wall (``docs/geometry.md``). The builders still join *solid* pieces where they
can: :func:`hopper` is a union of exact primitives (tube, floor plate with a hole, bin),
with grains outside all of them, where ``min`` of exact distances is exact, so its
``wall_sdf`` (and a fill's clearance) reads the true distance and no contact needs the
exact search. Containers that are a single convex void (column, drum) are inverted
intersections, which are exact on the inside. :func:`conical_hopper` needs a difference
for its funnel, whose bound is exact on the funnel's faces and resolved at its rims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from peclet._validate import finite_float, float_vector, whole_number
from peclet.core import geom

__all__ = ["WallTree", "column", "pitched_blade_impeller", "drum", "hopper", "ConicalHopper", "conical_hopper",
           "lattice_fill", "quat_about", "quat_mul", "rotate", "SizeDistribution", "BoxRegion", "CylinderRegion",
           "grow_packing", "Packing", "pour", "Pour"]


# -- quaternions (x, y, z, w), the encoding's order -----------------------------------------

def quat_about(axis, angle: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation by ``angle`` radians about ``axis``."""
    n = np.asarray(axis, dtype=np.float64).reshape(3)
    length = float(np.linalg.norm(n))
    if not length > 0:
        raise ValueError("rotation axis must be non-zero")
    s = math.sin(0.5 * angle) / length
    return (float(n[0] * s), float(n[1] * s), float(n[2] * s), math.cos(0.5 * angle))


def quat_mul(a, b) -> tuple[float, float, float, float]:
    """The rotation ``a`` after ``b`` (Hamilton product a b)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def rotate(q, v) -> np.ndarray:
    """The vector ``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    u = np.array([x, y, z], dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


# -- the returned tree ----------------------------------------------------------------------------

class WallTree(tuple):
    """``(node_ints int32, node_reals float32, root)`` plus ``builder``, ``invert`` and, for
    builders that return one, a ``geometry`` record of the shape's dimensions."""

    builder: geom.SceneBuilder
    invert: bool
    geometry: object

    def __new__(cls, builder: geom.SceneBuilder, root: int, invert: bool, geometry=None):
        ni, nr, _, _ = builder.encode()
        self = super().__new__(cls, (np.asarray(ni, np.int32), np.asarray(nr, np.float32), int(root)))
        self.builder = builder
        self.invert = bool(invert)
        self.geometry = geometry
        return self

    @property
    def node_ints(self) -> np.ndarray:
        return self[0]

    @property
    def node_reals(self) -> np.ndarray:
        return self[1]

    @property
    def root(self) -> int:
        return self[2]

    def add_to(self, sim, restitution: float, friction: float) -> int:
        """Add this tree to ``sim`` as a wall (with the right ``invert``); returns its index."""
        return sim.add_analytic_wall(self[0], self[1], self[2], self.invert, restitution, friction)

    def scene(self) -> geom.Scene:
        """The tree compiled for evaluation (signed distance of the solid, negative inside)."""
        return geom.Scene(self[0], self[1], self[2])

    def wall_sdf(self, points) -> np.ndarray:
        """The wall SDF at points (M, 3): positive where grains may be; the tree's min / max,
        a lower bound of the distance (``Simulation.wall_sdf_at``)."""
        d = self.scene().distance(points)
        return -d if self.invert else d

    def wall_distance(self, points) -> np.ndarray:
        """The distance to the wall at points (M, 3), positive where grains may be: what the
        narrow phase reads (``Simulation.wall_distance_at``)."""
        d = self.scene().distance_exact(points)
        return -d if self.invert else d

    def check(self, region, grain_radius: float, travel_per_step: float, **options):
        """The tree's :meth:`~peclet.core.geom.Scene.check` on the grains' side."""
        return self.scene().check(region, grain_radius, travel_per_step, invert=self.invert, **options)


def _size(name: str, value) -> float:
    """A length of a builder's geometry: finite and > 0."""
    return finite_float(name, value, minimum=0.0, strict_minimum=True)


# -- builders --------------------------------------------------------------------------------------

def column(radius: float, height: float, bottom: float = 0.0) -> WallTree:
    """A closed, flat-ended cylindrical container of inner ``radius`` about the y axis,
    floor at ``y = bottom`` and lid at ``y = bottom + height``.

    Built as the page builds it: a capsule (side) intersected with a box (floor and lid),
    inverted. The wall splits into two constraints (side, floor/lid), so a grain in the
    corner feels both. The distance is exact inside.
    """
    r, h = _size("radius", radius), _size("height", height)
    b = geom.SceneBuilder()
    mid = [0.0, float(bottom) + 0.5 * h, 0.0]
    side = b.add_leaf("capsule", [r, h], translation=mid)
    slab = b.add_leaf("box", [1.5 * r, 0.5 * h, 1.5 * r], translation=mid)
    return WallTree(b, b.add_intersection(side, slab), invert=True)


def pitched_blade_impeller(n_blades: int, tip_radius: float, hub_radius: float, blade_half_thickness: float,
                           blade_half_width: float, pitch_deg: float, height: float, shaft_radius: float,
                           shaft_half_length: float, shaft_center_y: float | None = None) -> WallTree:
    """A shaft (capsule along y) and ``n_blades`` flat blades, as on the page.

    Each blade is a box of half extents (radial ``(tip_radius - hub_radius) / 2``,
    ``blade_half_thickness``, ``blade_half_width``) reaching from ``hub_radius`` to
    ``tip_radius``, centred at ``y = height``, pitched by ``pitch_deg`` about its own
    radial axis and then swung to azimuth ``2 pi k / n_blades`` about y (blade 0 along +x).
    The shaft is centred at ``y = shaft_center_y`` (default ``shaft_half_length``: its
    segment runs from the floor, y = 0, up to ``2 shaft_half_length``). Not inverted:
    grains live outside the metal. Turn it with ``set_wall_transform`` and
    ``set_wall_velocity`` about the y axis.
    """
    n = int(n_blades)
    if n < 1 or n != n_blades:
        raise ValueError(f"n_blades must be a whole number >= 1, got {n_blades!r}")
    tip, hub = _size("tip_radius", tip_radius), float(hub_radius)
    if not 0 <= hub < tip:
        raise ValueError(f"need 0 <= hub_radius < tip_radius, got {hub_radius} and {tip_radius}")
    t_b, w_b = _size("blade_half_thickness", blade_half_thickness), _size("blade_half_width", blade_half_width)
    r_s, l_s = _size("shaft_radius", shaft_radius), _size("shaft_half_length", shaft_half_length)
    pitch = math.radians(float(pitch_deg))
    y_s = l_s if shaft_center_y is None else float(shaft_center_y)
    half_len = 0.5 * (tip - hub)
    b = geom.SceneBuilder()
    root = b.add_leaf("capsule", [r_s, l_s], translation=[0.0, y_s, 0.0])
    for k in range(n):
        swing = quat_about((0.0, 1.0, 0.0), 2.0 * math.pi * k / n)
        q = quat_mul(swing, quat_about((1.0, 0.0, 0.0), pitch))
        c = rotate(swing, (hub + half_len, 0.0, 0.0))
        blade = b.add_leaf("box", [half_len, t_b, w_b], translation=[float(c[0]), float(height) + float(c[1]),
                                                                     float(c[2])], rotation=list(q))
        root = b.add_union(root, blade)
    return WallTree(b, root, invert=False)


def drum(radius: float, length: float, center=(0.0, 0.0, 0.0)) -> WallTree:
    """A closed, flat-ended cylindrical container of inner ``radius`` and ``length`` whose
    axis is z, centred at ``center``: a capsule along z intersected with a box, inverted.

    A drum is a body of revolution, so spin it with ``set_wall_velocity`` alone (angular
    velocity along z about ``center``); its geometry need not move.
    """
    r, ln = _size("radius", radius), _size("length", length)
    c = [float(v) for v in np.asarray(center, dtype=np.float64).reshape(3)]
    b = geom.SceneBuilder()
    side = b.add_leaf("capsule", [r, ln], translation=c, rotation=list(quat_about((1.0, 0.0, 0.0), 0.5 * math.pi)))
    ends = b.add_leaf("box", [1.5 * r, 1.5 * r, 0.5 * ln], translation=c)
    return WallTree(b, b.add_intersection(side, ends), invert=True)


def hopper(silo_radius: float, silo_height: float, orifice_radius: float, *, wall_thickness: float | None = None,
           floor_thickness: float | None = None, bin_radius: float | None = None, bin_height: float | None = None,
           lid: bool = False) -> WallTree:
    """A flat-bottomed silo with a central circular orifice above a collecting bin (axis y).

    The silo's void is ``r < silo_radius`` for ``0 <= y <= silo_height``; its floor plate
    (``floor_thickness``, default ``silo_radius / 10``) spans ``-floor_thickness <= y <= 0``
    with a hole of ``orifice_radius``; the bin below (``bin_radius`` default
    ``silo_radius``, ``bin_height`` default ``silo_height``) has a floor at
    ``y = -floor_thickness - bin_height``. Walls are ``wall_thickness`` thick (default
    ``silo_radius / 5``). The top is open unless ``lid``.

    The wall is a union of exact solid pieces, not inverted (see the module notes): grains
    live outside the metal, and its SDF there is the exact distance, so even ``wall_sdf``
    sees the orifice at its true size. The region outside the silo is also
    "outside the metal": fill the silo with ``lattice_fill(..., region=...)`` (or a box
    within ``silo_radius / sqrt(2)``), and keep the domain around the whole hopper.
    """
    R, H = _size("silo_radius", silo_radius), _size("silo_height", silo_height)
    r_o = _size("orifice_radius", orifice_radius)
    if r_o >= R:
        raise ValueError(f"orifice_radius {r_o} must be below silo_radius {R}")
    w = 0.2 * R if wall_thickness is None else _size("wall_thickness", wall_thickness)
    t = 0.1 * R if floor_thickness is None else _size("floor_thickness", floor_thickness)
    Rb = R if bin_radius is None else _size("bin_radius", bin_radius)
    Hb = H if bin_height is None else _size("bin_height", bin_height)
    plate_out = max(R, Rb) + w
    b = geom.SceneBuilder()
    # silo tube, reaching down over the plate's edge: y in [-t, H]
    root = b.add_leaf("hollow_cylinder", [R + w, H + t, w], translation=[0.0, 0.5 * (H - t), 0.0])
    plate = b.add_leaf("hollow_cylinder", [plate_out, t, plate_out - r_o], translation=[0.0, -0.5 * t, 0.0])
    root = b.add_union(root, plate)
    # bin tube, y in [-t - Hb - w, -t], and its floor, y in [-t - Hb - w, -t - Hb]
    y_bin_floor = -t - Hb
    root = b.add_union(root, b.add_leaf("hollow_cylinder", [Rb + w, Hb + w, w],
                                        translation=[0.0, -t - 0.5 * (Hb + w), 0.0]))
    root = b.add_union(root, b.add_leaf("cylinder", [Rb + w, 0.5 * w],
                                        translation=[0.0, y_bin_floor - 0.5 * w, 0.0]))
    if lid:
        root = b.add_union(root, b.add_leaf("cylinder", [R + w, 0.5 * w], translation=[0.0, H + 0.5 * w, 0.0]))
    return WallTree(b, root, invert=False)


@dataclass(frozen=True)
class ConicalHopper:
    """The dimensions of a :func:`conical_hopper` (axis y, lengths in the caller's units)."""

    silo_radius: float
    silo_height: float       # of the cylindrical part, above the cone
    orifice_radius: float
    half_angle_deg: float    # of the cone, from the axis
    wall_thickness: float
    cone_height: float       # the orifice is at y = 0, the cone's top (and the silo's bottom) at cone_height

    @property
    def top(self) -> float:
        return self.cone_height + self.silo_height

    def inner_radius(self, y) -> np.ndarray:
        """The radius of the hopper's inside at height y (0 below the orifice and above the top)."""
        y = np.asarray(y, dtype=np.float64)
        r = np.where(y < self.cone_height, self.orifice_radius + y * math.tan(math.radians(self.half_angle_deg)),
                     self.silo_radius)
        return np.where((y >= 0.0) & (y <= self.top), r, 0.0)

    def inside(self, points, clearance: float = 0.0) -> np.ndarray:
        """Which points (M, 3) lie inside the hopper at least ``clearance`` from its wall and
        from the orifice's and the top's planes (a mask for ``lattice_fill(region=...)``)."""
        p = np.asarray(points, dtype=np.float64)
        rho, y = np.hypot(p[:, 0], p[:, 2]), p[:, 1]
        a = math.radians(self.half_angle_deg)
        # clear of the silo's side and of the funnel's face, each as a whole line
        return ((y >= clearance) & (y <= self.top - clearance) & (rho <= self.silo_radius - clearance)
                & (rho <= self.orifice_radius + y * math.tan(a) - clearance / math.cos(a)))


def conical_hopper(silo_radius: float, silo_height: float, orifice_radius: float, half_angle_deg: float = 30.0,
                   *, wall_thickness: float | None = None, lid: bool = False) -> WallTree:
    """A silo ending in a conical hopper with a circular orifice at its apex end (axis y).

    The hopper's inside narrows from ``silo_radius`` to ``orifice_radius`` at ``half_angle_deg``
    from the axis: the orifice is the plane y = 0, the cone's top is at ``cone_height = (silo_radius
    - orifice_radius) / tan(half_angle)``, and the cylindrical silo above it is ``silo_height``
    tall (open at the top unless ``lid``). Walls are ``wall_thickness`` thick, measured normal to
    them (default ``silo_radius / 10``). Returns the tree (not inverted: grains live outside the
    metal) with its dimensions as ``.geometry`` (a :class:`ConicalHopper`: ``inside(points,
    clearance)`` masks a fill).

    The funnel is ``difference(outer cone, inner cone)``: a difference is a maximum, whose value
    is only a bound on the distance near the rims (the inner cone's end faces read as lids
    across the orifice, the outer cone's rims as walls that are not there). The narrow phase
    resolves every contact there to the true nearest point of the funnel (``docs/geometry.md``),
    so the grains see the orifice at its true size. The inner cone still reaches far past the
    outer cone's ends (below the orifice until its radius has halved, above the cone's top by the
    wall thickness, inside the tube), so that its end faces lie beyond a grain's reach and only
    contacts at the rims pay for the exact search (``geometry.check`` shows where). The
    silo is a ``hollow_cylinder`` tube (exact everywhere), joined to the funnel by a union of
    solids, which the solver splits into two constraints.
    """
    R, H = _size("silo_radius", silo_radius), _size("silo_height", silo_height)
    r_o = _size("orifice_radius", orifice_radius)
    if r_o >= R:
        raise ValueError(f"orifice_radius {r_o} must be below silo_radius {R}")
    a = float(half_angle_deg)
    if not (math.isfinite(a) and 0.0 < a < 90.0):
        raise ValueError(f"half_angle_deg must be strictly between 0 and 90, got {half_angle_deg!r}")
    w = 0.1 * R if wall_thickness is None else _size("wall_thickness", wall_thickness)
    ta = math.tan(math.radians(a))
    hc = (R - r_o) / ta
    dr = w / math.cos(math.radians(a))        # horizontal width of a wall w thick normal to it
    below = 0.5 * r_o / ta                    # the inner cone's reach below the orifice: to half its radius
    above = w                                 # and above the cone's top, inside the silo's tube
    b = geom.SceneBuilder()
    outer = b.add_leaf("cone", [r_o + dr, R + dr, 0.5 * hc], translation=[0.0, 0.5 * hc, 0.0])
    inner = b.add_leaf("cone", [r_o - below * ta, R + above * ta, 0.5 * (hc + below + above)],
                       translation=[0.0, 0.5 * (hc + above - below), 0.0])
    root = b.add_difference(outer, inner)
    root = b.add_union(root, b.add_leaf("hollow_cylinder", [R + w, H, w], translation=[0.0, hc + 0.5 * H, 0.0]))
    if lid:
        root = b.add_union(root, b.add_leaf("cylinder", [R + w, 0.5 * w], translation=[0.0, hc + H + 0.5 * w, 0.0]))
    return WallTree(b, root, invert=False, geometry=ConicalHopper(R, H, r_o, a, w, hc))


# -- filling ------------------------------------------------------------------------------------
#
# A fill adds to the bed. Replacing every grain (set_positions) also resets every grain's
# velocity, spin, mass and warm starts, which is right for a first fill and wrong for a
# second layer poured onto a settled bed; so lattice_fill appends with add_grains unless
# told to replace, and skips lattice sites that would overlap a grain already there.
#
# A fill that silently comes out empty (a container whose invert flag was forgotten puts
# every site "inside the metal"; a box outside the domain) costs a whole run before it is
# noticed, so a fill that keeps nothing, or far fewer sites than the box holds, raises and
# says which test dropped them.
#
# On a periodic axis whose period the box spans, the lattice tiles the period: the spacing
# is stretched to period / floor(period / spacing), so the last site and the first one's
# image across the seam are one spacing apart, as every other pair of neighbours.


def _periodic_axes(sim) -> tuple[bool, bool, bool]:
    return tuple(bool(p) for p in sim._sim.get_periodic())


def _overlapping(points: np.ndarray, r_new: float, others: np.ndarray, r_others: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray, periodic) -> np.ndarray:
    """Mask of the points whose sphere of radius r_new overlaps one of the others'
    (minimum image on periodic axes): cells of at least two largest radii, so an
    overlapping pair is in the same or a neighbouring cell."""
    bad = np.zeros(len(points), dtype=bool)
    if not len(others) or not len(points):
        return bad
    period = hi - lo
    size = 2.0 * max(r_new, float(r_others.max()))
    both = np.concatenate([points, others])
    box_lo = np.where(periodic, lo, both.min(axis=0) - size)
    extent = np.where(periodic, period, both.max(axis=0) + size - box_lo)
    n_cells = np.maximum(1, np.floor(extent / size)).astype(np.int64)
    while float(np.prod(n_cells.astype(np.float64))) > 2.0 ** 60:   # a key must fit in int64
        n_cells = np.maximum(1, n_cells // 2)
    cell = extent / n_cells

    def cells(x):
        return np.clip(np.floor((x - box_lo) / cell).astype(np.int64), 0, n_cells - 1)

    def keys(c):
        return (c[:, 0] * n_cells[1] + c[:, 1]) * n_cells[2] + c[:, 2]

    c_others = cells(others)
    order = np.argsort(keys(c_others), kind="stable")
    sorted_keys = keys(c_others)[order]
    c_points = cells(points)
    for offset in np.ndindex(3, 3, 3):
        c = c_points + np.asarray(offset) - 1
        inside = np.ones(len(c), dtype=bool)
        for a in range(3):
            if periodic[a]:
                c[:, a] %= n_cells[a]
            else:
                inside &= (c[:, a] >= 0) & (c[:, a] < n_cells[a])
        k = keys(np.where(inside[:, None], c, 0))
        first = np.searchsorted(sorted_keys, k, "left")
        last = np.where(inside, np.searchsorted(sorted_keys, k, "right"), first)
        for j in range(int((last - first).max(initial=0))):
            sel = np.flatnonzero(first + j < last)
            other = order[first[sel] + j]
            gap = points[sel] - others[other]
            gap = np.where(periodic, gap - period * np.round(gap / period), gap)
            reach = r_new + r_others[other]
            bad[sel[np.einsum("ij,ij->i", gap, gap) < reach * reach]] = True
    return bad


def lattice_fill(sim, walls=None, lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0), radius: float | None = None,
                 spacing: float | None = None, jitter: float = 0.0, seed: int = 0, *, margin: float = 1.15,
                 region: Callable | None = None, count: int | None = None, min_fraction: float = 0.25,
                 replace: bool = False, place: bool = True) -> np.ndarray:
    """Add grains on a jittered cubic lattice in the box ``[lo, hi]``, kept clear of walls
    and of the grains already there.

    Lattice centres are ``lo + spacing * (i, j, k)`` up to ``hi`` (``spacing`` default
    ``2.05 radius``), each moved by a uniform offset in ``[-jitter, jitter]`` per axis
    (``seed`` fixes it; lattice neighbours cannot overlap while ``jitter <= (spacing -
    2 radius) / (2 sqrt 3)``). An offset that would leave the domain is reversed, so every
    centre is inside it. On a periodic axis of the domain that the box spans, the lattice
    tiles the period instead (spacing stretched to ``period / floor(period / spacing)``,
    sites at half a spacing from the faces): no two grains meet across the seam. A site is
    kept if ``sim.wall_sdf_at(wall, centre) > radius * margin`` for every wall in ``walls``
    (default: all of them), the distance the narrow phase itself reads, if
    ``region(points) -> bool mask`` allows it, and if its grain would overlap no grain
    already in the simulation. ``radius`` defaults to the simulation's grain radius (base
    radius times global scale); a different one is given to the new grains.

    The kept grains are **added** (``add_grains``: every grain already there keeps its
    state). ``replace=True`` makes them the simulation's only grains instead
    (``set_positions``, which resets every per-grain value, masses included);
    ``place=False`` only returns the centres. ``count`` asks for that many grains: the
    lowest ``count`` sites (by y) are taken.

    Raises ValueError, saying which test dropped the sites (the domain, ``region``, a wall
    and whether it needs ``invert=True``, the grains already there), when nothing fits,
    when fewer than ``count`` fit, or, without ``count``, when fewer than ``min_fraction``
    of the lattice sites in the box (and the region) fit (pass ``min_fraction=0`` for a
    fill that is meant to keep few); and when the fill would exceed the capacity. Returns the added centres (float32, (N, 3)).
    """
    base_radius = float(sim._sim.base_radius * sim._sim.global_scale)
    r = base_radius if radius is None else _size("radius", radius)
    d = 2.05 * r if spacing is None else _size("spacing", spacing)
    j = finite_float("jitter", jitter, minimum=0.0)
    lo_ = np.array(float_vector("lo", lo, 3))
    hi_ = np.array(float_vector("hi", hi, 3))
    if (hi_ < lo_).any():
        raise ValueError(f"hi {hi_} must not be below lo {lo_}")
    if count is not None:
        count = whole_number("count", count, minimum=1)
    dom_lo, dom_hi = (np.asarray(v, dtype=np.float64) for v in sim.get_domain())
    periodic = np.array(_periodic_axes(sim))
    period = dom_hi - dom_lo

    axes, tiled = [], np.zeros(3, dtype=bool)
    for a in range(3):
        if periodic[a] and hi_[a] - lo_[a] + d > period[a]:   # the lattice would reach round the seam
            n_a = max(1, int(math.floor(period[a] / d + 1e-9)))
            axes.append(dom_lo[a] + (np.arange(n_a) + 0.5) * (period[a] / n_a))
            tiled[a] = True
        else:
            axes.append(lo_[a] + d * np.arange(int(math.floor((hi_[a] - lo_[a]) / d + 1e-9)) + 1))
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    n_sites = len(P)
    dropped: dict[str, int] = {}

    def drop(mask: np.ndarray, why: str) -> None:
        n = int((~mask & keep).sum())
        if n:
            dropped[why] = dropped.get(why, 0) + n
        keep[:] &= mask

    keep = np.ones(n_sites, dtype=bool)
    inside = ((P >= dom_lo) & (P <= dom_hi)) | tiled
    drop(inside.all(axis=1), "outside the domain (set_domain)")
    if j > 0:
        offset = np.random.default_rng(seed).uniform(-j, j, P.shape)
        moved = P + offset
        out = ~tiled & ((moved < dom_lo) | (moved > dom_hi))
        P = np.where(out, P - offset, moved)
        P = np.where(tiled, dom_lo + np.mod(P - dom_lo, period), P)
    P = np.ascontiguousarray(P, dtype=np.float32)
    if region is not None:
        mask = np.asarray(region(P), dtype=bool)
        if mask.shape != (n_sites,):
            raise ValueError(f"region must return a boolean mask of shape ({n_sites},), got {mask.shape}")
        drop(mask, "outside region")
    n_asked = n_sites - dropped.get("outside region", 0)   # the sites in the box and the region
    wall_ids = range(sim.num_walls) if walls is None else ([walls] if np.isscalar(walls) else list(walls))
    solid = {}
    for w in wall_ids:
        if keep.any():
            idx = np.flatnonzero(keep)
            sdf = np.asarray(sim.wall_sdf_at(w, P[idx]))
            solid[w] = int((sdf < 0).sum()), len(idx)
            clear = np.ones(n_sites, dtype=bool)
            clear[idx[sdf <= r * float(margin)]] = False
            drop(clear, f"inside or too near wall {w}")
    if not replace and sim.num_particles and keep.any():
        idx = np.flatnonzero(keep)
        near = _overlapping(P[idx].astype(np.float64), r, np.asarray(sim.get_positions(), np.float64),
                            np.asarray(sim.get_radii(), np.float64), dom_lo, dom_hi, periodic)
        clear = np.ones(n_sites, dtype=bool)
        clear[idx[near]] = False
        drop(clear, "overlapping a grain already there")
    kept = np.flatnonzero(keep)
    if count is not None and len(kept) >= count:
        kept = kept[np.argsort(P[kept, 1], kind="stable")[:int(count)]]
    wanted = int(count) if count is not None else math.ceil(float(min_fraction) * n_asked)
    if len(kept) == 0 or len(kept) < wanted:
        raise ValueError(_fill_report(len(kept), n_sites, n_asked, count, min_fraction, dropped, solid, lo_, hi_,
                                      d, r, dom_lo, dom_hi))
    P = np.ascontiguousarray(P[kept])
    total = len(P) + (0 if replace else sim.num_particles)
    if total > sim.capacity:
        raise ValueError(f"the fill would hold {total} grains, more than the simulation's capacity {sim.capacity}")
    if place:
        if replace:
            sim.set_positions(P)
            if abs(r - base_radius) > 1e-6 * base_radius:
                sim.set_radii(np.full(len(P), r, np.float32))
        else:
            sim.add_grains(P, radii=None if abs(r - base_radius) <= 1e-6 * base_radius
                           else np.full(len(P), r, np.float32))
    return P


def _fill_report(n_kept, n_sites, n_asked, count, min_fraction, dropped, solid, lo, hi, spacing, radius,
                 dom_lo, dom_hi) -> str:
    """Why a fill kept too few sites, and what to check."""
    asked = f"{count} grains were asked for" if count is not None else \
        f"at least {min_fraction:g} of the {n_asked} in the region were expected (min_fraction)"
    def box(a):
        return "(" + ", ".join(f"{float(x):g}" for x in a) + ")"

    lines = [f"lattice_fill kept {n_kept} of the {n_sites} lattice sites in the box {box(lo)} .. {box(hi)} "
             f"(spacing {spacing:g}, radius {radius:g}); {asked}. Dropped:"]
    lines += [f"  {n} {why}" for why, n in dropped.items()] or ["  none: the box holds too few sites"]
    hints = []
    for w, (n_solid, n_seen) in solid.items():
        if n_solid > 0.5 * n_seen:
            hints.append(f"most sites are inside the solid of wall {w} (its SDF < 0): a container must be added "
                         "with invert=True (a builder's tree.add_to(sim, ...) sets it)")
    if "outside the domain (set_domain)" in dropped:
        hints.append(f"the box reaches outside the domain {box(dom_lo)} .. {box(dom_hi)}")
    if "overlapping a grain already there" in dropped:
        hints.append("grains already fill part of the box: fill above the bed, or pass replace=True to start anew")
    if n_sites < 8 or (np.asarray(hi) - np.asarray(lo) < spacing).any():
        hints.append("the box is less than a spacing wide on some axis: check lo, hi and spacing")
    hints.append("check invert, the domain, lo/hi and spacing" if not hints else
                 "(pass min_fraction=0 if so few sites are meant)")
    return "\n".join(lines + ["Check: " + "; ".join(hints)])


# -- bed preparation: size distributions, regions, growth, pouring --------------------------------

class SizeDistribution:
    """Grain diameters to draw from: a sieve table or a lognormal, by number or by mass.

    ``basis="mass"`` reads the distribution as the mass (volume) fraction of grains of
    each size, as a sieve analysis gives it; ``"number"`` as the fraction of grains.
    Draws are always grains, so a mass basis is turned into the number distribution that
    has it (a grain of diameter d carries d^3 of the mass). Build one with
    :meth:`table`, :meth:`lognormal` or :meth:`mono`, and draw with :meth:`sample`.
    """

    def __init__(self, kind: str, params: tuple, basis: str):
        if basis not in ("number", "mass"):
            raise ValueError(f"basis must be 'number' or 'mass', got {basis!r}")
        self.kind, self.params, self.basis = kind, params, basis

    @classmethod
    def mono(cls, diameter: float) -> "SizeDistribution":
        return cls("mono", (finite_float("diameter", diameter, minimum=0.0, strict_minimum=True),), "number")

    @classmethod
    def table(cls, diameters, cumulative, basis: str = "mass") -> "SizeDistribution":
        """Sizes ``d_0 < d_1 < ... < d_k`` and the fraction finer than each,
        ``0 = F_0 <= ... <= F_k = 1`` (a cumulative sieve curve); within a class
        ``[d_{i-1}, d_i]`` the fraction (of the basis) is spread evenly over d."""
        d = np.asarray(diameters, dtype=np.float64).ravel()
        f = np.asarray(cumulative, dtype=np.float64).ravel()
        if d.size < 2 or d.shape != f.shape:
            raise ValueError(f"a size table needs at least 2 sizes and one cumulative fraction each, got "
                             f"{d.size} sizes and {f.size} fractions")
        if not (np.isfinite(d).all() and d[0] > 0 and (np.diff(d) > 0).all()):
            raise ValueError(f"table diameters must be positive and strictly increasing, got {d.tolist()}")
        if not (np.isfinite(f).all() and f[0] == 0.0 and f[-1] == 1.0 and (np.diff(f) >= 0).all()):
            raise ValueError(f"cumulative fractions must rise from 0 to 1, got {f.tolist()}")
        return cls("table", (d, f), basis)

    @classmethod
    def lognormal(cls, median: float, sigma: float, basis: str = "number",
                  clip: tuple[float, float] | None = None) -> "SizeDistribution":
        """``ln d`` normal about ``ln median`` with standard deviation ``sigma``, in the
        basis given (the mass median of a number lognormal is ``median exp(3 sigma^2)``,
        Hatch & Choate), optionally cut to ``clip = (d_min, d_max)`` (redrawn outside)."""
        m = finite_float("median", median, minimum=0.0, strict_minimum=True)
        s = finite_float("sigma", sigma, minimum=0.0, strict_minimum=True)
        lo, hi = (0.0, math.inf) if clip is None else (float(clip[0]), float(clip[1]))
        if not 0 <= lo < hi:
            raise ValueError(f"clip must be (d_min, d_max) with 0 <= d_min < d_max, got {clip}")
        return cls("lognormal", (m, s, lo, hi), basis)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` diameters (float64) drawn grain by grain."""
        if self.kind == "mono":
            return np.full(int(n), self.params[0])
        if self.kind == "lognormal":
            m, s, lo, hi = self.params
            median = m * math.exp(-3 * s * s) if self.basis == "mass" else m
            out = np.empty(0)
            while out.size < n:
                d = np.exp(rng.normal(math.log(median), s, max(2 * (int(n) - out.size), 16)))
                out = np.concatenate([out, d[(d >= lo) & (d <= hi)]])
            return out[:int(n)]
        d, f = self.params
        a, b = d[:-1], d[1:]
        share = np.diff(f)
        if self.basis == "mass":  # mass even over d in a class: grains ~ d^-3 there, in all ~ (a^-2 - b^-2) / 2
            share = share / (b - a) * 0.5 * (a ** -2.0 - b ** -2.0)
        k = rng.choice(share.size, size=int(n), p=share / share.sum())
        u = rng.random(int(n))
        if self.basis == "number":
            return a[k] + u * (b[k] - a[k])
        # mass spread evenly over d: number density ~ d^-3, drawn by its inverse
        ia, ib = a[k] ** -2, b[k] ** -2
        return (ia - u * (ia - ib)) ** -0.5


class BoxRegion:
    """The box ``[lo, hi]``: where grains are placed (grow_packing, pour)."""

    def __init__(self, lo, hi):
        self.lo = np.asarray(lo, dtype=np.float64).reshape(3)
        self.hi = np.asarray(hi, dtype=np.float64).reshape(3)
        if not (np.isfinite(self.lo).all() and np.isfinite(self.hi).all() and (self.hi > self.lo).all()):
            raise ValueError(f"a box region needs finite lo < hi on every axis, got {self.lo} and {self.hi}")

    @property
    def volume(self) -> float:
        return float(np.prod(self.hi - self.lo))

    def bounds(self):
        return self.lo, self.hi

    def contains(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        return ((p >= self.lo) & (p <= self.hi)).all(axis=1)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.lo + rng.random((int(n), 3)) * (self.hi - self.lo)


class CylinderRegion:
    """The cylinder about the y axis (through ``centre = (x, z)``) of ``radius``, from
    ``y0`` to ``y1``: a silo's inside, as the builders' containers are."""

    def __init__(self, radius: float, y0: float, y1: float, centre=(0.0, 0.0)):
        self.radius = finite_float("radius", radius, minimum=0.0, strict_minimum=True)
        self.y0, self.y1 = float(y0), float(y1)
        if not self.y1 > self.y0:
            raise ValueError(f"a cylinder region needs y0 < y1, got {y0} and {y1}")
        self.centre = np.asarray(centre, dtype=np.float64).reshape(2)

    @property
    def volume(self) -> float:
        return math.pi * self.radius ** 2 * (self.y1 - self.y0)

    def bounds(self):
        c, r = self.centre, self.radius
        return np.array([c[0] - r, self.y0, c[1] - r]), np.array([c[0] + r, self.y1, c[1] + r])

    def contains(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        return (np.hypot(p[:, 0] - self.centre[0], p[:, 2] - self.centre[1]) <= self.radius) & \
            (p[:, 1] >= self.y0) & (p[:, 1] <= self.y1)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        rho = self.radius * np.sqrt(rng.random(int(n)))
        phi = 2 * math.pi * rng.random(int(n))
        y = self.y0 + (self.y1 - self.y0) * rng.random(int(n))
        return np.column_stack([self.centre[0] + rho * np.cos(phi), y, self.centre[1] + rho * np.sin(phi)])


def _region(region):
    """A region: a BoxRegion, a CylinderRegion, (lo, hi) for a box, or any object with
    their ``volume``, ``bounds()``, ``contains(points)`` and ``sample(rng, n)``."""
    if isinstance(region, (tuple, list)) and len(region) == 2:
        return BoxRegion(*region)
    if all(hasattr(region, a) for a in ("volume", "bounds", "contains", "sample")):
        return region
    raise TypeError(f"region must be a BoxRegion, a CylinderRegion, (lo, hi) or an object with volume, bounds(), "
                    f"contains() and sample(), got {region!r}")


def _clear_of_walls(sim, walls, points, radii) -> np.ndarray:
    """Which points lie at least their radius inside every wall (the distance the narrow
    phase reads)."""
    ok = np.ones(len(points), dtype=bool)
    wall_ids = range(sim.num_walls) if walls is None else ([walls] if np.isscalar(walls) else list(walls))
    for w in wall_ids:
        if ok.any():
            idx = np.flatnonzero(ok)
            sdf = np.asarray(sim.wall_sdf_at(w, np.ascontiguousarray(points[idx], np.float32)), np.float64)
            ok[idx[sdf < radii[idx]]] = False
    return ok


def _inverse_masses(radii, density):
    if density is None:
        return None
    rho = finite_float("density", density, minimum=0.0, strict_minimum=True)
    return (1.0 / (rho * 4.0 / 3.0 * math.pi * np.asarray(radii, np.float64) ** 3)).astype(np.float32)


class Packing(NamedTuple):
    """What :func:`grow_packing` made: the new grains' indices, their packing fraction in
    the region (their volume over its volume), the largest overlap left, and the
    relaxation steps it took."""
    indices: np.ndarray
    packing_fraction: float
    max_overlap: float
    steps: int


def grow_packing(sim, region, packing_fraction: float, sizes: SizeDistribution, *, walls=None,
                 rate: float = 0.02, start_factor: float = 0.5, seed: int = 0, material: int = 0,
                 density: float | None = None, steps_per_growth: int = 4, tolerance: float = 1e-3,
                 max_steps: int = 20_000) -> Packing:
    """Fill ``region`` to ``packing_fraction`` by growing grains in place, and add them.

    Grains are drawn from ``sizes`` until their volume is ``packing_fraction`` of the
    region's, put at random in it (clear of ``walls``, default all, at their starting
    radius) at ``start_factor`` times their radius, and grown by the factor ``1 + rate``
    every ``steps_per_growth`` relaxation steps (``sim.step()``: overlaps projected out,
    no dynamics, the grains already there pushed too) until they reach their radius;
    then relaxed until no overlap exceeds ``tolerance`` times the smallest radius
    (upstream's ``set_growth_params(rate, new_factor)`` is this ``rate`` and
    ``start_factor``). ``density`` gives the new grains solid-sphere masses (default:
    unit mass), ``material`` their material id. Raises ValueError if the overlaps do not
    go within ``max_steps`` (too dense a packing for growth, about 0.6 and above).
    """
    reg = _region(region)
    phi = float(packing_fraction)
    if not (math.isfinite(phi) and 0 < phi < 0.74):
        raise ValueError(f"packing_fraction must be in (0, 0.74), got {packing_fraction!r}")
    if not isinstance(sizes, SizeDistribution):
        raise TypeError(f"sizes must be a SizeDistribution, got {sizes!r}")
    g = finite_float("rate", rate, minimum=0.0, strict_minimum=True)
    f0 = float(start_factor)
    if not 0 < f0 <= 1:
        raise ValueError(f"start_factor must be in (0, 1], got {start_factor!r}")
    rng = np.random.default_rng(seed)
    target = phi * reg.volume
    d = np.empty(0)
    while (math.pi / 6) * float((d ** 3).sum()) < target:
        d = np.concatenate([d, sizes.sample(max(64, d.size), rng)])
    cum = (math.pi / 6) * np.cumsum(d ** 3)
    k = int(np.searchsorted(cum, target))          # the grain that reaches the target
    k = k + 1 if k == 0 or abs(cum[k] - target) < abs(cum[k - 1] - target) else k
    radii = 0.5 * d[:k]
    pos, todo = np.empty((k, 3)), np.arange(k)
    for _ in range(1000):
        cand = reg.sample(rng, todo.size)
        ok = _clear_of_walls(sim, walls, cand, f0 * radii[todo])
        pos[todo[ok]] = cand[ok]
        todo = todo[~ok]
        if not todo.size:
            break
    else:
        raise ValueError("could not place the grains clear of the walls in the region")
    new = sim.add_grains(pos, radii=f0 * radii, inv_mass=_inverse_masses(radii, density), material=material)
    all_radii = np.asarray(sim.get_radii(), np.float64)
    factor, steps = f0, 0
    while True:
        for _ in range(steps_per_growth):
            sim.step()
        steps += steps_per_growth
        if factor >= 1.0:
            if sim.max_overlap() <= tolerance * float(radii.min()):
                break
        else:
            factor = min(1.0, factor * (1.0 + g))
            all_radii[new] = factor * radii
            sim.set_radii(all_radii.astype(np.float32))
        if steps >= max_steps:
            raise ValueError(f"grow_packing: overlaps of {sim.max_overlap():.3g} left after {steps} relaxation "
                             f"steps at packing fraction {phi}; lower it, or allow more max_steps")
    return Packing(new, float((4 / 3) * math.pi * (radii ** 3).sum() / reg.volume), float(sim.max_overlap()), steps)


class Pour(NamedTuple):
    """What :func:`pour` did: the inserted grains' indices, the simulated time it ran,
    and the grains it could not place (the region was too full when their turn came)."""
    indices: np.ndarray
    duration: float
    not_inserted: int


def _free_places(sim, region, radii, rng, walls, attempts: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions in the region for as many of these radii as fit, clear of the grains
    there, of each other and of the walls; returns (positions, which radii fit)."""
    lo, hi = region.bounds()
    r_max = float(radii.max())
    x = np.asarray(sim.get_positions(), np.float64)
    r = np.asarray(sim.get_radii(), np.float64)
    near = ((x >= lo - 2 * r_max - r[:, None]) & (x <= hi + 2 * r_max + r[:, None])).all(axis=1)
    xs, rs = x[near], r[near]
    placed, fits = [], np.zeros(len(radii), dtype=bool)
    for k, ri in enumerate(radii):
        for _ in range(attempts):
            p = region.sample(rng, 1)
            if not _clear_of_walls(sim, walls, p, np.array([ri]))[0]:
                continue
            if len(xs) and (np.linalg.norm(xs - p[0], axis=1) < rs + ri).any():
                continue
            placed.append(p[0])
            fits[k] = True
            xs, rs = np.vstack([xs, p]), np.append(rs, ri)
            break
    return np.array(placed).reshape(-1, 3), fits


def pour(sim, region, rate: float, sizes: SizeDistribution, *, count: int | None = None,
         duration: float | None = None, dt: float | None = None, insert_every: float | None = None,
         velocity=(0.0, 0.0, 0.0), walls=None, material: int = 0, density: float | None = None, seed: int = 0,
         attempts: int = 100, callback=None) -> Pour:
    """Insert grains into ``region`` at ``rate`` grains per unit time while the simulation
    runs, as LIGGGHTS' ``fix insert/rate/region`` fills a silo.

    Every ``insert_every`` (default: the time a grain takes to fall through the region
    under gravity from rest, or less if the grains due then would fill more than a tenth
    of the region's volume; at least 20 steps) the grains due by then (``rate`` times the
    time, fractions carried over) are drawn from ``sizes`` and put at random in the
    region where they overlap no grain, each other or a wall, with ``velocity``; a grain
    that finds no place in ``attempts`` tries waits for the next insertion. Pouring stops
    once ``count`` grains are in, or after ``duration`` (the last period cut to it, with
    its share of the grains); then it returns, the grains still falling. ``density`` gives
    solid-sphere masses (default unit mass), ``material`` the material id;
    ``callback(sim, inserted)`` runs after each insertion. ``dt`` defaults to
    ``sim.get_dt()``.
    """
    reg = _region(region)
    q = finite_float("rate", rate, minimum=0.0, strict_minimum=True)
    if count is None and duration is None:
        raise TypeError("pour needs count= or duration= to know when to stop")
    step = float(sim.get_dt()) if dt is None else finite_float("dt", dt, minimum=0.0, strict_minimum=True)
    if not step > 0:
        raise ValueError("pour needs a time step: pass dt or call sim.set_dt first")
    if not isinstance(sizes, SizeDistribution):
        raise TypeError(f"sizes must be a SizeDistribution, got {sizes!r}")
    lo, hi = reg.bounds()
    g = float(np.linalg.norm(sim.get_gravity()))
    rng = np.random.default_rng(seed)
    if insert_every is None:
        # a free fall through the region, but no batch of more than a tenth of its volume
        fall = math.sqrt(2 * float(np.max(hi - lo)) / g) if g > 0 else math.inf
        grain = (math.pi / 6) * float(np.mean(sizes.sample(256, np.random.default_rng(seed)) ** 3))
        every = max(int(min(fall, 0.1 * reg.volume / (q * grain)) / step), 20)
    else:
        every = max(int(round(finite_float("insert_every", insert_every, minimum=0.0, strict_minimum=True) / step)), 1)
    v0 = np.asarray(velocity, dtype=np.float64).reshape(3)
    inserted: list[np.ndarray] = []
    due, waiting = 0.0, np.empty(0)
    total, steps = 0, 0
    limit = math.inf if count is None else int(count)
    end = math.inf if duration is None else math.ceil(float(duration) / step - 1e-9)  # in steps
    while total < limit and steps < end:
        interval = int(min(every, end - steps))     # the last one ends at the duration
        due += q * interval * step
        n_new = int(min(math.floor(due + 1e-9), limit - total - waiting.size))
        due -= n_new
        radii = np.concatenate([waiting, 0.5 * sizes.sample(n_new, rng)]) if n_new > 0 else waiting
        if radii.size:
            pos, fits = _free_places(sim, reg, radii, rng, walls, attempts)
            if fits.any():
                idx = sim.add_grains(pos, velocities=np.tile(v0, (len(pos), 1)), radii=radii[fits],
                                     inv_mass=_inverse_masses(radii[fits], density), material=material)
                inserted.append(idx)
                total += len(pos)
                if callback is not None:
                    callback(sim, idx)
            waiting = radii[~fits]
        sim.run(interval, step)
        steps += interval
    return Pour(np.concatenate(inserted) if inserted else np.empty(0, np.int64), steps * step, int(waiting.size))
