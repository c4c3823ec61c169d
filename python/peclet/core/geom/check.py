"""A user's check of a wall tree: phantom surfaces of the min / max bound, and thin walls.

The narrow phase reads the exact distance to a wall (``closest_point.h``), so a bound that
reads a surface where none was drawn no longer stops grains; but ``wall_sdf_at`` and what is
built on it (a fill's clearance) still read the bound, and where the two differ every contact
costs an exact search. A wall thinner than a grain travels in a step can be crossed between
two contact searches. :func:`check` finds both by sampling:

* phantom surfaces: sample points on the grains' side within a grain's reach of the wall by
  the bound (``bound < grain_radius + travel_per_step``) where the exact distance exceeds the
  bound by more than ``tolerance * grain_radius``;
* thin walls: from every sample within reach whose nearest wall point lies on a face (not
  an edge), a march through the wall along the inward normal (sphere tracing by the
  depth, which never oversteps) to where the grains' side begins again through a face
  turned the other way (within 45 degrees: a plate, not the tip of an edge's wedge); a
  wall is thin where that is less than ``travel_per_step``. A face shared by two voids (a
  wall of no thickness) is found this way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["CheckReport", "check_wall"]

#: samples of a domain at most (the grid coarsens to stay below it)
MAX_SAMPLES = 1_000_000
#: sphere-tracing steps through a wall
MARCH_STEPS = 64


@dataclass
class Finding:
    """One region of trouble: its samples' bounding box, how many, and its worst sample."""

    lo: np.ndarray
    hi: np.ndarray
    count: int
    point: np.ndarray
    value: float          # phantom: exact - bound at the worst sample; thin: thickness there
    bound: float = math.nan
    exact: float = math.nan


@dataclass
class CheckReport:
    grain_radius: float
    travel_per_step: float
    samples: int
    near: int                       # samples within reach of the wall
    phantom: list = field(default_factory=list)
    thin: list = field(default_factory=list)
    bound_leaves: bool = False      # the tree has leaves that are bounds (the ellipsoid)
    tolerance: float = 0.0
    name: str = "wall"

    @property
    def ok(self) -> bool:
        return not self.phantom and not self.thin

    def __str__(self) -> str:
        r = self.grain_radius
        lines = [f"{self.name} check: {self.samples} samples, {self.near} within reach "
                 f"(grain radius {r:g}, travel per step {self.travel_per_step:g})"]
        if self.bound_leaves:
            lines.append("  the tree has bound leaves (ellipsoid): near them the distance stays a bound and is not checked")
        if not self.phantom:
            lines.append(f"  phantom surfaces: none (bound and distance agree within {self.tolerance:g} r)")
        else:
            total = sum(f.count for f in self.phantom)
            lines.append(f"  phantom surfaces: {total} samples in {len(self.phantom)} region(s) where the bound "
                         f"(wall_sdf_at) reads the wall nearer than it is. The solver reads the true distance "
                         f"there (at the cost of an exact search per contact); wall_sdf_at, and a fill's "
                         f"clearance, read the bound:")
            for f in self.phantom:
                lines.append(f"    {_count(f.count)} in {_box(f)}: worst at {_pt(f.point)}: bound {f.bound:.4g} "
                             f"({f.bound / r:.3g} r), distance {f.exact:.4g} ({f.exact / r:.3g} r)")
        if not self.thin:
            lines.append(f"  thin walls: none thinner than the travel per step {self.travel_per_step:g}")
        else:
            lines.append(f"  thin walls: {len(self.thin)} region(s) thinner than the travel per step "
                         f"{self.travel_per_step:g}, which a grain may cross between two contact searches:")
            for f in self.thin:
                lines.append(f"    {_count(f.count)} in {_box(f)}: thinnest {f.value:.4g} at {_pt(f.point)}")
        return "\n".join(lines)


def _count(n: int) -> str:
    return f"{n} sample" + ("" if n == 1 else "s")


def _pt(p) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in p) + ")"


def _box(f: Finding) -> str:
    return f"[{_pt(f.lo)} .. {_pt(f.hi)}]"


def _samples(region, spacing: float) -> np.ndarray:
    """Points of a domain ((lo), (hi)) on a grid of `spacing` (coarsened to MAX_SAMPLES), or
    the given points (M, 3)."""
    arr = np.asarray(region, dtype=np.float64)
    if arr.ndim == 2 and arr.shape == (2, 3):
        lo, hi = arr
        if not (hi > lo).all():
            raise ValueError(f"the domain's hi {hi} must exceed its lo {lo} on every axis")
        ext = hi - lo
        h = max(spacing, float(np.prod(ext) / MAX_SAMPLES) ** (1.0 / 3.0))
        axes = [lo[k] + h * (np.arange(max(1, int(ext[k] / h))) + 0.5) for k in range(3)]
        X, Y, Z = np.meshgrid(*axes, indexing="ij")
        return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    if arr.ndim == 2 and arr.shape[1] == 3:
        return arr
    raise ValueError(f"region must be a domain ((xlo, ylo, zlo), (xhi, yhi, zhi)) or points (M, 3), "
                     f"got shape {arr.shape}")


