"""Grain shapes: registry, mass properties against closed forms, surface samples, frames,
per-grain shape ids through add/remove and checkpoints, and refused input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_scenes import quat_axis_angle, quat_product, quat_rotate
from peclet import dem
from peclet.core import geom


def _tree(build):
    b = geom.SceneBuilder()
    root = build(b)
    ints, reals = b.encode()[:2]
    return np.asarray(ints, np.int32), np.asarray(reals, np.float32), root


def _register(sim, build, **kw):
    return sim.add_grain_shape(*_tree(build), **kw)


# closed forms per unit density: (volume, principal moments per unit mass, sorted)
def _cylinder(r, h):
    v = math.pi * r * r * h
    return v, sorted([r * r / 2, (3 * r * r + h * h) / 12, (3 * r * r + h * h) / 12])


def _box(a, b, c):  # half extents
    return 8 * a * b * c, sorted([(b * b + c * c) / 3, (a * a + c * c) / 3, (a * a + b * b) / 3])


def _ring(ro, ri, h):
    v = math.pi * (ro * ro - ri * ri) * h
    s = ro * ro + ri * ri
    return v, sorted([s / 2, (3 * s + h * h) / 12, (3 * s + h * h) / 12])


def _capsule(r, a):  # radius, half length of the segment
    mc, ms = math.pi * r * r * 2 * a, 4 / 3 * math.pi * r ** 3
    axis = mc * r * r / 2 + ms * 2 / 5 * r * r
    perp = mc * (r * r / 4 + a * a / 3) + ms * (2 / 5 * r * r + a * a + 3 * a * r / 4)
    v = mc + ms
    return v, sorted([axis / v, perp / v, perp / v])


CLOSED_FORMS = {
    "cylinder": (lambda b: b.add_leaf("cylinder", [0.5, 0.8]), _cylinder(0.5, 1.6)),
    "box": (lambda b: b.add_leaf("box", [0.3, 0.5, 0.8]), _box(0.3, 0.5, 0.8)),
    "ring": (lambda b: b.add_leaf("hollow_cylinder", [1.0, 1.0, 0.3]), _ring(1.0, 0.7, 1.0)),
    "capsule": (lambda b: b.add_leaf("capsule", [0.4, 0.7]), _capsule(0.4, 0.7)),
}


@pytest.mark.parametrize("name", list(CLOSED_FORMS))
def test_mass_properties_match_closed_forms(name):
    build, (volume, moments) = CLOSED_FORMS[name]
    sim = dem.Simulation(1)
    p = sim.shape_properties(_register(sim, build))
    assert abs(p.volume / volume - 1) < 1e-3
    np.testing.assert_allclose(sorted(p.principal_moments), moments, rtol=1e-3)
    np.testing.assert_allclose(p.centre_of_mass, 0.0, atol=1e-6)
    # the tensor is returned about the centre, along the drawn axes, per unit density
    np.testing.assert_allclose(sorted(np.linalg.eigvalsh(p.inertia) / p.volume), moments, rtol=1e-3)


def test_a_drawn_rotated_offset_box_has_its_principal_frame_found():
    q = quat_product(quat_axis_angle((0, 0, 1), 0.7), quat_axis_angle((1, 1, 0), 0.4))
    t = (0.3, -1.2, 2.0)
    half = (0.3, 0.5, 0.8)
    sim = dem.Simulation(1)
    p = sim.shape_properties(_register(sim, lambda b: b.add_leaf("box", list(half), translation=t, rotation=q)))
    volume, moments = _box(*half)
    assert abs(p.volume / volume - 1) < 1e-3
    np.testing.assert_allclose(p.centre_of_mass, t, atol=1e-4)
    # each principal axis (the principal frame's axes turned into the tree frame) is the
    # drawn box axis whose moment it carries
    for k in range(3):
        axis = quat_rotate(p.principal_axes, np.eye(3)[k])
        drawn = quat_rotate(q, np.eye(3))  # rows: the box's axes in the tree frame
        match = int(np.argmax(np.abs(drawn @ axis)))
        assert abs(abs(drawn[match] @ axis) - 1) < 1e-4
        a, b_, c = half
        own = [(b_ * b_ + c * c) / 3, (a * a + c * c) / 3, (a * a + b_ * b_) / 3][match]
        assert abs(p.principal_moments[k] / own - 1) < 1e-3


def test_an_l_shaped_union_against_the_parallel_axis_theorem():
    # two boxes side by side (touching, not overlapping): the union's moments are the sum
    # of the boxes' about the common centre of mass
    boxes = [((0.5, 0.2, 0.3), (0.0, 0.0, 0.0)), ((0.2, 0.6, 0.3), (0.7, 0.4, 0.0))]

    def build(b):
        a = b.add_leaf("box", list(boxes[0][0]), translation=boxes[0][1])
        c = b.add_leaf("box", list(boxes[1][0]), translation=boxes[1][1])
        return b.add_union(a, c)

    sim = dem.Simulation(1)
    p = sim.shape_properties(_register(sim, build))
    vols = [8 * h[0] * h[1] * h[2] for h, _ in boxes]
    com = sum(v * np.asarray(c) for v, (_, c) in zip(vols, boxes)) / sum(vols)
    inertia = np.zeros((3, 3))
    for v, (h, c) in zip(vols, boxes):
        own = np.diag([(h[1] ** 2 + h[2] ** 2) / 3, (h[0] ** 2 + h[2] ** 2) / 3, (h[0] ** 2 + h[1] ** 2) / 3]) * v
        d = np.asarray(c) - com
        inertia += own + v * (d @ d * np.eye(3) - np.outer(d, d))
    assert abs(p.volume / sum(vols) - 1) < 1e-3
    np.testing.assert_allclose(p.centre_of_mass, com, atol=1e-3 * 0.6)
    np.testing.assert_allclose(p.inertia, inertia, atol=1e-3 * np.trace(inertia))
    np.testing.assert_allclose(sorted(p.principal_moments), sorted(np.linalg.eigvalsh(inertia) / sum(vols)),
                               rtol=1e-3)


def test_surface_samples_lie_on_the_surface_cover_it_and_hold_the_rims():
    r, hh = 0.5, 0.8
    sim = dem.Simulation(1)
    shape = _register(sim, lambda b: b.add_leaf("cylinder", [r, hh]))
    props = sim.shape_properties(shape)
    pts, nrm = sim.shape_samples(shape)
    h = props.sample_spacing
    assert len(pts) == props.samples > 50
    rho = np.hypot(pts[:, 0], pts[:, 2])
    # on the surface: on a cap (|y| = hh, rho <= r) or on the side (rho = r, |y| <= hh)
    on_cap = (np.abs(np.abs(pts[:, 1]) - hh) < 1e-5) & (rho <= r + 1e-5)
    on_side = (np.abs(rho - r) < 1e-5) & (np.abs(pts[:, 1]) <= hh + 1e-5)
    assert (on_cap | on_side).all()
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
    # a Poisson-disc pattern: no two samples closer than the spacing
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + 10 * np.eye(len(pts))
    assert d.min() >= h * (1 - 1e-5)
    # the rims are sampled (a rim point is on a cap and on the side): every point of a rim
    # has a rim sample within a spacing (a greedy Poisson-disc pattern leaves no gap of two)
    rim = pts[on_cap & on_side]
    ring = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    for y in (-hh, hh):
        probe = np.column_stack([r * np.cos(ring), np.full(720, y), r * np.sin(ring)])
        assert np.linalg.norm(probe[:, None] - rim[None], axis=-1).min(axis=1).max() < 1.02 * h
    # and the surface is covered: every point of it has a sample within 1.5 spacings
    rng = np.random.default_rng(1)
    phi, y = rng.uniform(0, 2 * math.pi, 2000), rng.uniform(-hh, hh, 2000)
    side = np.column_stack([r * np.cos(phi), y, r * np.sin(phi)])
    rad, phi2 = r * np.sqrt(rng.uniform(0, 1, 1000)), rng.uniform(0, 2 * math.pi, 1000)
    cap = np.column_stack([rad * np.cos(phi2), np.full(1000, hh), rad * np.sin(phi2)])
    probe = np.vstack([side, cap])
    gap = np.linalg.norm(probe[:, None] - pts[None], axis=-1).min(axis=1)
    assert gap.max() < 1.5 * h
    # outward normals: the side's point away from the axis, the caps' along +-y (rims between)
    side_only = on_side & ~on_cap
    radial = np.column_stack([pts[:, 0], np.zeros(len(pts)), pts[:, 2]]) / np.maximum(rho, 1e-9)[:, None]
    assert (np.einsum("ij,ij->i", nrm[side_only], radial[side_only]) > 0.999).all()
    assert (np.abs(nrm[on_cap & ~on_side, 1]) > 0.999).all()


def test_bounding_radius_covers_the_solid_closely():
    sim = dem.Simulation(1)
    p = sim.shape_properties(_register(sim, lambda b: b.add_leaf("box", [0.3, 0.5, 0.8])))
    exact = math.sqrt(0.3 ** 2 + 0.5 ** 2 + 0.8 ** 2)
    assert exact <= p.bounding_radius < 1.01 * exact


def _two_grains(sim):
    sim.set_positions([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])


def test_orientations_speak_of_the_drawn_frame():
    # a box drawn turned: its principal frame differs from the tree's, but what the user
    # sets is what the user reads, and turning by q turns the drawn frame by q
    sim = dem.Simulation(4)
    _two_grains(sim)
    tilt = quat_axis_angle((1, 2, 3), 0.5)
    shape = _register(sim, lambda b: b.add_leaf("box", [0.3, 0.5, 0.8], rotation=tilt))
    assert np.abs(np.asarray(sim.shape_properties(shape).principal_axes[:3])).max() > 0.05
    sim.set_grain_shapes([shape, 0])
    np.testing.assert_allclose(sim.get_orientations(), [[0, 0, 0, 1], [0, 0, 0, 1]], atol=1e-6)
    q = quat_axis_angle((0, 1, 0), 1.1)
    sim.set_orientations([q, q])
    np.testing.assert_allclose(sim.get_orientations(), [q, q], atol=1e-6)
    sim.set_grain_shapes([0, shape])  # a grain that changes shape keeps its drawn frame
    np.testing.assert_allclose(sim.get_orientations(), [q, q], atol=1e-6)
    np.testing.assert_array_equal(sim.get_grain_shapes(), [0, shape])


def test_inertia_follows_mass_size_and_shape():
    sim = dem.Simulation(4)
    _two_grains(sim)
    r, hh = 0.5, 0.8
    shape = _register(sim, lambda b: b.add_leaf("cylinder", [r, hh]))
    sim.set_grain_shapes([shape, shape])
    sim.set_scales([1.0, 2.0])
    sim.set_density(3.0)
    v, _ = _cylinder(r, 2 * hh)
    m = 3.0 * v * np.array([1.0, 8.0])
    np.testing.assert_allclose(1 / sim.get_inv_mass(), m, rtol=1e-3)
    moments = np.array([(3 * r * r + 4 * hh * hh) / 12, r * r / 2, (3 * r * r + 4 * hh * hh) / 12])
    want = 1 / (m[:, None] * np.array([1.0, 4.0])[:, None] * moments[None])
    np.testing.assert_allclose(sim.get_principal_inv_inertia(), want, rtol=1e-3)
    sim.set_inv_mass([0.5, 0.0])
    np.testing.assert_allclose(sim.get_principal_inv_inertia()[0], 0.5 / moments, rtol=1e-3)
    np.testing.assert_array_equal(sim.get_principal_inv_inertia()[1], 0.0)


def test_add_and_remove_grains_keep_the_shapes(tmp_path):
    sim = dem.Simulation(10)
    sim.set_positions([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    cyl = _register(sim, lambda b: b.add_leaf("cylinder", [0.5, 0.5]))
    box = _register(sim, lambda b: b.add_leaf("box", [0.4, 0.4, 0.4]))
    sim.set_grain_shapes([cyl, 0, box])
    sim.add_grains([[9.0, 0.0, 0.0], [12.0, 0.0, 0.0]], shapes=[box, 0])
    np.testing.assert_array_equal(sim.get_grain_shapes(), [cyl, 0, box, box, 0])
    sim.remove_grains([1])
    np.testing.assert_array_equal(sim.get_grain_shapes(), [cyl, box, box, 0])
    q = [quat_axis_angle((1, 0, 0), 0.3 * k) for k in range(4)]
    sim.set_orientations(q)
    sim.save_checkpoint(tmp_path / "s.ckpt")
    got = dem.Simulation.load_checkpoint(tmp_path / "s.ckpt")
    assert got.num_shapes == 2
    np.testing.assert_array_equal(got.get_grain_shapes(), sim.get_grain_shapes())
    assert got.get_orientations().tobytes() == sim.get_orientations().tobytes()
    for s in (cyl, box):
        a, b = sim.shape_properties(s), got.shape_properties(s)
        assert a.volume == b.volume and a.principal_moments == b.principal_moments
        assert sim.shape_samples(s)[0].tobytes() == got.shape_samples(s)[0].tobytes()


@pytest.mark.slow
def test_upstream_spellings():
    sim = dem.Simulation(4)
    _two_grains(sim)
    s = sim.initialize_shape("ring", 1.0, 1.0, 0.3)
    np.testing.assert_array_equal(sim.get_grain_shapes(), [s, s])
    v, _ = _ring(1.0, 0.7, 1.0)
    assert abs(sim.shape_properties(s).volume / v - 1) < 1e-3
    c = sim.initialize_shape("cylinder", 0.5, 1.0)
    assert abs(sim.shape_properties(c).volume / (math.pi * 0.25) - 1) < 1e-3
    b = sim.initialize_shape("box", 0.5, 1.0, 2.0)
    assert abs(sim.shape_properties(b).volume / 2.0 - 1) < 1e-3
    assert sim.initialize_shape("sphere", 0.25) == 0
    np.testing.assert_array_equal(sim.get_grain_shapes(), [0, 0])
    assert sim.get_sphere_shape() == 0.25
    # a sampled sphere of radius 0.5: volume within its grid's resolution
    n, h = 24, 0.05
    ax = -0.6 + h * np.arange(n)
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    grid = (np.sqrt(X ** 2 + Y ** 2 + Z ** 2) - 0.5).reshape(-1, order="F")
    g = sim.set_sdf_shape(grid, n, n, n, (-0.6, -0.6, -0.6), h)
    assert abs(sim.shape_properties(g).volume / (4 / 3 * math.pi * 0.125) - 1) < 1e-2
    np.testing.assert_array_equal(sim.get_grain_shapes(), [g, g])


def test_bad_shapes_are_refused_with_the_state_unchanged():
    sim = dem.Simulation(4)
    sim.set_domain((-5, -5, -5), (5, 5, 5))
    _two_grains(sim)
    cyl = _register(sim, lambda b: b.add_leaf("cylinder", [0.5, 0.5]))
    before = (sim.get_grain_shapes().copy(), sim.num_shapes)
    with pytest.raises(IndexError, match="names no grain shape"):
        sim.set_grain_shapes([cyl, cyl + 1])
    with pytest.raises(IndexError, match="names no grain shape"):
        sim.set_grain_shapes([-1, 0])
    with pytest.raises(ValueError, match="encloses no volume"):
        _register(sim, lambda b: b.add_difference(b.add_leaf("sphere", [0.5]), b.add_leaf("sphere", [1.0])))
    with pytest.raises(ValueError, match="bounded"):
        _register(sim, lambda b: b.add_union(b.add_leaf("sphere", [0.5]), b.add_leaf("half_space", [0, 1, 0, 0])))
    with pytest.raises(ValueError, match="larger than the domain allows"):
        sim.set_grain_shapes([_register(sim, lambda b: b.add_leaf("box", [4.0, 4.0, 4.0])), 0])
    with pytest.raises(ValueError, match="shell point"):
        _register(sim, lambda b: b.add_leaf("sphere", [0.5]), shell=[[0.5, 0, 0], [0.9, 0, 0]])
    with pytest.raises(ValueError, match="sample spacing"):
        _register(sim, lambda b: b.add_leaf("sphere", [0.5]), sample_spacing=5.0)
    with pytest.raises(IndexError, match="names no grain shape"):
        sim.add_grains([[1.0, 1.0, 1.0]], shapes=[7])
    np.testing.assert_array_equal(sim.get_grain_shapes(), before[0])
    assert sim.num_particles == 2
    # the box registered above is kept (registration succeeded); only its use was refused
    assert sim.num_shapes == before[1] + 1
