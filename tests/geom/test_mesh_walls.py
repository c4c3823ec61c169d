"""Mesh leaves as walls: placement, loads, parts, determinism, and a bed's weight.

Each compares with an independent value: the closed form of the box a mesh is a copy of,
the weight of the grains, the same run at another thread count.
"""

from __future__ import annotations

import numpy as np
import pytest

import georef as ref
from peclet import dem
from peclet.core import geom
from peclet.dem import state_digest

trimesh = pytest.importorskip("trimesh")
G = 9.81


def box_mesh(extents, centre=(0.0, 0.0, 0.0)):
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(centre)
    return np.asarray(m.vertices), np.asarray(m.faces)


def new_sim(capacity, lo, hi, radius, threads=1):
    sim = dem.Simulation(capacity)
    sim.set_num_threads(threads)
    sim.set_domain(lo, hi)
    sim.set_gravity(0.0, -G, 0.0)
    sim.set_sphere_shape(radius)
    sim.set_global_scale(1.0)
    sim.set_solver_iterations(4, 4)
    return sim


def add(sim, b, root, invert, e=0.2, mu=0.5):
    ni, nr, _, _ = b.encode()                         # the page's path, unchanged
    return sim.add_analytic_wall(ni, nr, root, invert, e, mu)


def test_moved_mesh_wall_is_the_moved_box():
    """set_wall_transform places a mesh as any wall: wall_sdf_at equals the box's closed
    form at the same pose, and returning to the identity restores the authored values."""
    sim = new_sim(4, (-10, -10, -10), (10, 10, 10), 0.3)
    b = geom.SceneBuilder()
    leaf = b.add_mesh(*box_mesh((2.0, 1.0, 3.0), centre=(1.0, 0.5, 0.0)))
    w = add(sim, b, leaf, False)
    p = np.random.default_rng(0).uniform(-5, 5, (3000, 3)).astype(np.float32)
    authored = sim.wall_sdf_at(w, p)
    q = ref.axis_angle_quat([0.3, 1.0, 0.2], 0.9)
    t = np.array([0.5, -1.0, 2.0])
    sim.set_wall_transform(w, t, q)
    local = (p - t) @ ref.quat_matrix(q)
    want = ref.sd_box(local - [1.0, 0.5, 0.0], [1.0, 0.5, 1.5])
    np.testing.assert_allclose(sim.wall_sdf_at(w, p), want, rtol=0, atol=1e-5)
    sim.set_wall_transform(w, (0, 0, 0), (0, 0, 0, 1))
    assert (sim.wall_sdf_at(w, p) == authored).all()


def test_mesh_part_carries_its_own_load():
    """A union of a mesh floor and a box pillar is two parts; a grain resting on each loads
    the part it touches, by its weight, and contacts name the leaf's node."""
    sim = new_sim(4, (-6, -3, -6), (6, 6, 6), 0.25)
    b = geom.SceneBuilder()
    floor = b.add_mesh(*box_mesh((10.0, 1.0, 10.0), centre=(0.0, -0.5, 0.0)))
    pillar = b.add_leaf("box", [0.5, 1.0, 0.5], translation=(3.0, 1.0, 0.0))
    w = add(sim, b, b.add_union(floor, pillar), False)
    sim.set_positions(np.array([[-2.0, 0.26, 0.0], [3.0, 2.26, 0.0]], np.float32))
    sim.set_inv_mass(np.array([1.0, 0.5], np.float32))
    for _ in range(300):
        sim.step(2e-3)
    c = sim.get_contacts()
    load = {int(n): -c.force[c.wall_node == n].sum(axis=0) for n in np.unique(c.wall_node)}
    assert set(load) == {floor, pillar}
    np.testing.assert_allclose(load[floor], [0.0, -G * 1.0, 0.0], atol=1e-3 * G)
    np.testing.assert_allclose(load[pillar], [0.0, -G * 2.0, 0.0], atol=1e-3 * G)
    np.testing.assert_allclose(sim.get_wall_force(w), [0.0, -3.0 * G, 0.0], atol=1e-3 * G)


def settled_bed(kind):
    """400 grains of masses 1-3 settled in a box container 4 x 12 x 4 standing on y = 0,
    the container an inverted STL box (kind "mesh") or the CSG box primitive ("box")."""
    sim = new_sim(400, (-3, -1, -3), (3, 13, 3), 0.2)
    b = geom.SceneBuilder()
    if kind == "mesh":
        root = b.add_mesh(*box_mesh((4.0, 12.0, 4.0), centre=(0.0, 6.0, 0.0)))
    else:
        root = b.add_leaf("box", [2.0, 6.0, 2.0], translation=(0.0, 6.0, 0.0))
    w = add(sim, b, root, True)
    sim.set_material_params(0.2, 0.0, 0.5)
    g = np.arange(-1.6, 1.61, 0.45)
    X, Y, Z = np.meshgrid(g, 0.3 + 0.45 * np.arange(6), g, indexing="ij")
    p = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])[:400]
    p += np.random.default_rng(2).normal(0, 0.01, p.shape)
    sim.set_positions(p.astype(np.float32))
    m = np.random.default_rng(3).uniform(1.0, 3.0, len(p))
    sim.set_inv_mass((1.0 / m).astype(np.float32))
    m = 1.0 / sim.get_inv_mass().astype(np.float64)
    for _ in range(2000):
        sim.step(2e-3)
    return sim, w, m


