"""Mesh and grid leaves against independent references.

The mesh leaf's distance is compared with a brute-force numpy distance over all triangles
and a winding-number sign (meshref.py), with closed-form SDFs of the shapes the meshes
approximate (a box, a cylinder, the page's impeller) to within the mesh's own deviation
from them, and at edges and corners of a cube with the box's closed form. The grid leaf is
compared with the closed form of the sphere it samples, to its interpolation error.
"""

from __future__ import annotations

import numpy as np
import pytest

import georef as ref
import meshref
from peclet.core import geom

trimesh = pytest.importorskip("trimesh")


def mesh_scene(vertices, faces, **kw):
    b = geom.SceneBuilder()
    return b.compile(b.add_mesh(vertices, faces, **kw))


def cube():
    m = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    return np.asarray(m.vertices), np.asarray(m.faces)


def bumpy_sphere(seed=3):
    """A closed, curved, non-convex mesh: an icosphere with radii perturbed by 30 %."""
    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    v = np.asarray(m.vertices)
    r = 1.0 + 0.3 * np.sin(3 * v[:, 0]) * np.cos(2 * v[:, 1] + 1) + 0.1 * np.random.default_rng(seed).uniform(
        -1, 1, len(v))
    return v * r[:, None] * 1.7 + np.array([0.3, -0.2, 5.0]), np.asarray(m.faces)


# -- the nearest-point query -----------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("shape", ["bumpy_sphere", "torus"])
def test_query_matches_brute_force(shape):
    if shape == "torus":
        m = trimesh.creation.torus(major_radius=2.0, minor_radius=0.6, major_sections=40, minor_sections=24)
        v, f = np.asarray(m.vertices), np.asarray(m.faces)
    else:
        v, f = bumpy_sphere()
    scene = mesh_scene(v, f)
    rng = np.random.default_rng(1)
    lo, hi = v.min(0), v.max(0)
    size = float((hi - lo).max())
    far = rng.uniform(lo - 0.5 * size, hi + 0.5 * size, (1500, 3))
    # points just off the surface, on both sides, near vertices, edges and faces
    bary = rng.dirichlet([0.3, 0.3, 0.3], 1500)
    on = np.einsum("nk,nkj->nj", bary, v[f[rng.integers(0, len(f), 1500)]])
    near = on + rng.normal(0, 0.01 * size, on.shape)
    p = np.vstack([far, near])
    got = scene.distance(p).astype(float)
    # the reference reads the float32 vertices the leaf stores (relative to the box centre)
    centre = 0.5 * (lo + hi)
    v32 = (v - centre).astype(np.float32).astype(float) + centre
    want = meshref.signed_distance(p, v32, f)
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6 * size)
    clear = np.abs(want) > 1e-5 * size
    assert (np.sign(got[clear]) == np.sign(want[clear])).all()


