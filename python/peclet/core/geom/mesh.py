"""Triangle-mesh and sampled-grid leaves for CSG trees (equipment from CAD).

:class:`~peclet.core.geom.SceneBuilder` gains four methods from :class:`MeshLeaves`:

* ``add_mesh(vertices, faces, ...)``: a mesh leaf (kind 13) whose value is the exact
  signed distance to the triangles (negative inside), or, with ``open_surface=True``, the
  unsigned distance less a half ``thickness``: a sheet such as a chute or a baffle;
* ``add_mesh_file(path, scale=1.0, ...)``: the same from an STL (ASCII or binary), OBJ or
  PLY file, read by trimesh (``pip install 'peclet[mesh]'``);
* ``add_grid(values, origin, spacing, ...)``: a grid leaf (kind 0, upstream's layout: x
  fastest, negative inside) interpolated trilinearly (``order=1``) or by Catmull-Rom cubics
  (``order=3``);
* ``add_grid_from(source, ...)``: a grid sampled from any compiled tree or builder node.

Leaves of both kinds combine with primitives through the operators like any leaf, and
``encode()`` carries their triangles or samples inside the node arrays it returns, as data
records after the tree's nodes, so ``Simulation.add_analytic_wall`` takes them unchanged.
Encoding, precision and exactness: ``docs/geometry.md`` and ``cpp/include/peclet/geom/mesh_sdf.h``.
"""

from __future__ import annotations

import math
import os

import numpy as np

from peclet import _peclet
from peclet._validate import (INTS_PER_NODE, REALS_PER_NODE, finite_float, flag, float_array, int_array,
                              whole_number)

__all__ = ["MeshLeaves", "check_wall_scale", "leaf_triangles"]

_core = _peclet.geom

GRID, MESH, DATA = 0, 13, 14
_RECORD = REALS_PER_NODE  # a data record fills a node's reals
_MAX_COUNT = 1 << 24  # float32 integers are exact below this
#: a mesh or grid wall whose box spans more than this many domains is refused as a unit slip
_MAX_DOMAINS = 100.0


def _trimesh():
    try:
        import trimesh
    except ImportError as exc:
        raise ImportError("reading a mesh file needs trimesh: install peclet's 'mesh' extra "
                          "(pip install 'peclet[mesh]') or trimesh itself") from exc
    return trimesh