_NEIGHBOURS = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1),
               (0, 1, -1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1)]


def _regions(points: np.ndarray, link: float):
    """Samples grouped into regions: connected through cells of size `link` that touch
    (faces, edges or corners); each region as its indices, largest first."""
    cell = np.floor(points / link).astype(np.int64)
    keys = {tuple(c): i for i, c in enumerate(cell)}
    parent = list(range(len(points)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    for i, c in enumerate(cell):
        for d in _NEIGHBOURS:
            j = keys.get((c[0] + d[0], c[1] + d[1], c[2] + d[2]))
            if j is not None:
                a, b = find(i), find(j)
                if a != b:
                    parent[a] = b
    groups = {}
    for i in range(len(points)):
        groups.setdefault(find(i), []).append(i)
    out = [np.asarray(g) for g in groups.values()]
    return sorted(out, key=len, reverse=True)


def check_wall(bound, exact, region, grain_radius: float, travel_per_step: float, *, spacing: float | None = None,
               tolerance: float = 0.02, bound_leaves: bool = False, max_regions: int = 8) -> CheckReport:
    """The check on a wall given as two functions of points (M, 3) in the grains' sign
    (positive where grains may be): `bound` (the min / max value) and `exact` (the distance).
    `region` is a domain ((lo), (hi)) sampled on a grid of `spacing` (default half the grain
    radius) or sample points (M, 3). See the module notes."""
    r = float(grain_radius)
    travel = float(travel_per_step)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"grain_radius must be a finite number > 0, got {grain_radius!r}")
    if not (math.isfinite(travel) and travel >= 0):
        raise ValueError(f"travel_per_step must be a finite number >= 0, got {travel_per_step!r}")
    h = 0.5 * r if spacing is None else float(spacing)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing!r}")
    p = _samples(region, h)
    reach = r + travel
    b = np.asarray(bound(p), np.float64)
    cand = (b >= 0) & (b < reach)
    pc = p[cand]
    e, grad = exact(pc)
    e = np.asarray(e, np.float64)
    report = CheckReport(r, travel, len(p), int(((e >= 0) & (e < reach)).sum()), bound_leaves=bound_leaves,
                         tolerance=tolerance)
    link = 2.0 * h
    # phantom surfaces
    gap = e - b[cand]
    bad = gap > tolerance * r
    if bad.any():
        idx = np.nonzero(bad)[0]
        for g in _regions(pc[idx], link)[:max_regions]:
            k = idx[g[np.argmax(gap[idx][g])]]
            report.phantom.append(Finding(pc[idx][g].min(0), pc[idx][g].max(0), len(g), pc[k], float(gap[k]),
                                          float(b[cand][k]), float(e[k])))
    # thin walls: from the nearest wall point of every sample within reach, through the wall
    near = (e >= 0) & (e < reach)
    if near.any():
        n = np.asarray(grad, np.float64)[near]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        q = pc[near] - e[near, None] * n
        # a step in (a thousandth of a radius, well above float32 rounding): on a face (not
        # at an edge, whose wedge the normal need not enter) the nearest free point from
        # there is q again, at that distance; past a face of no thickness it is free space
        noise = 1e-6 * max(1.0, float(np.abs(p).max()))
        step = max(1e-3 * r, 100.0 * noise)
        e1, g1 = (np.asarray(a, np.float64) for a in exact(q - step * n))
        face = np.abs(np.abs(e1) - step) < 0.1 * step
        t = np.full(len(q), step)
        exited = face & (e1 > 0)
        back = np.zeros((len(q), 3))               # the far face's outward normal where the march left
        back[exited] = g1[exited]
        active = np.nonzero(face & ~exited)[0]
        for _ in range(MARCH_STEPS):
            if active.size == 0:
                break
            x = q[active] - t[active, None] * n[active]
            v, g = (np.asarray(a, np.float64) for a in exact(x))
            depth = -v                                          # > 0 inside the wall
            out = depth < -noise
            exited[active[out]] = True
            back[active[out]] = g[out]
            t[active[~out]] += np.maximum(depth[~out], noise)
            active = active[~out & (t[active] < travel)]
        t = np.where(face & (e1 > 0), 0.0, t)
        # a plate: the far face faces the other way (within 45 degrees), not the tip of an
        # edge's wedge, which the march leaves through a face at an angle
        exited &= (back * n).sum(axis=1) < -math.cos(math.radians(45.0))
        thin = exited & (t < travel)
        if thin.any():
            idx = np.nonzero(thin)[0]
            for g in _regions(q[idx], link)[:max_regions]:
                k = idx[g[np.argmin(t[idx][g])]]
                report.thin.append(Finding(q[idx][g].min(0), q[idx][g].max(0), len(g), q[k], float(t[k])))
    return report
