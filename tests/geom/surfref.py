"""Brute-force reference for the exact distance to a CSG solid's boundary (float64 numpy).

Independent of peclet's closest-point search (no Newton's method, no surface equations, no
curve or corner cases): the boundary of S = {h <= 0} (h = side * f, f the tree's min / max
value, side the sign of f at the query point) lies on the leaves' surfaces, so

1. every leaf's surface is sampled on a grid of each of its parametric patches (written
   here from the primitives' definitions) in world coordinates;
2. a sample is a point of S if h <= 1e-12 there (the tree's value is exact in sign for
   every leaf, the ellipsoid's bound included; the allowance is float64 rounding of a sample
   that lies on a leaf's surface, where h is that leaf's value, zero); where two neighbouring samples disagree, the
   patch crosses the boundary of S between them, and bisection along the patch finds the
   crossing (a point of S's boundary: an edge of S);
3. the distance is the smallest distance from p to a sample in S or a crossing, after
   zooming: around the best few samples of each patch that could still hold the minimum, a
   finer grid, three times finer per level, until the grid is below 1e-8.

Members and crossings are points of S, so every level is an upper bound; the zoom makes
it converge to the minimum over the patches (for a smooth face quadratically in the grid
spacing, for an edge the crossings lie on the edge itself).
"""

from __future__ import annotations

import math

import numpy as np

import georef as ref

TAU = 2.0 * math.pi
EPS = 1e-12   # rounding allowance of the membership test h <= 0
SEEDS_PER_PATCH = 4


class Patch:
    """A parametric chart of a surface piece: local point = fn(u, v) for u in [u0, u1],
    v in [v0, v1], placed by x_world = A x_local + b; `metric` converts parameter steps to
    lengths; `mask(local points)` marks the chart's points that belong to the piece (a
    chart may cover more). No chart has a pole or apex inside its parameter rectangle's
    interior where the piece needs zooming: pieces with one (spheres, discs, cones, tori)
    get a second chart that is regular there, since zooming a window around a pole, where
    the azimuth is degenerate, cannot reach azimuths away from its centre."""

    def __init__(self, fn, u, v, metric=(1.0, 1.0), periodic=(False, False), mask=None):
        self.fn, self.u, self.v, self.metric, self.periodic, self.mask = fn, u, v, metric, periodic, mask
        self.A, self.b = np.eye(3), np.zeros(3)

    def points(self, U, V):
        """World points and whether each belongs to the piece."""
        local = self.fn(U, V)
        ok = np.ones(np.shape(U), bool) if self.mask is None else self.mask(local)
        return local @ self.A.T + self.b, ok

    def clip(self, U, V):
        if not self.periodic[0]:
            U = np.clip(U, *self.u)
        if not self.periodic[1]:
            V = np.clip(V, *self.v)
        return U, V


def _axial(axis):
    """(rho, axial) of local points about coordinate axis 1 (y) or 2 (z), and a map back."""
    others = [k for k in range(3) if k != axis]

    def to_rho(x):
        return np.hypot(x[..., others[0]], x[..., others[1]]), x[..., axis]

    def build(a, b, ax):
        out = np.zeros(np.shape(a) + (3,))
        out[..., others[0]], out[..., others[1]], out[..., axis] = a, b, ax
        return out
    return to_rho, build


def _revolved(rho_y, axis=1):
    """fn(u = azimuth, v) for a meridian map v -> (rho, axial)."""
    _, build = _axial(axis)

    def fn(U, V):
        rho, ax = rho_y(V)
        rho, ax = np.broadcast_to(rho, np.shape(U)), np.broadcast_to(ax, np.shape(U))
        return build(rho * np.cos(U), rho * np.sin(U), ax)
    return fn