def _rotation_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _stream_records(stream: np.ndarray) -> np.ndarray:
    """The float32 stream, zero-padded to whole records, as (k, 16)."""
    k = -(-stream.size // _RECORD)
    out = np.zeros(k * _RECORD, np.float32)
    out[:stream.size] = stream
    return out.reshape(k, _RECORD)


class MeshLeaves:
    """Mesh and grid leaves of :class:`~peclet.core.geom.SceneBuilder` (mixed into it)."""

    # -- payload bookkeeping -------------------------------------------------------------

    def _payloads(self) -> list:
        """(payload kind, header reals, records (k, 16)) per data block, in encode order."""
        return self.__dict__.setdefault("_payload_blocks", [])

    def _add_payload_leaf(self, kind: int, flag: int, params, frame, header, stream: np.ndarray) -> int:
        blocks = self._payloads()
        blocks.append((kind, header, _stream_records(stream)))
        # until encode() the leaf's header slot holds its block's number
        self._ints.append((kind, len(blocks) - 1, flag))
        self._reals.append([float(v) for v in params] + [0.0] * (8 - len(params)) + list(frame))
        return len(self._ints) - 1

    def _with_payloads(self, ni: np.ndarray, nr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Appends the data records to encoded tree arrays and points the leaves at them."""
        blocks = self._payloads()
        if not blocks:
            return ni, nr
        n = ni.size // INTS_PER_NODE
        headers, at = [], n
        for _, _, records in blocks:
            headers.append(at)
            at += 1 + len(records)
        ints = ni.reshape(n, INTS_PER_NODE).copy()
        leaves = (ints[:, 0] == MESH) | (ints[:, 0] == GRID)
        ints[leaves, 1] = np.asarray(headers, np.int32)[ints[leaves, 1]]
        rows_i, rows_r = [ints], [nr.reshape(n, _RECORD)]
        for kind, header, records in blocks:
            k = len(records)
            rows_i.append(np.array([[DATA, kind, k]] + [[DATA, -1, -1]] * k, np.int32))
            head = np.zeros((1, _RECORD))
            head[0, :len(header)] = header
            rows_r.append(np.concatenate([head, records.astype(np.float64)]))
        return np.concatenate(rows_i).reshape(-1), np.concatenate(rows_r).reshape(-1)

    def _placed_frame(self, centre, translation, rotation, scale) -> list[float]:
        """The leaf frame of data stored relative to `centre` (in the data's own units)."""
        frame = self._frame(translation, rotation, scale)
        t = np.asarray(frame[:3]) + frame[7] * (_rotation_matrix(frame[3:7]) @ np.asarray(centre, np.float64))
        frame[:3] = [float(c) for c in float_array("translation", t, (3,))]
        return frame

    # -- meshes ----------------------------------------------------------------------------

    def add_mesh(self, vertices, faces, *, translation=None, rotation=None, scale=None,
                 open_surface: bool = False, thickness: float = 0.0) -> int:
        """Add a triangle mesh leaf; returns its node index.

        ``vertices`` (N, 3) real, ``faces`` (M, 3) integer indices into them. The mesh sits
        in its own frame as given; ``translation``, ``rotation`` and ``scale`` place it in its
        parent's, as for any leaf (``scale=0.001`` turns millimetres into metres).

        A closed mesh (the default) must be a closed, consistently oriented 2-manifold:
        every edge shared by exactly two faces running opposite ways, every vertex's faces a
        single fan. Its value is the exact signed distance, negative inside. Faces wound
        inward (a negative enclosed volume) are reversed here, so the solid is always the
        enclosed region. Vertices repeated at identical coordinates (as STL files store
        them) are merged first; vertex numbers in error messages count after that merge.

        ``open_surface=True`` accepts any set of triangles (a chute, a baffle, a sheet with
        holes) and makes an unsigned sheet: the value is the distance to the triangles less
        ``thickness`` (a half thickness in the parent's units, >= 0), positive on both sides.

        Refused with ValueError, naming the vertex or face: empty arrays, non-finite
        vertices, indices out of range, faces that repeat a vertex or have zero area, and for
        a closed mesh any edge or vertex that breaks the manifold conditions. Coordinates are
        stored in float32 relative to the centre of the mesh's box: the resolution is 2^-24 of
        the mesh's size wherever it is placed.
        """
        v = float_array("vertices", vertices, (None, 3), dtype=np.float64)
        f = int_array("faces", faces, (None, 3))
        if len(v) < 3:
            raise ValueError(f"a mesh needs at least 3 vertices, got {len(v)}")
        if len(f) == 0:
            raise ValueError("a mesh needs at least one face, got none")
        if len(v) >= _MAX_COUNT or len(f) >= _MAX_COUNT:
            raise ValueError(f"a mesh may have at most {_MAX_COUNT - 1} vertices and faces "
                             f"(got {len(v)} and {len(f)})")
        bad = (f < 0) | (f >= len(v))
        if bad.any():
            face, corner = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"face {face} names vertex {int(f[face, corner])}, out of range [0, {len(v)})")
        open_surface = flag("open_surface", open_surface)
        sheet = finite_float("thickness", thickness, minimum=0.0)
        if sheet and not open_surface:
            raise ValueError("thickness is the half thickness of an open surface; a closed mesh has none "
                             "(pass open_surface=True for a sheet)")
        frame_scale = 1.0 if scale is None else finite_float("scale", scale, minimum=0.0, strict_minimum=True)
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        rel = (v - centre).astype(np.float32) + np.float32(0.0)  # + 0 turns -0 into 0 for the merge
        merged, inverse = np.unique(rel, axis=0, return_inverse=True)
        if len(merged) < len(rel):
            rel, f = merged, inverse.reshape(-1)[f]
        rel = np.ascontiguousarray(rel, np.float32)
        f = np.ascontiguousarray(f, np.int32)
        info = _core.mesh_info(rel, f, bool(open_surface))
        if not open_surface and info["volume"] < 0:
            f = np.ascontiguousarray(f[:, ::-1])
        half = np.abs(rel).max(axis=0)
        params = [float(half[0]), float(half[1]), float(half[2]), sheet / frame_scale]
        frame = self._placed_frame(centre, translation, rotation, scale)
        stream = np.concatenate([rel.reshape(-1), f.reshape(-1).astype(np.float32)])
        return self._add_payload_leaf(MESH, int(bool(open_surface)), params, frame,
                                      [float(len(rel)), float(len(f))], stream)

    def add_mesh_file(self, path, scale: float = 1.0, *, translation=None, rotation=None,
                      open_surface: bool = False, thickness: float = 0.0) -> int:
        """Add a mesh leaf read from an STL (ASCII or binary), OBJ or PLY file.

        ``scale`` converts the file's units into the scene's (0.001 for a file in
        millimetres in a scene in metres). The other arguments are :meth:`add_mesh`'s. A file
        with several bodies becomes one mesh. Needs trimesh (peclet's ``mesh`` extra).
        """
        trimesh = _trimesh()
        name = os.fspath(path)
        if not os.path.isfile(name):
            raise FileNotFoundError(f"mesh file {name!r} does not exist")
        if os.path.getsize(name) == 0:
            raise ValueError(f"mesh file {name!r} is empty")
        try:
            mesh = trimesh.load(name, force="mesh", process=False)
        except Exception as exc:  # noqa: BLE001 - any reader failure is the file's fault
            raise ValueError(f"could not read {name!r} as a triangle mesh: {exc}") from exc
        faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
        if faces.size == 0:
            raise ValueError(f"mesh file {name!r} holds no triangles")
        return self.add_mesh(np.asarray(mesh.vertices), faces, translation=translation, rotation=rotation,
                             scale=scale, open_surface=open_surface, thickness=thickness)

    # -- grids -----------------------------------------------------------------------------

    def add_grid(self, values, origin, spacing, *, order: int = 1, translation=None, rotation=None,
                 scale=None) -> int:
        """Add a grid leaf: a sampled signed distance (negative inside); returns its node index.

        ``values`` (nx, ny, nz), each at least 2, holds the sample at ``origin + spacing *
        (i, j, k)`` in ``values[i, j, k]`` (``np.meshgrid(..., indexing="ij")`` order);
        ``spacing`` is one positive number or three. ``order=1`` interpolates trilinearly,
        ``order=3`` by Catmull-Rom cubics (continuous gradient). Outside its box the value is
        the interpolant at the nearest box point plus the distance to it.

        Interpolated samples are an approximation, not an exact distance nor a bound, so a
        grid leaf is never culled (and a wall holding one is not block culled).
        """
        arr = float_array("values", values, (None, None, None))
        if min(arr.shape) < 2:
            raise ValueError(f"a grid needs at least 2 samples along each axis, got shape {arr.shape}")
        if max(arr.shape) >= _MAX_COUNT or arr.size > 1 << 30:
            raise ValueError(f"a grid may have at most {_MAX_COUNT - 1} samples per axis and 2^30 in all, "
                             f"got shape {arr.shape}")
        if whole_number("order", order) not in (1, 3):
            raise ValueError(f"order must be 1 (trilinear) or 3 (Catmull-Rom cubic), got {order}")
        o = float_array("origin", origin, (3,), dtype=np.float64)
        if np.ndim(spacing) == 0:
            sp = np.full(3, finite_float("spacing", spacing, minimum=0.0, strict_minimum=True))
        else:
            sp = float_array("spacing", spacing, (3,), dtype=np.float64)
        if not (sp > 0).all():
            raise ValueError(f"spacing must be > 0 along every axis, got {tuple(sp)}")
        half = 0.5 * (np.asarray(arr.shape) - 1) * sp
        frame = self._placed_frame(o + half, translation, rotation, scale)
        stream = arr.reshape(-1, order="F")  # x fastest
        return self._add_payload_leaf(GRID, int(order), [float(h) for h in half.astype(np.float32)], frame,
                                      [float(n) for n in arr.shape], stream)

    def add_grid_from(self, source, lo=None, hi=None, *, cells: int = 64, order: int = 1, pad_cells: int = 2,
                      band: float = math.inf, translation=None, rotation=None, scale=None) -> int:
        """Sample a tree into a grid leaf (for very large meshes a grid is cheaper to query).

        ``source`` is a compiled :class:`~peclet.core.geom.Scene` or a node of this builder.
        The box ``[lo, hi]`` defaults to the source's bounds grown by ``pad_cells`` cells;
        ``cells`` cells span its longest side, with the same spacing on every axis. The
        grid's frame is the source's (pass ``translation`` etc. to place it elsewhere).

        A finite ``band`` samples with that cutoff: values at or above it are only lower
        bounds (at least ``band``), which is all a wall needs beyond its contact range and is
        much cheaper for a mesh. Keep ``band`` above the largest grain radius plus contact
        margin plus a grid spacing, so that interpolation never reaches into the bounds there.
        """
        from peclet.core.geom import Scene
        scene = source if isinstance(source, Scene) else self.compile(source)
        n_cells = whole_number("cells", cells, minimum=1)
        pad = whole_number("pad_cells", pad_cells, minimum=0)
        if lo is None or hi is None:
            if scene.bounds is None:
                raise ValueError("the source is unbounded (it holds a half-space): give lo and hi")
            blo, bhi = (np.asarray(b, np.float64) for b in scene.bounds)
            step = (bhi - blo).max() / max(n_cells - 2 * pad, 1)
            lo_ = blo - pad * step if lo is None else float_array("lo", lo, (3,), dtype=np.float64)
            hi_ = bhi + pad * step if hi is None else float_array("hi", hi, (3,), dtype=np.float64)
        else:
            lo_ = float_array("lo", lo, (3,), dtype=np.float64)
            hi_ = float_array("hi", hi, (3,), dtype=np.float64)
        if not (hi_ > lo_).all():
            raise ValueError(f"hi {tuple(hi_)} must exceed lo {tuple(lo_)} on every axis")
        step = (hi_ - lo_).max() / n_cells
        counts = [max(2, int(math.ceil((hi_[a] - lo_[a]) / step - 1e-9)) + 1) for a in range(3)]
        axes = [lo_[a] + step * np.arange(counts[a]) for a in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        cut = finite_float("band", band, minimum=0.0, strict_minimum=True) if band != math.inf else math.inf
        values = scene.evaluate(grid, threads=os.cpu_count() or 1, cutoff=cut)[0].reshape(counts)
        return self.add_grid(values, lo_, step, order=order, translation=translation, rotation=rotation,
                             scale=scale)


def check_wall_scale(node_ints: np.ndarray, node_reals: np.ndarray, root: int, domain) -> None:
    """Refuses a wall with mesh or grid leaves whose box cannot belong to the domain: more
    than 100 times its size (a file in millimetres read as metres) or entirely outside it."""
    kinds = node_ints[0::3]
    if not ((kinds == MESH) | (kinds == GRID)).any():
        return
    bounds = _core.tree_bounds(node_ints, node_reals, int(root))
    if bounds is None:
        return
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    dlo, dhi = (np.asarray(d, np.float64) for d in domain)
    span, domain_span = float((hi - lo).max()), float((dhi - dlo).max())
    if span > _MAX_DOMAINS * domain_span:
        raise ValueError(f"the wall's mesh or grid spans {span:.4g}, {span / domain_span:.0f} times the domain's "
                         f"{domain_span:.4g}: are its units the scene's? Give add_mesh_file a scale "
                         f"(scale=0.001 for a file in millimetres in a scene in metres), or set_domain first")
    if (hi < dlo).any() or (lo > dhi).any():
        raise ValueError(f"the wall's mesh or grid lies outside the domain (its box {tuple(lo)} .. {tuple(hi)}, "
                         f"the domain {tuple(dlo)} .. {tuple(dhi)}): check its placement and units")


def leaf_triangles(node_ints, node_reals, node: int):
    """(vertices (V, 3) float64, faces (F, 3) int) of the mesh leaf at ``node`` of encoded
    arrays, placed by the leaf's frame (in its parent's frame), or None if it is no mesh leaf."""
    ni = np.asarray(node_ints).reshape(-1, 3)
    nr = np.asarray(node_reals, np.float64).reshape(-1, _RECORD)
    if ni[node, 0] != MESH:
        return None
    header = int(ni[node, 1])
    n_v, n_f = int(nr[header, 0]), int(nr[header, 1])
    k = int(ni[header, 2])
    stream = nr[header + 1:header + 1 + k].reshape(-1)
    v = stream[:3 * n_v].reshape(n_v, 3)
    f = stream[3 * n_v:3 * (n_v + n_f)].reshape(n_f, 3).astype(np.int64)
    frame = nr[node, 8:]
    q = frame[3:7] / np.linalg.norm(frame[3:7])
    return frame[7] * v @ _rotation_matrix(q).T + frame[:3], f