def test_sign_and_gradient_at_edges_and_corners_of_a_cube():
    """The pseudonormal sign is right where face normals disagree: just outside and just
    inside every edge and corner, where the cube's distance is the box's closed form."""
    scene = mesh_scene(*cube())
    rng = np.random.default_rng(7)
    pts = []
    for corner in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
        for eps in (1e-4, 1e-2, 0.3):
            pts.append(corner + eps * np.abs(rng.normal(size=(20, 3))) * corner)    # outside, in the corner cone
            pts.append(corner - eps * rng.uniform(0.1, 1, (20, 3)) * corner)        # inside
    for axis in range(3):
        for s1 in (-1, 1):
            for s2 in (-1, 1):
                e = np.zeros((40, 3))
                o = [a for a in range(3) if a != axis]
                e[:, axis] = rng.uniform(-0.9, 0.9, 40)
                e[:, o[0]], e[:, o[1]] = s1, s2
                for eps in (1e-4, 1e-2):
                    off = np.zeros((40, 3))
                    off[:, o[0]] = s1 * eps * rng.uniform(-0.5, 1, 40)
                    off[:, o[1]] = s2 * eps * rng.uniform(-0.5, 1, 40)
                    pts.append(e + off)
    p = np.vstack(pts)
    d, g = scene.evaluate(p)
    want = ref.sd_box(p, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(d, want, rtol=0, atol=2e-6)
    clear = np.abs(want) > 1e-5
    assert (np.sign(d[clear]) == np.sign(want[clear])).all()
    # the gradient: a face's normal in its region; (p - q) / d at edges and corners, whose
    # direction float32 resolves to about 1e-7 / d
    resolved = np.abs(want) > 1e-3
    fd, ok = ref.smooth_mask(lambda q: ref.sd_box(q, [1.0, 1.0, 1.0]), p[resolved], 1e-5)
    np.testing.assert_allclose(g[resolved][ok], fd[ok], rtol=0, atol=1e-3)


def test_cutoff_evaluation_is_the_full_one_below_the_cutoff():
    """Culled through the bound grid or not, a value below the cutoff is the full evaluation
    bit for bit, and one at or above it is at least the cutoff (the program's contract)."""
    v, f = bumpy_sphere()
    b = geom.SceneBuilder()
    root = b.add_union(b.add_mesh(v, f, translation=(1, 2, 0), rotation=ref.axis_angle_quat([1, 1, 0], 0.7),
                                  scale=0.8),
                       b.add_leaf("sphere", [1.0], translation=(-3, 0, 0)))
    scene = b.compile(root)
    p = np.random.default_rng(2).uniform(-8, 9, (6000, 3))
    full, gfull = scene.evaluate(p)
    for c in (-0.5, 0.0, 0.05, 0.4, 1.5, 4.0):
        d, g = scene.evaluate(p, cutoff=c)
        below = full < c
        assert (d[below] == full[below]).all() and (g[below] == gfull[below]).all()
        assert (d[~below] >= c).all()


def test_thread_count_does_not_change_values():
    v, f = bumpy_sphere()
    scene = mesh_scene(v, f)
    p = np.random.default_rng(5).uniform(-3, 8, (20000, 3))
    d1, g1 = scene.evaluate(p, threads=1)
    d2, g2 = scene.evaluate(p, threads=2)
    assert (d1 == d2).all() and (g1 == g2).all()


# -- files and the shapes they approximate -----------------------------------------------------

@pytest.mark.parametrize("fmt", ["stl_binary", "stl_ascii", "obj", "ply"])
def test_box_file_is_the_box(tmp_path, fmt):
    m = trimesh.creation.box(extents=(2.0, 3.0, 4.0))
    m.apply_translation((10.0, -4.0, 2.0))
    ext = fmt.split("_")[0]
    path = tmp_path / f"box.{ext}"
    if fmt == "stl_ascii":
        path.write_text(trimesh.exchange.stl.export_stl_ascii(m))
    else:
        m.export(path)
    b = geom.SceneBuilder()
    scene = b.compile(b.add_mesh_file(path, scale=0.5))
    p = np.random.default_rng(4).uniform(-1, 9, (4000, 3))
    want = ref.sd_box((p - np.array([5.0, -2.0, 1.0])) / 0.5, [1.0, 1.5, 2.0]) * 0.5
    np.testing.assert_allclose(scene.distance(p), want, rtol=0, atol=3e-6)


def test_cylinder_stl_is_the_cylinder_to_the_facets_sagitta(tmp_path):
    """A 64-sided prism inscribed in a cylinder: their surfaces are within the sagitta
    r (1 - cos(pi / 64)) of each other, so their distances differ by at most that."""
    r, hh, n = 1.5, 2.0, 64
    m = trimesh.creation.cylinder(radius=r, height=2 * hh, sections=n)     # axis z
    m.export(tmp_path / "cyl.stl")
    b = geom.SceneBuilder()
    scene = b.compile(b.add_mesh_file(tmp_path / "cyl.stl"))
    p = np.random.default_rng(8).uniform(-3, 3, (6000, 3))
    q = np.column_stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2]])
    cyl = ref.profile_sdf(q, [((0, -hh), (r, -hh)), ((r, -hh), (r, hh)), ((r, hh), (0, hh))],
                          (q[:, 0] <= r) & (np.abs(q[:, 1]) <= hh))
    sagitta = r * (1 - np.cos(np.pi / n))
    diff = np.abs(scene.distance(p) - cyl)
    assert diff.max() <= sagitta + 1e-5
    assert diff.max() > 0.5 * sagitta      # the facets are really seen: this is a mesh