def _graph(rmin, rmax, height, axis=1, metric=1.0):
    """A surface of revolution as the graph axial = height(rho) over the square about the
    axis, masked to rmin <= rho <= rmax: regular at the axis (an apex, a cusp, a disc's
    centre) where the azimuthal chart is not."""
    to_rho, build = _axial(axis)

    def fn(U, V):
        rho = np.hypot(U, V)
        return build(U, V, height(rho))

    def mask(x):
        rho, _ = to_rho(x)
        return (rho >= rmin) & (rho <= rmax)
    return Patch(fn, (-rmax, rmax), (-rmax, rmax), (metric, metric), mask=mask)


def _lateral(r0, y0, r1, y1, axis=1):
    """The band swept by the meridian segment (r0, y0)-(r1, y1), v in [0, 1] (a cone's apex
    also gets the graph chart)."""
    out = [Patch(_revolved(lambda V: (r0 + V * (r1 - r0), y0 + V * (y1 - y0)), axis), (0.0, TAU), (0.0, 1.0),
                 (max(r0, r1), math.hypot(r1 - r0, y1 - y0)), (True, False))]
    if r0 != r1:
        slope = (y1 - y0) / (r1 - r0)
        out.append(_graph(min(r0, r1), max(r0, r1), lambda rho: y0 + slope * (rho - r0), axis,
                          math.hypot(1.0, slope)))
    return out


def _annulus(ri, ro, y, axis=1):
    return [_graph(ri, ro, lambda rho: np.full_like(rho, y), axis)]


def _rect(k, s, h, e_i, e_j):
    """The face x_k = s h of a box whose other half extents are e_i, e_j (axes k+1, k+2)."""
    i, j = (k + 1) % 3, (k + 2) % 3

    def fn(U, V):
        out = np.zeros(np.shape(U) + (3,))
        out[..., k] = s * h
        out[..., i] = U
        out[..., j] = V
        return out
    return Patch(fn, (-e_i, e_i), (-e_j, e_j))


def _sphere(c, radii, mask=None):
    """An ellipsoid (a sphere if the radii are equal) about c, or the part of it where
    mask(direction from c) holds: two charts, with their poles on the y and on the x axis."""
    c = np.asarray(c, float)
    r = np.asarray(radii, float) * np.ones(3)
    out = []
    for pole in (1, 0):
        a, b = [k for k in range(3) if k != pole]

        def fn(U, V, pole=pole, a=a, b=b):
            d = np.zeros(np.shape(U) + (3,))
            d[..., pole] = np.cos(U)
            d[..., a] = np.sin(U) * np.cos(V)
            d[..., b] = np.sin(U) * np.sin(V)
            return c + r * d
        m = None if mask is None else (lambda x: mask((x - c) / r))
        out.append(Patch(fn, (0.0, math.pi), (0.0, TAU), (r.max(), r.max()), (True, True), m))
    return out


def _quarter(k, c, half, r, si, sj):
    """The quarter cylinder of radius r about the edge along axis k through c."""
    i, j = (k + 1) % 3, (k + 2) % 3
    c = np.asarray(c, float)

    def fn(U, V):  # U angle in [0, pi/2] from axis i towards axis j, V along axis k
        out = np.zeros(np.shape(U) + (3,)) + c
        out[..., i] += si * r * np.cos(U)
        out[..., j] += sj * r * np.sin(U)
        out[..., k] += V
        return out
    return Patch(fn, (0.0, math.pi / 2), (-half, half), (r, 1.0))


