"""ParaView output: grains and walls as VTK XML files, with a .pvd time-series index.

::

    from peclet.io import VTKWriter
    with VTKWriter("out", sim) as vtk:          # out/run.pvd, out/run_*.vtu
        for i in range(100):
            sim.run(50)
            vtk.write(fields={"tracer": tracer.astype(np.int32)})

    # then, in a shell:  paraview out/run.pvd

Grains are written as a point cloud (one VTK vertex cell per grain) with point data
``velocity``, ``angular_velocity``, ``speed``, ``radius``, ``id`` (the grain's index in the
user's order, which peclet never changes) and any user field. Show them in ParaView with
the *Point Gaussian* representation (scale by ``radius``) or a *Glyph* filter of spheres.

Walls are meshed from ``Simulation.wall_sdf_at`` (the distance the solver itself reads)
by marching cubes (scikit-image) over a box: the one you give, else the wall tree's bounds
in its current pose, clipped to the domain. A wall that is a mesh leaf (an imported STL,
OBJ or PLY) is written as its own triangles in its current pose instead. A wall is re-meshed only when its transform
or its surface velocity has changed since the last frame (the mesh carries the velocity);
otherwise the .pvd points at the previous file. Wall meshes carry ``surface_velocity``,
the velocity field grains in contact feel.

The datasets are written by meshio (no VTK build needed); the
.pvd index is a few lines of XML, rewritten after every frame, so a run that dies still
leaves a readable series.
"""

from __future__ import annotations

import math
import os
from xml.sax.saxutils import quoteattr

import numpy as np

from peclet._validate import index

__all__ = ["VTKWriter", "mesh_wall", "wall_bounds", "write_pvd"]

_BUILTIN_FIELDS = ("velocity", "angular_velocity", "speed", "radius", "id")


def _meshio():
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - meshio is a declared dependency of io
        raise ImportError("peclet.io needs meshio (pip install meshio)") from exc
    return meshio


def wall_bounds(sim, wall: int):
    """(lo, hi) of a wall's solid in its current pose, clipped to the domain (or the
    domain if the tree is unbounded)."""
    from peclet import _peclet
    from peclet.core import geom

    ni, nr, root, _ = _peclet.dem.wall_tree(sim._sim, int(wall))
    dlo, dhi = (np.asarray(v, dtype=np.float64) for v in sim.get_domain())
    scene = geom.Scene(ni, nr, root)
    t, q = sim.get_wall_transform(wall)
    scene.place(t, q)
    b = scene.bounds
    if b is None:
        return dlo, dhi
    lo, hi = np.asarray(b[0], dtype=np.float64), np.asarray(b[1], dtype=np.float64)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return dlo, dhi
    return np.maximum(lo, dlo), np.minimum(hi, dhi)


def _mesh_leaf_wall(sim, wall: int):
    """The triangles of a wall that is one mesh leaf, in its current pose; else None."""
    from peclet import _peclet
    from peclet.core.geom.mesh import _rotation_matrix, leaf_triangles

    ni, nr, root, _ = _peclet.dem.wall_tree(sim._sim, int(wall))
    tri = leaf_triangles(ni, nr, root)
    if tri is None:
        return None
    t, q = sim.get_wall_transform(wall)
    q = np.asarray(q, np.float64)
    verts = tri[0] @ _rotation_matrix(q / np.linalg.norm(q)).T + np.asarray(t, np.float64)
    return verts, tri[1]