def impeller_ref(p):
    from test_csg import impeller_parts
    return impeller_parts(np.asarray(p, float)).min(axis=0)


@pytest.mark.slow   # a marching-cubes mesh of the whole impeller and its deviation, point by point
def test_impeller_mesh_matches_the_csg_impeller_to_its_own_deviation(tmp_path):
    """The page's impeller exported by marching cubes (shaft cut at y = 8): its SDF agrees with
    the analytic tree's to the mesh's deviation from the analytic surface, measured both
    ways: |SDF| of the CSG at the mesh's vertices and face centres, and the mesh's |SDF| at
    points of the CSG surface."""
    def sdf(q):
        return np.maximum(impeller_ref(q), q[:, 1] - 8.0)

    spacing = 0.2
    v, f = meshref.marching_cubes_mesh(sdf, (-17.5, -1.5, -17.5), (17.5, 9.0, 17.5), spacing)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "impeller.stl")
    b = geom.SceneBuilder()
    scene = b.compile(b.add_mesh_file(tmp_path / "impeller.stl"))
    rng = np.random.default_rng(9)
    # points of the analytic surface: points outside projected along the analytic gradient
    # (outside a union of exact leaves the value and gradient are exact)
    from test_csg import stirrer_tree
    ni, nr, root = stirrer_tree()
    analytic = geom.Scene(ni, nr, root)
    p = rng.uniform((-17, -1, -17), (17, 7.5, 17), (60000, 3))
    d_a, g_a = analytic.evaluate(p)
    out = (d_a > 0.05) & (d_a < 1.0)
    surf = p[out] - d_a[out, None] * g_a[out]
    surf = surf[surf[:, 1] < 7.0]
    deviation = max(meshref.mesh_deviation(sdf, v, f), float(np.abs(scene.distance(surf)).max()))
    assert deviation < spacing          # a fine mesh: its error is below its sampling
    test = rng.uniform((-17, -1, -17), (17, 7.0, 17), (20000, 3))
    diff = np.abs(scene.distance(test).astype(float) - sdf(test))
    assert diff.max() <= 1.1 * deviation + 1e-4, (diff.max(), deviation)