def leaf_patches(kind, k, window):
    """The patches of a primitive's surface in its own frame. A half-space is sampled over a
    square of half size `window` about its point nearest the origin."""
    if kind == "sphere":
        return _sphere((0, 0, 0), k[0])
    if kind == "ellipsoid":
        return _sphere((0, 0, 0), k)
    if kind == "box":
        return [_rect(a, s, k[a], k[(a + 1) % 3], k[(a + 2) % 3]) for a in range(3) for s in (-1, 1)]
    if kind == "rounded_box":
        h, rr = np.asarray(k[:3], float), k[3]
        e = h - rr
        out = [_rect(a, s, h[a], e[(a + 1) % 3], e[(a + 2) % 3]) for a in range(3) for s in (-1, 1)]
        if rr > 0:
            for a in range(3):
                i, j = (a + 1) % 3, (a + 2) % 3
                for si in (-1, 1):
                    for sj in (-1, 1):
                        c = np.zeros(3)
                        c[i], c[j] = si * e[i], sj * e[j]
                        out.append(_quarter(a, c, e[a], rr, si, sj))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        sg = np.array([sx, sy, sz], float)
                        out += _sphere(e * sg, rr, lambda d, sg=sg: (d * sg >= 0).all(axis=-1))
        return out
    if kind == "capsule":
        r, hl = k
        return (_lateral(r, -hl, r, hl) + _sphere((0, hl, 0), r, lambda d: d[..., 1] >= 0)
                + _sphere((0, -hl, 0), r, lambda d: d[..., 1] <= 0))
    if kind == "torus":
        R, r = k
        a0 = math.pi if r <= R else math.acos(-R / r)    # the arc of the tube circle with rho >= 0

        def fn(U, V):  # U azimuth, V angle on the tube circle from the outer equator
            rho = R + r * np.cos(V)
            return np.stack([rho * np.cos(U), r * np.sin(V), rho * np.sin(U)], -1)
        out = [Patch(fn, (0.0, TAU), (-a0, a0), (R + r, r), (True, r <= R))]
        # the upper and lower halves as graphs over the equatorial plane: regular at a
        # spindle's cusps and a horn torus's centre
        for sgn in (1.0, -1.0):
            out.append(_graph(max(R - r, 0.0), R + r,
                              lambda rho, sgn=sgn: sgn * np.sqrt(np.maximum(r * r - (rho - R) ** 2, 0.0)), 1, 4.0))
        return out
    if kind == "cone":
        rb, rt, hh = k
        out = _lateral(rb, -hh, rt, hh)
        if rb > 0:
            out += _annulus(0.0, rb, -hh)
        if rt > 0:
            out += _annulus(0.0, rt, hh)
        return out
    if kind in ("cylinder", "hollow_cylinder", "hollow_cylinder_shell"):
        if kind == "cylinder":
            ro, ri, hh, axis = k[0], 0.0, k[1], 1
        elif kind == "hollow_cylinder":
            ro, ri, hh, axis = k[0], k[0] - k[2], 0.5 * k[1], 1
        else:
            ro, ri, hh, axis = k[0], k[1], 0.5 * k[2], 2
        out = _lateral(ro, -hh, ro, hh, axis) + _annulus(ri, ro, hh, axis) + _annulus(ri, ro, -hh, axis)
        if ri > 0:
            out += _lateral(ri, -hh, ri, hh, axis)
        return out
    if kind == "half_space":
        n = np.asarray(k[:3], float)
        n /= np.linalg.norm(n)
        c = k[3] * n
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)

        def fn(U, V):
            return c + U[..., None] * e1 + V[..., None] * e2
        return [Patch(fn, (-window, window), (-window, window))]
    raise AssertionError(kind)


def tree_patches(tree, window):
    """Every leaf's patches, placed in the world."""
    out = []

    def walk(node, A, b):
        R = ref.quat_matrix(node.q)
        A2 = A @ (node.s * R)
        b2 = A @ np.asarray(node.t, float) + b
        if node.left is None:
            scale = abs(np.linalg.det(A2)) ** (1.0 / 3.0)
            for patch in leaf_patches(node.kind, [float(v) for v in node.params], window / scale):
                patch.A, patch.b, patch.scale = A2, b2, scale
                out.append(patch)
        else:
            walk(node.left, A2, b2)
            walk(node.right, A2, b2)
    walk(tree, np.eye(3), np.zeros(3))
    return out