def mesh_wall(sim, wall: int, lo=None, hi=None, resolution: int = 80, pad_cells: int = 2):
    """Triangle mesh (vertices (V, 3) float64, faces (F, 3) int) of a wall's surface.

    The wall SDF is sampled on a grid of about ``resolution`` cells along the longest side
    of the box ``[lo, hi]`` (default :func:`wall_bounds`, padded by ``pad_cells`` cells so
    a closed surface closes) and contoured at 0 by ``skimage.measure.marching_cubes``.
    A wall that does not cross the box gives empty arrays. A wall whose tree is a single
    mesh leaf gives that mesh's own triangles in the wall's current pose (the box is then
    not used).
    """
    from skimage import measure

    own = _mesh_leaf_wall(sim, wall)
    if own is not None:
        return own
    if lo is None or hi is None:
        blo, bhi = wall_bounds(sim, wall)
        lo = blo if lo is None else lo
        hi = bhi if hi is None else hi
    lo = np.asarray(lo, dtype=np.float64).reshape(3)
    hi = np.asarray(hi, dtype=np.float64).reshape(3)
    if not (hi > lo).all():
        raise ValueError(f"mesh box needs hi > lo on every axis, got {lo} and {hi}")
    res = int(resolution)
    if res < 2:
        raise ValueError("resolution must be >= 2")
    h = float((hi - lo).max()) / res
    lo = lo - pad_cells * h
    hi = hi + pad_cells * h
    axes = [lo[a] + h * np.arange(max(2, int(math.ceil((hi[a] - lo[a]) / h)) + 1)) for a in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = np.ascontiguousarray(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]), dtype=np.float32)
    fld = np.asarray(sim.wall_sdf_at(wall, pts), dtype=np.float64).reshape(X.shape)
    if not (fld.min() < 0.0 < fld.max()):
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    verts, faces, _, _ = measure.marching_cubes(fld, level=0.0, spacing=(h, h, h))
    return verts + lo, faces.astype(np.int64)