def test_open_sheet_is_a_thickened_square():
    """An open square sheet of half thickness t is the square swept by a ball of radius t:
    a rounded box of half extents (a + t, a + t, t) and rounding t."""
    a, t = 1.5, 0.1
    v = np.array([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    with pytest.raises(ValueError, match="not closed"):
        mesh_scene(v, f)
    scene = mesh_scene(v, f, open_surface=True, thickness=t)
    p = np.random.default_rng(3).uniform(-3, 3, (5000, 3))
    np.testing.assert_allclose(scene.distance(p), ref.sd_rounded_box(p, a + t, a + t, t, t), rtol=0, atol=2e-6)


def test_inward_winding_is_turned_outward():
    v, f = cube()
    scene = mesh_scene(v, f[:, ::-1])
    assert scene.distance([[0.0, 0.0, 0.0]])[0] == pytest.approx(-1.0, abs=1e-6)


def test_mesh_combines_with_primitives():
    """A mesh vessel cut by a half-space, and a mesh inside a CSG difference."""
    v, f = cube()
    b = geom.SceneBuilder()
    root = b.add_intersection(b.add_mesh(v, f, scale=2.0), b.add_leaf("half_space", [0, 1, 0, 0.5]))
    cut = b.add_difference(b.add_leaf("box", [3, 3, 3]), b.add_mesh(v, f))
    p = np.random.default_rng(6).uniform(-4, 4, (3000, 3))
    want = np.maximum(ref.sd_box(p, [2, 2, 2]), p[:, 1] - 0.5)
    np.testing.assert_allclose(b.compile(root).distance(p), want, rtol=0, atol=5e-6)
    np.testing.assert_allclose(b.compile(cut).distance(p), np.maximum(ref.sd_box(p, [3, 3, 3]),
                                                                      -ref.sd_box(p, [1, 1, 1])), rtol=0, atol=5e-6)
    assert b.compile(root).exact       # an intersection takes its bounded child's box: culled like a box


# -- grids ----------------------------------------------------------------------------------

@pytest.mark.parametrize("order", [1, 3])
def test_grid_from_a_sphere_interpolates_it(order):
    """Sampled at spacing h, a sphere of radius R is interpolated to O(h^2 / R) (trilinear:
    within h^2 / (8 R) per axis, so 3 h^2 / (8 R) for the three axes); its gradient to O(h)."""
    R = 2.0
    b = geom.SceneBuilder()
    sph = b.add_leaf("sphere", [R], translation=(1.0, 0.0, -1.0))
    g = b.add_grid_from(sph, cells=40, order=order)
    scene = b.compile(g)
    assert not scene.exact
    h = (2 * R + 4 * (2 * R) / 36) / 40
    p = np.random.default_rng(1).uniform(-1.5, 1.5, (5000, 3)) * 1.3 + np.array([1.0, 0.0, -1.0])
    p = p[np.linalg.norm(p - [1.0, 0.0, -1.0], axis=1) > 0.5]      # the sphere's centre is a kink
    d, grad = scene.evaluate(p)
    r = np.linalg.norm(p - [1.0, 0.0, -1.0], axis=1)
    err = np.abs(d - (r - R))
    bound = 3 * h * h / (8 * 0.5)   # curvature of the distance's level sets is at most 1 / 0.5 here
    assert err.max() < bound
    if order == 3:
        assert err.max() < 0.25 * bound
    unit = (p - [1.0, 0.0, -1.0]) / r[:, None]
    assert np.abs(grad - unit).max() < 2 * h / 0.5


def test_grid_outside_its_box_adds_the_way_to_it():
    b = geom.SceneBuilder()
    values = np.zeros((3, 3, 3))
    values[...] = np.arange(3)[:, None, None]     # the value is i: x - origin along x
    g = b.add_grid(values, origin=(0, 0, 0), spacing=1.0)
    d, grad = b.compile(g).evaluate([[1.5, 1.0, 1.0], [5.0, 1.0, 1.0], [1.0, 1.0, -3.0]])
    np.testing.assert_allclose(d, [1.5, 2.0 + 3.0, 1.0 + 3.0], atol=1e-6)
    np.testing.assert_allclose(grad, [[1, 0, 0], [1, 0, 0], [1, 0, -1]], atol=1e-6)


# -- bad input --------------------------------------------------------------------------------

def test_bad_meshes_are_refused_with_the_reason(tmp_path):
    v, f = cube()
    b = geom.SceneBuilder()
    bad_v = v.copy()
    bad_v[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        b.add_mesh(bad_v, f)
    with pytest.raises(ValueError, match="out of range"):
        b.add_mesh(v, np.where(f == 5, 8, f))
    with pytest.raises(ValueError, match="repeats a vertex"):
        b.add_mesh(v, np.vstack([f, [[0, 0, 1]]]))
    collinear = np.vstack([v, [[0.0, 0.0, 5.0], [0.0, 0.0, 6.0], [0.0, 0.0, 7.0]]])
    with pytest.raises(ValueError, match="zero area"):
        b.add_mesh(collinear, np.vstack([f, [[8, 9, 10]]]), open_surface=True)
    with pytest.raises(ValueError, match="not closed"):
        b.add_mesh(v, f[1:])
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match="same way"):
        b.add_mesh(v, flipped)
    # two tetrahedra touching at one vertex: a non-manifold vertex
    tv = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], float)
    tf = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [0, 4, 5], [0, 6, 4], [0, 5, 6], [4, 6, 5]])
    with pytest.raises(ValueError, match="non-manifold vertex"):
        b.add_mesh(tv, tf)
    with pytest.raises(ValueError, match="at least one face"):
        b.add_mesh(v, np.zeros((0, 3), int))
    with pytest.raises(TypeError):
        b.add_mesh(v, f.astype(float))
    with pytest.raises(ValueError, match="thickness"):
        b.add_mesh(v, f, thickness=0.1)
    (tmp_path / "empty.stl").write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        b.add_mesh_file(tmp_path / "empty.stl")
    (tmp_path / "junk.stl").write_text("solid nothing\nendsolid nothing\n")
    with pytest.raises(ValueError):
        b.add_mesh_file(tmp_path / "junk.stl")
    with pytest.raises(FileNotFoundError):
        b.add_mesh_file(tmp_path / "missing.stl")
    assert b.num_nodes == 0                       # nothing half-built
    with pytest.raises(ValueError, match="add_mesh"):
        b.add_leaf("mesh", [1, 1, 1, 0])