def test_bed_in_an_stl_box_carries_its_weight():
    """A bed at rest presses on its container with its weight; one step's load scatters by
    about 1 % as contacts flicker, so it is averaged over 250 steps."""
    sim, w, m = settled_bed("mesh")
    load = []
    for _ in range(250):
        sim.step(2e-3)
        load.append(-sim.get_wall_force(w)[1])
    assert np.mean(load) == pytest.approx(G * m.sum(), rel=1e-3)
    r = sim.get_radii()
    assert (sim.wall_sdf_at(w, sim.get_positions()) > r - 0.01 * r).all()


def test_moving_mesh_wall_is_identical_at_every_thread_count():
    v, f = box_mesh((3.0, 0.4, 0.6), centre=(1.5, 0.0, 0.0))
    runs = []
    for threads in (1, 2):
        sim = new_sim(600, (-4, -1, -4), (4, 6, 4), 0.18, threads=threads)
        b = geom.SceneBuilder()
        cup = b.add_leaf("box", [3.5, 3.0, 3.5], translation=(0.0, 3.0, 0.0))
        add(sim, b, cup, True)
        b2 = geom.SceneBuilder()
        blade = b2.add_mesh(v, f, translation=(0.0, 0.6, 0.0))
        w = add(sim, b2, blade, False)
        g = np.arange(-3.0, 3.01, 0.4)
        X, Y, Z = np.meshgrid(g, 1.2 + 0.4 * np.arange(4), g, indexing="ij")
        sim.set_positions(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])[:600].astype(np.float32))
        theta = 0.0
        for _ in range(150):
            theta += 2.0 * 2e-3
            sim.set_wall_transform(w, (0, 0, 0), ref.axis_angle_quat([0, 1, 0], theta))
            sim.set_wall_velocity(w, (0, 0, 0), (0, 2.0, 0), (0, 0, 0))
            sim.step(2e-3)
        assert sim.stats()["wall_contacts"] > 0
        runs.append(state_digest(sim))
    assert runs[0] == runs[1]


def test_paraview_output_writes_the_mesh_itself_in_its_pose(tmp_path):
    meshio = pytest.importorskip("meshio")
    from peclet.io import VTKWriter
    sim = new_sim(4, (-10, -10, -10), (10, 10, 10), 0.3)
    v, f = box_mesh((2.0, 1.0, 3.0), centre=(1.0, 0.5, 0.0))
    b = geom.SceneBuilder()
    w = add(sim, b, b.add_mesh(v, f, translation=(0.0, 1.0, 0.0)), False)
    sim.set_positions(np.array([[5.0, 5.0, 5.0]], np.float32))
    q = ref.axis_angle_quat([0.0, 1.0, 0.0], 0.5)
    sim.set_wall_transform(w, (1.0, 0.0, 0.0), q)
    with VTKWriter(tmp_path, sim) as vtk:
        written = vtk.write()
    got = meshio.read([p for p in written if "wall" in p][0])
    want = (v + [0.0, 1.0, 0.0]) @ ref.quat_matrix(q).T + [1.0, 0.0, 0.0]
    assert len(got.cells_dict["triangle"]) == len(f)       # the mesh's triangles, not a re-meshing
    # the same vertex set (merged duplicates aside), to float32 rounding
    d = np.linalg.norm(got.points[:, None, :] - want[None], axis=2)
    assert d.min(axis=1).max() < 1e-5 and d.min(axis=0).max() < 1e-5


def test_mesh_wall_survives_a_checkpoint(tmp_path):
    sim = new_sim(4, (-10, -10, -10), (10, 10, 10), 0.3)
    b = geom.SceneBuilder()
    w = add(sim, b, b.add_mesh(*box_mesh((2.0, 1.0, 3.0))), True)
    sim.set_positions(np.array([[0.0, 0.0, 0.0]], np.float32))
    sim.set_wall_transform(w, (0.5, 0.0, 0.0), ref.axis_angle_quat([1, 0, 0], 0.3))
    sim.save_checkpoint(tmp_path / "c.bin")
    back = dem.Simulation.load_checkpoint(tmp_path / "c.bin")
    p = np.random.default_rng(1).uniform(-3, 3, (500, 3)).astype(np.float32)
    assert (back.wall_sdf_at(w, p) == sim.wall_sdf_at(w, p)).all()
