"""Grain shapes: the Simulation methods that register shapes and give them to grains.

A shape is a CSG tree (``SceneBuilder`` encoding) drawn in its own frame; the library
computes its volume, centre of mass and inertia tensor and keeps it in its principal frame
(docs/shapes.md). Shape 0 is the sphere of ``set_sphere_shape``, so a script that
registers none is unchanged. A grain of shape ``s`` and scale factor ``k`` is the tree
scaled by ``global_scale * k``; its position is its centre of mass, its orientation that of
the tree's frame as drawn.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from peclet._validate import finite_float, float_array, int_array, node_arrays, tree_root, whole_number
from peclet.core.geom import SceneBuilder

#: upstream's shape kinds for :meth:`ShapeMethods.initialize_shape`
SHAPE_KINDS = ("sphere", "cylinder", "ring", "box")


class ShapeProperties(NamedTuple):
    """What the library computed for a registered shape, at unit density and unit scale.

    ``volume``; ``centre_of_mass`` (3,) in the tree's frame; ``inertia`` (3, 3) about the
    centre of mass along the tree's axes (unit density: multiply by the density, or use
    ``principal_moments`` per unit mass); ``principal_moments`` (3,) per unit mass, along
    the principal axes, whose frame ``principal_axes`` (a quaternion x, y, z, w) turns into
    the tree's; ``bounding_radius`` about the centre of mass; ``sample_spacing`` and
    ``samples``, the surface samples' spacing and count; ``quadrature_cell``, the finest
    cell of the quadrature that found the mass properties.
    """
    volume: float
    centre_of_mass: tuple
    inertia: np.ndarray
    principal_moments: tuple
    principal_axes: tuple
    bounding_radius: float
    sample_spacing: float
    samples: int
    quadrature_cell: float


class ShapeMethods:
    """Shape registration for :class:`peclet.dem.Simulation` (mixed into it)."""

    _sim: object

    @property
    def num_shapes(self) -> int:
        """Registered shapes (ids 1 .. num_shapes; 0 is the sphere)."""
        return int(self._sim.num_shapes)

    def add_grain_shape(self, node_ints, node_reals, root: int, *, sample_spacing: float | None = None,
                        shell=None, inv_inertia=None) -> int:
        """Register a grain shape from a CSG encoding (``SceneBuilder.encode()``'s first two
        arrays) and return its id (1, 2, ...).

        The tree is drawn in the shape's own frame at unit scale; its solid (negative SDF)
        is the grain. ``sample_spacing`` (tree units) is the distance between the surface
        samples the narrow phase tests against other bodies' SDFs (default: the bounding
        radius / 8); keep it below the thinnest wall of the shape. ``shell`` (M, 3) gives the
        samples instead (points on the surface, tree frame); ``inv_inertia`` (3,) gives the
        principal inverse moments of inertia of unit mass at unit scale, along the tree's
        axes, instead of the computed ones. Refused (ValueError): a malformed or unbounded
        tree, one that encloses no volume, a spacing outside 1/200 .. 1 of the bounding
        radius, shell points off the surface.
        """
        ni, nr = node_arrays(node_ints, node_reals)
        r = tree_root(root, ni)
        spacing = 0.0 if sample_spacing is None else finite_float("sample_spacing", sample_spacing, minimum=0.0,
                                                                  strict_minimum=True)
        pts = np.zeros((0, 3), np.float32) if shell is None else float_array("shell", shell, (None, 3))
        if shell is not None and len(pts) == 0:
            raise ValueError("shell holds no points: pass None to generate the samples")
        if inv_inertia is None:
            ii = (0.0, 0.0, 0.0)
        else:
            ii_arr = float_array("inv_inertia", inv_inertia, (3,))
            if not (ii_arr > 0).all():
                raise ValueError(f"inv_inertia must be three values > 0, got {tuple(float(v) for v in ii_arr)}")
            ii = tuple(float(v) for v in ii_arr)
        return int(self._sim.add_grain_shape(ni, nr, r, spacing, pts, ii))

    def shape_properties(self, shape: int) -> ShapeProperties:
        """The computed mass properties and samples of shape ``shape`` (see :class:`ShapeProperties`)."""
        d = dict(self._sim.shape_properties(self._shape_id(shape, allow_sphere=False)))
        return ShapeProperties(**d)

    def shape_samples(self, shape: int) -> tuple[np.ndarray, np.ndarray]:
        """The surface samples (M, 3) of shape ``shape`` and their outward normals (M, 3), in
        the tree's frame at unit scale."""
        return self._sim.shape_samples(self._shape_id(shape, allow_sphere=False))

    def _shape_id(self, shape, *, allow_sphere: bool) -> int:
        s = whole_number("shape", shape)
        lo = 0 if allow_sphere else 1
        if not lo <= s <= self.num_shapes:
            raise IndexError(f"grain shape {s} does not exist (shapes 1..{self.num_shapes} are registered"
                             + ("; 0 is the sphere)" if allow_sphere else ")"))
        return s

    def _shape_ids(self, name: str, ids, n: int) -> np.ndarray:
        a = int_array(name, ids, (n,))
        bad = (a < 0) | (a > self.num_shapes)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise IndexError(f"{name}[{i}] = {int(a[i])} names no grain shape (0 is the sphere, 1..{self.num_shapes} "
                             "are registered)")
        return np.ascontiguousarray(a, np.int32)

    def _check_shape_sizes(self, ids: np.ndarray, scales: np.ndarray, first: int = 0) -> None:
        """A shaped grain must fit the domain, and twice over a periodic axis (the cell grid
        meets a grain's own image otherwise)."""
        if not ids.any():
            return
        lo, hi = (np.asarray(d, np.float64) for d in self._sim.get_domain())
        periodic = np.asarray(self._sim.get_periodic(), bool)
        room = np.where(periodic, (hi - lo) / 4.0, (hi - lo) / 2.0).min()
        radius = np.zeros(len(ids))
        for s in np.unique(ids[ids > 0]):
            radius[ids == s] = self._sim.shape_properties(int(s))["bounding_radius"]
        size = radius * float(self._sim.global_scale) * np.asarray(scales, np.float64)
        big = size > room
        if big.any():
            i = int(np.flatnonzero(big)[0])
            raise ValueError(f"grain {first + i} of shape {int(ids[i])} has a bounding radius {size[i]:.4g}, "
                             f"larger than the domain allows ({room:.4g}: half its smallest extent, a quarter "
                             "along a periodic axis); enlarge set_domain or scale the shape down")

    def set_grain_shapes(self, shape_ids) -> None:
        """Each grain's shape (N,) of ints: 0 for the sphere, else an id of add_grain_shape.

        A grain that changes shape keeps its position (now its centre of mass), velocity,
        spin, mass and the orientation of its drawn frame. Refused: an id that names no
        shape (IndexError), a shape too large for the domain (ValueError)."""
        n = self._sim.num_particles
        ids = self._shape_ids("shape_ids", shape_ids, n)
        self._check_shape_sizes(ids, self._sim.get_scales())
        self._sim.set_grain_shapes(ids)
        self._placement_checked = False

    def get_grain_shapes(self) -> np.ndarray:
        """Each grain's shape id (N,)."""
        return self._sim.get_grain_shapes()

    def set_orientations(self, quaternions) -> None:
        """Grain orientations (N, 4), quaternions x, y, z, w of each grain's drawn frame
        (normalised here; a zero quaternion is refused)."""
        q = np.asarray(float_array("orientations", quaternions, (self._sim.num_particles, 4)), np.float64)
        norm = np.linalg.norm(q, axis=1)
        if len(q) and not (norm > 0).all():
            raise ValueError(f"orientation of grain {int(np.flatnonzero(~(norm > 0))[0])} is a zero quaternion")
        self._sim.set_orientations(np.ascontiguousarray(q / norm[:, None] if len(q) else q, np.float32))

    def get_principal_inv_inertia(self) -> np.ndarray:
        """Each grain's principal inverse moments of inertia (N, 3): a shape's follow its mass
        and size; a sphere's three are its scalar (get_inv_inertia)."""
        return self._sim.get_principal_inv_inertia()

    # -- upstream's spellings ----------------------------------------------------------------

    def initialize_shape(self, kind: str, radius: float, height: float = 0.0, thickness: float = 0.0) -> int:
        """Upstream's ``initialize_shape``: every grain gets this shape; returns its id.

        ``"sphere"``: ``set_sphere_shape(radius)`` (id 0). ``"cylinder"``: radius and full
        height along y. ``"ring"``: a hollow cylinder of outer radius, full height along y
        and wall thickness. ``"box"``: width 2 radius (x), height (y), thickness (z).
        """
        if kind not in SHAPE_KINDS:
            raise ValueError(f"kind must be one of {SHAPE_KINDS}, got {kind!r}")
        r = finite_float("radius", radius, minimum=0.0, strict_minimum=True)
        if kind == "sphere":
            self.set_sphere_shape(r)
            self.set_grain_shapes(np.zeros(self._sim.num_particles, np.int32))
            return 0
        h = finite_float("height", height, minimum=0.0, strict_minimum=True)
        b = SceneBuilder()
        if kind == "cylinder":
            root = b.add_leaf("cylinder", [r, 0.5 * h])
        elif kind == "ring":
            t = finite_float("thickness", thickness, minimum=0.0, strict_minimum=True)
            if not t < r:
                raise ValueError(f"a ring's thickness {t} must be below its radius {r}")
            root = b.add_leaf("hollow_cylinder", [r, h, t])
        else:
            t = finite_float("thickness", thickness, minimum=0.0, strict_minimum=True)
            root = b.add_leaf("box", [r, 0.5 * h, 0.5 * t])
        ints, reals = b.encode()[:2]
        shape = self.add_grain_shape(ints, reals, root)
        self.set_grain_shapes(np.full(self._sim.num_particles, shape, np.int32))
        return shape

    def set_sdf_shape(self, grid, nx: int, ny: int, nz: int, origin, spacing: float, shell=None,
                      inv_inertia=None, bounding_radius: float | None = None) -> int:
        """Upstream's ``set_sdf_shape``: a shape from a sampled SDF, given to every grain.

        ``grid`` holds nx * ny * nz samples, x fastest, the sample (i, j, k) at ``origin +
        spacing * (i, j, k)``, negative inside. ``shell`` (M, 3) and ``inv_inertia`` (3,)
        are as in :meth:`add_grain_shape` (the grid's axes are the principal axes when
        ``inv_inertia`` is given). ``bounding_radius`` is accepted for upstream's signature
        and not used: the library bounds the shape itself. Returns the shape id.
        """
        dims = [whole_number(n, v, minimum=2) for n, v in (("nx", nx), ("ny", ny), ("nz", nz))]
        values = float_array("grid", grid, (dims[0] * dims[1] * dims[2],)).reshape(dims, order="F")
        b = SceneBuilder()
        root = b.add_grid(values, origin, spacing)
        ints, reals = b.encode()[:2]
        shape = self.add_grain_shape(ints, reals, root, shell=shell, inv_inertia=inv_inertia)
        self.set_grain_shapes(np.full(self._sim.num_particles, shape, np.int32))
        return shape