def write_pvd(path, entries) -> None:
    """Write a ParaView collection: ``entries`` of (time, part, file, name)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, part, fname, name in entries:
        lines.append(f'    <DataSet timestep={quoteattr(repr(float(t)))} group="" part="{int(part)}" '
                     f"file={quoteattr(fname)} name={quoteattr(name)}/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines))
    os.replace(tmp, path)


class VTKWriter:
    """Writes frames of a simulation for ParaView: ``<directory>/<name>.pvd`` and .vtu files.

    Parameters
    ----------
    directory:
        Created if missing. Files: ``<name>_particles_<frame>.vtu``,
        ``<name>_wall<k>_<frame>.vtu`` and the index ``<name>.pvd``.
    sim:
        The simulation to write.
    walls:
        Which walls to mesh: ``"all"`` (default), ``None`` / ``[]`` for none, or indices.
    wall_box:
        Meshing box: ``(lo, hi)`` for every wall, a dict ``{wall: (lo, hi)}``, or None for
        each wall's bounds (:func:`wall_bounds`).
    wall_resolution:
        Grid cells along the longest side of a wall's box (cost grows as its cube).
    """

    def __init__(self, directory, sim, name: str = "run", walls="all", wall_box=None, wall_resolution: int = 80):
        self.directory = os.fspath(directory)
        os.makedirs(self.directory, exist_ok=True)
        self.sim = sim
        self.name = str(name)
        if walls == "all":
            self.walls = list(range(sim.num_walls))
        elif walls is None:
            self.walls = []
        else:
            self.walls = [index("wall", w, sim.num_walls, f"{sim.num_walls} walls")
                          for w in ([walls] if np.isscalar(walls) else walls)]
        self.wall_box = wall_box
        self.wall_resolution = int(wall_resolution)
        self.frames = 0
        self.entries: list[tuple[float, int, str, str]] = []
        self._wall_cache: dict[int, tuple[object, str]] = {}
        self.closed = False

    @property
    def pvd_path(self) -> str:
        return os.path.join(self.directory, f"{self.name}.pvd")

    def _box(self, w):
        box = self.wall_box
        if isinstance(box, dict):
            box = box.get(w)
        if box is None:
            return None, None
        return box[0], box[1]

    def _particle_data(self, fields):
        sim = self.sim
        n = sim.num_particles
        v = np.asarray(sim.get_velocities(), dtype=np.float32).reshape(n, 3)
        data = {
            "velocity": v,
            "angular_velocity": np.asarray(sim.get_angular_velocities(), dtype=np.float32).reshape(n, 3),
            "speed": np.sqrt(np.einsum("ij,ij->i", v.astype(np.float64), v)).astype(np.float32),
            "radius": np.asarray(sim.get_radii(), dtype=np.float32).reshape(n),
            "id": np.arange(n, dtype=np.int32),
        }
        for key, value in (fields or {}).items():
            if not isinstance(key, str) or not key:
                raise TypeError(f"field names must be non-empty strings, got {key!r}")
            if key in _BUILTIN_FIELDS:
                raise ValueError(f"field name {key!r} is reserved for a built-in field")
            arr = np.asarray(value)
            if arr.dtype == np.bool_:
                arr = arr.astype(np.uint8)
            if arr.dtype.kind not in "fiu":
                raise TypeError(f"field {key!r} must be numeric, got dtype {arr.dtype}")
            if arr.ndim not in (1, 2) or arr.shape[0] != n:
                raise ValueError(f"field {key!r} must have one row per grain ({n}), got shape {arr.shape}")
            if arr.dtype.kind == "f":
                arr = arr.astype(np.float32 if arr.dtype.itemsize <= 4 else np.float64)
            data[key] = np.ascontiguousarray(arr)
        return data

    def write(self, step_or_time=None, fields=None) -> list[str]:
        """Write one frame; ``step_or_time`` labels it in the .pvd (default ``sim.time``).

        ``fields`` maps names to per-grain arrays ((N,) or (N, k); booleans are written as
        0/1). Returns the paths written this frame. A dataset that would be empty (no
        grains; a wall that does not cross its box) is left out of the frame.
        """
        if self.closed:
            raise ValueError("this VTKWriter is closed")
        meshio = _meshio()
        t = float(self.sim.time) if step_or_time is None else float(step_or_time)
        frame = self.frames
        written = []
        pos = np.asarray(self.sim.get_positions(), dtype=np.float32).reshape(-1, 3)
        data = self._particle_data(fields)
        if len(pos):  # an empty dataset is left out of the frame (meshio cannot write one readably)
            fname = f"{self.name}_particles_{frame:06d}.vtu"
            cells = [("vertex", np.arange(len(pos), dtype=np.int64).reshape(-1, 1))]
            meshio.Mesh(pos, cells, point_data=data).write(os.path.join(self.directory, fname))
            written.append(os.path.join(self.directory, fname))
            self.entries.append((t, 0, fname, "particles"))
        for part, w in enumerate(self.walls, start=1):
            lo, hi = self._box(w)
            box_key = None if lo is None else (tuple(np.asarray(lo, float).ravel()), tuple(np.asarray(hi, float).ravel()))
            key = (self.sim.get_wall_transform(w), self.sim.get_wall_velocity(w), box_key)
            cached = self._wall_cache.get(w)
            if cached is not None and cached[0] == key:
                wname = cached[1]
            else:
                verts, faces = mesh_wall(self.sim, w, lo, hi, self.wall_resolution)
                wname = None
                if len(faces):
                    lin, ang, c = (np.asarray(a, dtype=np.float64) for a in self.sim.get_wall_velocity(w))
                    surf = (lin + np.cross(ang, verts - c)).astype(np.float32)
                    wname = f"{self.name}_wall{w}_{frame:06d}.vtu"
                    meshio.Mesh(verts.astype(np.float32), [("triangle", faces)],
                                point_data={"surface_velocity": surf}).write(os.path.join(self.directory, wname))
                    written.append(os.path.join(self.directory, wname))
                self._wall_cache[w] = (key, wname)
            if wname is not None:
                self.entries.append((t, part, wname, f"wall{w}"))
        self.frames += 1
        write_pvd(self.pvd_path, self.entries)
        return written

    def __call__(self, sim, step: int) -> None:
        """So a writer can be :func:`peclet.dem.run`'s callback (frames labelled by time)."""
        self.write()

    def close(self) -> None:
        """Finish the series (the .pvd is already complete after every frame)."""
        if not self.closed:
            write_pvd(self.pvd_path, self.entries)
            self.closed = True

    def __enter__(self) -> "VTKWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