def _grid(u0, u1, v0, v1, nu, nv):
    """(P, nu, nv) parameter grids over per-row ranges."""
    a = np.linspace(0.0, 1.0, nu)
    c = np.linspace(0.0, 1.0, nv)
    U = u0[:, None, None] + (u1 - u0)[:, None, None] * a[None, :, None] + 0 * c[None, None, :]
    V = v0[:, None, None] + (v1 - v0)[:, None, None] * c[None, None, :] + 0 * a[None, :, None]
    return U, V


def _members(f, patch, U, V, side):
    """World points of the chart at (U, V), and which are points of S = {side f <= EPS}."""
    X, ok = patch.points(U, V)
    return X, ok & (side * f(X.reshape(-1, 3)).reshape(np.shape(ok)) <= EPS)


def _crossings(f, side, patch, U, V, inside, steps=26):
    """Bisection along grid edges whose ends disagree: points of S's boundary on the patch.
    Rows of U, V, inside are independent grids; side is per row."""
    pts, owner = [], []
    for axis in (1, 2):
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        m = inside[tuple(a)] != inside[tuple(b)]
        if not m.any():
            continue
        row = np.nonzero(m)[0]
        ua, va, ub, vb = U[tuple(a)][m], V[tuple(a)][m], U[tuple(b)][m], V[tuple(b)][m]
        ina = inside[tuple(a)][m]
        # keep (ua, va) on the member side
        ua, ub = np.where(ina, ua, ub), np.where(ina, ub, ua)
        va, vb = np.where(ina, va, vb), np.where(ina, vb, va)
        s = side[row]
        for _ in range(steps):
            um, vm = 0.5 * (ua + ub), 0.5 * (va + vb)
            _, ins = _members(f, patch, um, vm, s)
            ua, va = np.where(ins, um, ua), np.where(ins, vm, va)
            ub, vb = np.where(ins, ub, um), np.where(ins, vb, vm)
        pts.append(np.column_stack([ua, va]))
        owner.append(row)
    if not pts:
        return np.zeros((0, 2)), np.zeros(0, int)
    return np.concatenate(pts), np.concatenate(owner)


