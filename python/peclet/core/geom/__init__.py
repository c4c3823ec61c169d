"""CSG trees of analytic signed-distance primitives.

Build a tree with :class:`SceneBuilder`, then either hand its encoding to
``peclet.dem.Simulation.add_analytic_wall`` or compile it (:meth:`SceneBuilder.compile`,
or :class:`Scene` on encoded arrays) to evaluate distances and gradients, e.g. to plot or
mesh a shape before simulating. Design notes: ``docs/geometry.md``.

Signed distances are negative inside the solid. Primitives sit at the origin of their
own frame; ``translation``, ``rotation`` (a quaternion x, y, z, w; normalised if not
unit) and ``scale`` (isotropic) place a node in its parent's frame:
``p_local = R(q)^T (p - t) / scale`` and the value is scaled back by ``scale``.

Primitives (``add_leaf(kind, params)``), each exact or a bound (never over-estimating
the distance, never wrong in sign):

=======================  ==================================================  =====
kind (code)              params                                              value
=======================  ==================================================  =====
sphere (1)               [radius]                                            exact
hollow_cylinder (2)      [r_outer, height, thickness], along y, full height  exact
box (3)                  [hx, hy, hz] half extents                           exact
hollow_cylinder_shell    [r_outer, r_inner, height], along z, full height    exact
(4)
capsule (5)              [radius, half_length], segment along y              exact
torus (6)                [R, r], ring in the xz plane (r > R: spindle)       exact
cone (7)                 [r_bottom, r_top, half_height], along y             exact
ellipsoid (8)            [rx, ry, rz] semi-axes                              bound
cylinder (10)            [radius, half_height], along y, flat caps           exact
half_space (11)          [nx, ny, nz, d]: solid where n.p <= d |n|           exact
rounded_box (12)         [hx, hy, hz, rounding], rounding <= min(h)          exact
mesh (13)                ``add_mesh`` / ``add_mesh_file`` (STL, OBJ, PLY)    exact
grid (0)                 ``add_grid`` / ``add_grid_from``: sampled SDF       approx.
=======================  ==================================================  =====

Operators: union = min (exact outside, a bound inside), intersection = max (exact inside
an intersection of convex solids, a bound outside), difference ``a - b`` = max(a, -b).
:meth:`Scene.distance` returns that min / max; :meth:`Scene.distance_exact` the Euclidean
distance to the solid's boundary, found where min / max is only a bound (what the
solver's narrow phase reads), and :meth:`Scene.check` shows where the two differ.
Kind codes and the 3-int / 16-real node layout are upstream's, so encoded trees are
portable. Every malformed tree or argument raises ``TypeError`` (wrong type or dtype),
``IndexError`` (a node or root that does not exist) or ``ValueError`` (anything else),
with a message naming the offending node or argument.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from peclet import _peclet
from peclet._validate import (F32_MAX, F32_TINY, finite_float, float_array, float_or_infinity, float_vector, index,
                              node_arrays, tree_root, unit_quaternion, whole_number)

from .mesh import MeshLeaves

__all__ = ["KINDS", "OPERATORS", "Scene", "SceneBuilder"]

_core = _peclet.geom

#: name -> kind code (upstream's codes, plus peclet's cylinder, half_space, rounded_box)
KINDS = {
    "sphere": 1, "hollow_cylinder": 2, "box": 3, "hollow_cylinder_shell": 4, "capsule": 5,
    "torus": 6, "cone": 7, "ellipsoid": 8, "cylinder": 10, "half_space": 11, "rounded_box": 12,
}
_UNION, _INTERSECTION, _DIFFERENCE = 32, 33, 34
#: name -> operator code
OPERATORS = {"union": _UNION, "intersection": _INTERSECTION, "difference": _DIFFERENCE}


class Scene:
    """A compiled CSG tree: evaluates signed distance and gradient in batches (GIL released).

    ``Scene(node_ints, node_reals, root)`` takes the encoding of :meth:`SceneBuilder.encode`
    (or any hand-built arrays in that layout) and validates every node reachable from
    ``root``: unknown kinds, wrong parameters, non-finite values, zero quaternions,
    non-positive scales, children out of range and cycles are refused with ``ValueError``.
    Integer ``node_ints`` and real ``node_reals`` of any width are converted (to int32 and
    float32); other dtypes raise ``TypeError``.
    """

    def __init__(self, node_ints, node_reals, root: int):
        ni, nr = node_arrays(node_ints, node_reals)
        self._program = _core.Program(ni, nr, tree_root(root, ni))

    def evaluate(self, points, *, threads: int = 1, cutoff: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) and gradient (M, 3) at points (M, 3), as float32.

        ``points`` may be any real array (float64 is converted). With a finite ``cutoff``
        the program culls subtrees by their bounding boxes, as the solver's narrow phase
        does: a value below ``cutoff`` is bit-identical to the full evaluation, a value at
        or above it is only guaranteed to be at or above it (with a zero gradient if culled).
        """
        pts = float_array("points", points, (None, 3))
        c = float_or_infinity("cutoff", cutoff)
        return self._program.evaluate(pts, whole_number("threads", threads, minimum=1), c)

    def distance(self, points, *, threads: int = 1) -> np.ndarray:
        """Signed distance at points (M, 3), negative inside: min / max of the leaves, which is
        exact only on some sides of the operators (see :meth:`distance_exact`)."""
        return self.evaluate(points, threads=threads)[0]

    def evaluate_exact(self, points, *, threads: int = 1, reach: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Euclidean signed distance to the solid's boundary (M,) and its unit gradient (M, 3).

        Where :meth:`evaluate` gives only a bound (outside an intersection or difference,
        inside a union), the nearest boundary point is found among the faces of the leaves,
        the curves where two leaves' faces cross and the corners where three meet
        (``cpp/include/peclet/geom/closest_point.h``); elsewhere the two agree bit for bit.
        The gradient is the direction from the nearest boundary point (negated inside).
        With a finite ``reach`` a distance of magnitude ``reach`` or more is only reported as
        such (what the solver's narrow phase asks): outside as infinity, inside as some value
        at most ``-reach``. A tree with an ellipsoid
        keeps its bound (its leaf is one).
        """
        pts = float_array("points", points, (None, 3))
        r = float_or_infinity("reach", reach)
        if not r > 0:
            raise ValueError(f"reach must be > 0, got {reach!r}")
        return self._program.evaluate_exact(pts, whole_number("threads", threads, minimum=1), r)

    def distance_exact(self, points, *, threads: int = 1) -> np.ndarray:
        """Euclidean signed distance to the solid's boundary at points (M, 3), negative inside
        (see :meth:`evaluate_exact`)."""
        return self.evaluate_exact(points, threads=threads)[0]

    def gradient(self, points, *, threads: int = 1) -> np.ndarray:
        """Analytic gradient of the signed distance at points (M, 3)."""
        return self.evaluate(points, threads=threads)[1]

    def check(self, region, grain_radius: float, travel_per_step: float, *, invert: bool = False,
              spacing: float | None = None, tolerance: float = 0.02):
        """Where this tree's bound reads phantom surfaces, and where its walls are thinner than
        ``travel_per_step``, for grains of ``grain_radius`` living outside the solid (inside if
        ``invert``, as for a container): a printable :class:`~peclet.core.geom.check.CheckReport`.

        ``region`` is a domain ``((xlo, ylo, zlo), (xhi, yhi, zhi))``, sampled on a grid of
        ``spacing`` (default half the grain radius, coarsened to a million samples), or sample
        points (M, 3). A phantom surface is a sample within reach of the wall by the bound
        where the exact distance is more than ``tolerance`` grain radii larger.
        """
        from peclet.core.geom.check import check_wall
        sign = -1.0 if invert else 1.0

        def exact(p):
            d, g = self.evaluate_exact(p)
            return sign * d.astype(np.float64), sign * g.astype(np.float64)
        return check_wall(lambda p: sign * self.distance(p).astype(np.float64), exact, region, grain_radius,
                          travel_per_step, spacing=spacing, tolerance=tolerance, bound_leaves=not self.exact)

    def place(self, translation=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0, 1.0)) -> None:
        """Place the whole tree rigidly: absolute, composed onto the authored root frame.

        Never composed onto a previous placement, so repeated calls do not drift and
        ``place()`` with no arguments restores the authored pose exactly.
        """
        self._program.place(float_vector("translation", translation, 3), unit_quaternion("rotation", rotation))

    @property
    def bounds(self):
        """((xmin, ymin, zmin), (xmax, ymax, zmax)) containing the solid, or None if unbounded.

        Padded slightly (a relative 3e-5) so that it is safe to cull by."""
        return self._program.bounds

    @property
    def exact(self) -> bool:
        """True if every leaf is an exact distance (operators still make bounds, which
        :meth:`distance_exact` resolves; see the module doc)."""
        return self._program.all_leaves_exact

    @property
    def num_nodes(self) -> int:
        """Nodes of the compiled program (shared subtrees counted once per use)."""
        return self._program.num_nodes

    @property
    def num_leaves(self) -> int:
        return self._program.num_leaves

    @property
    def stack_depth(self) -> int:
        """Evaluation stack the compiled program needs (any depth is supported)."""
        return self._program.stack_depth


#: upstream kinds peclet refuses, with the reason
_REFUSED = {
    "grid": "grid leaves (upstream kind 0) carry samples: use SceneBuilder.add_grid or add_grid_from",
    "mesh": "mesh leaves carry triangles: use SceneBuilder.add_mesh or add_mesh_file",
    "superquadric": "superquadric leaves (upstream kind 9) are not supported by peclet",
}


class SceneBuilder(MeshLeaves):
    """Builds a CSG tree node by node; every ``add_*`` returns the new node's index."""

    def __init__(self) -> None:
        self._ints: list[tuple[int, int, int]] = []
        self._reals: list[list[float]] = []

    def __len__(self) -> int:
        return len(self._ints)

    @property
    def num_nodes(self) -> int:
        return len(self._ints)

    def _frame(self, translation, rotation, scale) -> list[float]:
        t = [0.0, 0.0, 0.0] if translation is None else list(float_vector("translation", translation, 3))
        q = [0.0, 0.0, 0.0, 1.0] if rotation is None else list(unit_quaternion("rotation", rotation))
        s = 1.0 if scale is None else finite_float("scale", scale, minimum=0.0, strict_minimum=True)
        if not F32_TINY <= s <= F32_MAX:
            raise ValueError(f"scale {s} is outside the float32 range [{F32_TINY:.3g}, {F32_MAX:.3g}]")
        return t + q + [s]

    def add_leaf(self, kind: str, params: Sequence[float], translation=None, rotation=None,
                 scale=None) -> int:
        """Add a primitive (see the module table for kinds and parameters); returns its index.

        ``translation`` (3 floats), ``rotation`` (quaternion x, y, z, w, normalised here)
        and ``scale`` (> 0) place the primitive in its parent's frame.
        """
        if not isinstance(kind, str):
            raise TypeError(f"kind must be a string such as 'box', got {type(kind).__name__}")
        if kind in _REFUSED:
            raise ValueError(_REFUSED[kind])
        if kind not in KINDS:
            raise ValueError(f"unknown primitive kind {kind!r}; known kinds: {', '.join(sorted(KINDS))}")
        code = KINDS[kind]
        count = _core.leaf_param_count(code)
        p = float_array(f"params of a {kind}", params, (None,))
        if len(p) != count:
            raise ValueError(f"a {kind} takes {count} parameter(s), got {len(p)}")
        _core.validate_leaf_params(code, [float(v) for v in p])
        reals = [float(v) for v in p] + [0.0] * (8 - count) + self._frame(translation, rotation, scale)
        self._ints.append((code, -1, -1))
        self._reals.append(reals)
        return len(self._ints) - 1

    def _node(self, value, name: str) -> int:
        """The index of a node this builder holds (a wrong type names ``name``)."""
        i = whole_number(name, value)
        return index("node", i, len(self._ints), f"the builder has {len(self._ints)} nodes")

    def _add_op(self, code: int, a: int, b: int, translation, rotation, scale) -> int:
        for name, node in (("a", a), ("b", b)):
            self._node(node, name)
        reals = [0.0] * 8 + self._frame(translation, rotation, scale)
        self._ints.append((code, int(a), int(b)))
        self._reals.append(reals)
        return len(self._ints) - 1

    def add_union(self, a: int, b: int, translation=None, rotation=None, scale=None) -> int:
        """min(a, b): the solid of a or b."""
        return self._add_op(_UNION, a, b, translation, rotation, scale)

    def add_intersection(self, a: int, b: int, translation=None, rotation=None, scale=None) -> int:
        """max(a, b): the solid common to a and b."""
        return self._add_op(_INTERSECTION, a, b, translation, rotation, scale)

    def add_difference(self, a: int, b: int, translation=None, rotation=None, scale=None) -> int:
        """max(a, -b): a minus b."""
        return self._add_op(_DIFFERENCE, a, b, translation, rotation, scale)

    def encode(self):
        """(node_ints int32 (3n,), node_reals float64 (16n,), inst_ints, inst_reals).

        Per node: ints [kind, left, right] (children -1 for leaves) and reals
        [p0..p7, tx, ty, tz, qx, qy, qz, qw, scale]; mesh and grid data follow the tree's
        nodes as data records (kind 14). This builder makes no instances, so the
        instance arrays are empty (upstream's layout: 2 ints and 18 reals per instance).
        """
        ni = np.asarray(self._ints, dtype=np.int32).reshape(-1)
        nr = np.asarray(self._reals, dtype=np.float64).reshape(-1)
        ni, nr = self._with_payloads(ni, nr)  # mesh and grid data records after the tree (mesh.py)
        return ni, nr, np.zeros(0, np.int32), np.zeros(0, np.float64)

    def compile(self, root: int) -> Scene:
        """The tree under ``root``, compiled for evaluation."""
        idx = self._node(root, "root")
        ni, nr, _, _ = self.encode()
        return Scene(ni, nr, idx)

    def evaluate(self, points, root: int) -> np.ndarray:
        """Signed distance of the tree under ``root`` at points (M, 3)."""
        return self.compile(root).distance(points)