def test_hand_built_mesh_arrays_are_checked():
    v, f = cube()
    b = geom.SceneBuilder()
    leaf = b.add_mesh(v, f)
    ni, nr, _, _ = b.encode()
    ni, nr = ni.copy(), nr.copy()

    def refused(ints, reals, match, root=leaf):
        with pytest.raises(ValueError, match=match):
            geom.Scene(ints, reals, root)

    geom.Scene(ni, nr, leaf)
    n_v = 8
    stream = 16 * 2            # the header is node 1, the stream starts at node 2
    r = nr.copy(); r[stream + 3 * n_v] = 0.5
    refused(ni, r, "whole number")
    r = nr.copy(); r[stream + 3 * n_v + 1] = 99
    refused(ni, r, "whole number")
    r = nr.copy(); r[stream + 1] = np.nan
    refused(ni, r, "not finite")
    r = nr.copy(); r[stream + 1] = 1.5        # a vertex outside the leaf's box
    refused(ni, r, "do not contain the vertices")
    r = nr.copy(); r[-1] = 1.0                # padding
    refused(ni, r, "padding")
    i = ni.copy(); i[2] = 2
    refused(i, nr, "open-surface flag")
    i = ni.copy(); i[1] = 2
    refused(i, nr, "not the header")
    i = ni.copy(); i[5] = 99
    refused(i, nr, "records")
    refused(ni, nr, "data record", root=2)
    assert geom.SceneBuilder().add_mesh(v, f) == 0


def test_unit_mistake_is_caught_where_the_domain_is_known(tmp_path):
    from peclet import dem
    m = trimesh.creation.box(extents=(400.0, 600.0, 400.0))       # a vessel in millimetres
    m.export(tmp_path / "vessel.stl")
    sim = dem.Simulation(10)
    sim.set_domain((-0.5, -0.5, -0.5), (0.5, 1.0, 0.5))            # a domain in metres
    b = geom.SceneBuilder()
    leaf = b.add_mesh_file(tmp_path / "vessel.stl")
    ni, nr, _, _ = b.encode()
    with pytest.raises(ValueError, match="times the domain"):
        sim.add_analytic_wall(ni, nr, leaf, True, 0.2, 0.5)
    assert sim.num_walls == 0
    b = geom.SceneBuilder()
    leaf = b.add_mesh_file(tmp_path / "vessel.stl", scale=0.001)
    ni, nr, _, _ = b.encode()
    assert sim.add_analytic_wall(ni, nr, leaf, True, 0.2, 0.5) == 0


def test_without_trimesh_only_reading_a_file_needs_it(monkeypatch, tmp_path):
    """peclet works without trimesh; reading a file says which extra to install."""
    import sys
    monkeypatch.setitem(sys.modules, "trimesh", None)       # import trimesh now fails
    v, f = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), np.array([[0, 1, 2]])
    b = geom.SceneBuilder()
    b.add_mesh(v, f, open_surface=True)
    (tmp_path / "a.stl").write_text("solid a\nendsolid a\n")
    with pytest.raises(ImportError, match=r"peclet\[mesh\]"):
        b.add_mesh_file(tmp_path / "a.stl")


def test_banded_grid_is_the_grid_near_the_surface():
    """add_grid_from(band=b) keeps the samples below b and lower bounds (>= b) above it: near
    the surface it interpolates the same samples, and beyond the band it is at least b."""
    b = geom.SceneBuilder()
    sph = b.add_mesh(*bumpy_sphere())
    full = b.compile(b.add_grid_from(sph, cells=24))
    banded = b.compile(b.add_grid_from(sph, cells=24, band=1.0))
    p = np.random.default_rng(4).uniform(-4, 5, (4000, 3)) + [0.3, -0.2, 5.0]
    d_full, d_band = full.distance(p), banded.distance(p)
    h = (np.asarray(full.bounds[1]) - np.asarray(full.bounds[0])).max() / 24
    near = d_full < 1.0 - 2 * h          # every sample of the cell is within the band
    assert near.sum() > 200
    assert (d_band[near] == d_full[near]).all()
    assert (d_band[d_full >= 1.0 + 2 * h] >= 1.0 - 1e-5).all()