def boundary_distance(tree, points, t_max, *, window=20.0, spacing=0.04, max_n=161, floor=1e-8, nearest=False):
    """dist(p, {side f <= 0}) for each p (side = the sign of tree.value(p)), where below
    t_max (inf where nothing of S lies within t_max on the sampled patches); with
    `nearest`, also the nearest points found (NaN where none)."""
    f = tree.value
    p = np.asarray(points, float)
    P = len(p)
    side = np.where(f(p) >= 0, 1.0, -1.0)
    best = np.full(P, np.inf)
    best_x = np.full((P, 3), np.nan)
    seeds = []  # (patch, point, u, v, du, dv, coarse distance)
    for patch in tree_patches(tree, window):
        lu = (patch.u[1] - patch.u[0]) * patch.metric[0] * patch.scale
        lv = (patch.v[1] - patch.v[0]) * patch.metric[1] * patch.scale
        nu = int(np.clip(math.ceil(lu / spacing) + 1, 9, max_n))
        nv = int(np.clip(math.ceil(lv / spacing) + 1, 9, max_n))
        U, V = _grid(np.array([patch.u[0]]), np.array([patch.u[1]]), np.array([patch.v[0]]),
                     np.array([patch.v[1]]), nu, nv)
        X, ok = patch.points(U[0], V[0])
        fx = np.where(ok, f(X.reshape(-1, 3)).reshape(nu, nv), np.nan)
        du, dv = (patch.u[1] - patch.u[0]) / (nu - 1), (patch.v[1] - patch.v[0]) / (nv - 1)
        step = math.hypot(du * patch.metric[0], dv * patch.metric[1]) * patch.scale
        for sd in (1.0, -1.0):
            own = np.nonzero(side == sd)[0]
            if own.size == 0:
                continue
            inside = sd * fx <= EPS          # NaN (off the piece) is no member
            cand_uv = [np.column_stack([U[0][inside], V[0][inside]])]
            cr, _ = _crossings(f, np.array([sd]), patch, U, V, inside[None])
            cand_uv.append(cr)
            uv = np.concatenate(cand_uv)
            if len(uv) == 0:
                continue
            Xc = patch.points(uv[:, 0], uv[:, 1])[0]
            d = np.linalg.norm(Xc[None, :, :] - p[own, None, :], axis=2)
            k = np.argmin(d, axis=1)
            dk = d[np.arange(len(own)), k]
            better = dk < best[own]
            best_x[own[better]] = Xc[k[better]]
            best[own] = np.minimum(best[own], dk)
            # a few seeds per patch, apart in space: near a pole or an apex, where one
            # parameter is degenerate, the best sample may be the pole while the minimum
            # lies at an azimuth its window does not reach
            for i, pi in enumerate(own):
                taken = []
                for j in np.argsort(d[i])[:600]:
                    if d[i, j] > t_max + step or len(taken) == SEEDS_PER_PATCH:
                        break
                    if all(np.linalg.norm(Xc[j] - Xc[m]) > 2 * step for m in taken):
                        taken.append(j)
                        seeds.append((patch, pi, uv[j, 0], uv[j, 1], 2 * du, 2 * dv, d[i, j] - step))
    # zoom every seed that could still hold a minimum below the coarse best
    seeds = [s for s in seeds if s[6] < best[s[1]]]
    g = 9
    while seeds:
        nxt = []
        by_patch = {}
        for s in seeds:
            by_patch.setdefault(id(s[0]), []).append(s)
        for group in by_patch.values():
            patch = group[0][0]
            owner = np.array([s[1] for s in group])
            cu = np.array([s[2] for s in group])
            cv = np.array([s[3] for s in group])
            du = np.array([s[4] for s in group])
            dv = np.array([s[5] for s in group])
            U, V = _grid(cu - du, cu + du, cv - dv, cv + dv, g, g)
            U, V = patch.clip(U, V)
            X, inside = _members(f, patch, U, V, side[owner][:, None, None])
            d = np.where(inside, np.linalg.norm(X - p[owner][:, None, None, :], axis=3), np.inf).reshape(len(group), -1)
            k = np.argmin(d, axis=1)
            dk = d[np.arange(len(group)), k]
            bu, bv = U.reshape(len(group), -1)[np.arange(len(group)), k], V.reshape(len(group), -1)[np.arange(len(group)), k]
            cr, row = _crossings(f, side[owner], patch, U, V, inside)
            if len(cr):
                dc = np.linalg.norm(patch.points(cr[:, 0], cr[:, 1])[0] - p[owner][row], axis=1)
                for r in range(len(group)):
                    sel = np.nonzero(row == r)[0]
                    if sel.size and dc[sel].min() < dk[r]:
                        j = sel[np.argmin(dc[sel])]
                        dk[r], bu[r], bv[r] = dc[j], cr[j, 0], cr[j, 1]
            for r, s in enumerate(group):
                if np.isfinite(dk[r]):
                    if dk[r] < best[s[1]]:
                        best[s[1]] = dk[r]
                        best_x[s[1]] = patch.points(np.array(bu[r]), np.array(bv[r]))[0]
                    cu_r, cv_r = bu[r], bv[r]
                else:
                    cu_r, cv_r = s[2], s[3]
                nu_, nv_ = s[4] / 3.0, s[5] / 3.0
                if max(nu_ * patch.metric[0], nv_ * patch.metric[1]) * patch.scale > floor:
                    nxt.append((patch, s[1], cu_r, cv_r, nu_, nv_, s[6]))
        seeds = nxt
    d = np.where(best <= t_max, best, np.inf)
    return (d, np.where(np.isfinite(d)[:, None], best_x, np.nan)) if nearest else d
