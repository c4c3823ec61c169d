"""Contacts of shaped grains against walls, spheres and each other, checked against closed
forms of rigid-body statics and dynamics (resting heights, the rolling and sliding
accelerations on an incline, a sphere on a ring's rim) and against published packing data."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dem_scenes import G, add_wall, floor_tree, new_sim
from peclet import dem
from peclet.core import geom


def _shape(sim, leaf, params, **kw):
    b = geom.SceneBuilder()
    root = b.add_leaf(leaf, params)
    ints, reals = b.encode()[:2]
    return sim.add_grain_shape(ints, reals, root, **kw)


def _on_floor(n=1, friction=0.5, gravity=(0.0, -G, 0.0), threads=1):
    sim = new_sim(max(n, 2), (-10.0, -2.0, -10.0), (10.0, 20.0, 10.0), 0.5, gravity=gravity, threads=threads)
    sim.set_material_params(0.0, 0.0, friction)
    b, root = floor_tree("half_space")
    add_wall(sim, b, root, False, 0.0, friction)
    return sim


def _up_in_body(sim, i=0):
    """The world's +y in grain i's drawn frame."""
    return Rotation.from_quat(sim.get_orientations()[i].astype(np.float64)).inv().apply([0.0, 1.0, 0.0])


@pytest.mark.parametrize("name, leaf, params, rest_heights", [
    # a tablet (radius 0.5, thickness 0.2) can only rest on a face: its half thickness
    ("tablet", "cylinder", [0.5, 0.1], {1: 0.1}),
    # a box rests on one of its faces: the half extent along the axis that ends up vertical
    ("box", "box", [0.3, 0.2, 0.1], {0: 0.3, 1: 0.2, 2: 0.1}),
])
@pytest.mark.slow
def test_a_dropped_flat_body_comes_to_rest_on_a_face(name, leaf, params, rest_heights):
    sim = _on_floor()
    sim.set_positions([[0.0, 1.0, 0.0]])
    sim.set_inv_mass([1.0])
    sim.set_grain_shapes([_shape(sim, leaf, params)])
    sim.set_orientations([Rotation.from_euler("xyz", [30, 20, 10], degrees=True).as_quat()])
    sim.run(6000, 1e-3)  # it lands on an edge and rocks a while before it lies still
    up = _up_in_body(sim)
    axis = int(np.argmax(np.abs(up)))
    assert axis in rest_heights, f"the {name} rests on an edge: world up is {up} in its frame"
    assert abs(abs(up[axis]) - 1.0) < 1e-4, f"the {name} is tilted: world up is {up} in its frame"
    np.testing.assert_allclose(sim.get_positions()[0, 1], rest_heights[axis], atol=2e-3)
    assert np.linalg.norm(sim.get_velocities()[0]) < 1e-3


def test_the_floor_carries_a_resting_boxs_weight_under_its_centre():
    mass = 2.5
    sim = _on_floor()
    sim.set_positions([[0.3, 0.25, -0.2]])
    sim.set_inv_mass([1.0 / mass])
    sim.set_grain_shapes([_shape(sim, "box", [0.4, 0.2, 0.3])])
    sim.run(1500, 1e-3)
    force = sim.get_wall_force(0)
    np.testing.assert_allclose(force, [0.0, -mass * G, 0.0], atol=1e-3 * mass * G)
    # the moment about the box's centre vanishes: the load acts under it
    torque = sim.get_wall_torque(0, center=sim.get_positions()[0])
    np.testing.assert_allclose(torque, 0.0, atol=1e-3 * mass * G)


def test_a_cylinder_stands_on_its_end_and_another_on_top_of_it():
    # shape against wall and shape against shape, flat face on flat face
    r, half = 0.3, 0.5
    sim = _on_floor(n=2)
    sim.set_positions([[0.0, half + 0.01, 0.0], [0.05, 3 * half + 0.05, 0.0]])
    sim.set_inv_mass([1.0, 1.0])
    s = _shape(sim, "cylinder", [r, half])
    sim.set_grain_shapes([s, s])
    sim.run(2000, 1e-3)
    x = sim.get_positions()
    np.testing.assert_allclose(x[:, 1], [half, 3 * half], atol=3e-3)
    for i in range(2):
        assert abs(_up_in_body(sim, i)[1]) > 1 - 1e-4
    sim.run(1000, 1e-3)  # at rest: the stack creeps by less than 0.1 mm in a second
    assert np.abs(sim.get_positions() - x).max() < 1e-4


INCLINE = math.radians(20.0)


def _on_incline(position, friction):
    # the incline is the floor with gravity turned by the incline's angle: down-slope is +x
    sim = _on_floor(friction=friction, gravity=(G * math.sin(INCLINE), -G * math.cos(INCLINE), 0.0))
    sim.set_positions([position])
    sim.set_inv_mass([1.0])
    return sim


def _slope_acceleration(sim, steps=400, dt=5e-4):
    sim.run(100, dt)  # settle onto the slope
    x0, t0 = sim.get_positions()[0, 0], sim.time
    v0 = sim.get_velocities()[0, 0]
    sim.run(steps, dt)
    t = sim.time - t0
    return 2.0 * (sim.get_positions()[0, 0] - x0 - v0 * t) / t ** 2


def test_a_cylinder_on_its_side_rolls_down_an_incline_at_two_thirds_of_g_sin():
    # rolling without slip (mu >= tan(theta) / 3 for a solid cylinder): a = 2/3 g sin(theta)
    r, half = 0.3, 0.4
    sim = _on_incline([0.0, r, 0.0], friction=0.8)
    sim.set_grain_shapes([_shape(sim, "cylinder", [r, half])])
    sim.set_orientations([Rotation.from_euler("x", 90, degrees=True).as_quat()])  # axis along z: rolls along x
    a = _slope_acceleration(sim)
    np.testing.assert_allclose(a, 2.0 / 3.0 * G * math.sin(INCLINE), rtol=0.02)
    # rolling: the contact point does not slip, w_z = -v_x / r
    v, w = sim.get_velocities()[0], sim.get_angular_velocities()[0]
    np.testing.assert_allclose(w[2], -v[0] / r, rtol=0.02)


def test_a_cylinder_on_its_end_slides_down_an_incline_against_coulomb_friction():
    # sliding on a flat face (mu < tan(theta)): a = g (sin(theta) - mu cos(theta)); no turn
    r, half, mu = 0.3, 0.2, 0.2
    sim = _on_incline([0.0, half, 0.0], friction=mu)
    sim.set_grain_shapes([_shape(sim, "cylinder", [r, half])])
    a = _slope_acceleration(sim)
    np.testing.assert_allclose(a, G * (math.sin(INCLINE) - mu * math.cos(INCLINE)), rtol=0.02)
    assert abs(_up_in_body(sim)[1]) > 1 - 1e-4


def test_a_cylinder_on_its_end_holds_on_an_incline_below_its_friction_angle():
    r, half = 0.3, 0.2
    sim = _on_incline([0.0, half, 0.0], friction=0.5)  # tan(20 deg) = 0.36 < 0.5
    sim.set_grain_shapes([_shape(sim, "cylinder", [r, half])])
    sim.run(100, 5e-4)
    x0 = sim.get_positions()[0, 0]
    sim.run(1000, 5e-4)
    assert abs(sim.get_positions()[0, 0] - x0) < 1e-3


@pytest.mark.parametrize("pair_mu, global_mu", [(0.2, 0.8), (0.5, 0.1)])
def test_a_cylinder_on_an_incline_slides_or_holds_by_its_pair_materials_friction(pair_mu, global_mu):
    # the grain (material 1) and the incline (material 2) meet with the pair table's
    # friction, not the global one nor the wall's own: a = g (sin(theta) - mu cos(theta))
    # when mu < tan(theta) = 0.36, else it holds
    r, half = 0.3, 0.2
    sim = _on_incline([0.0, half, 0.0], friction=global_mu)
    sim.set_pair_material(1, 2, 0.0, pair_mu)
    sim.set_material_ids([1])
    sim.set_wall_material_id(0, 2)
    sim.set_grain_shapes([_shape(sim, "cylinder", [r, half])])
    a = _slope_acceleration(sim)
    expected = max(G * (math.sin(INCLINE) - pair_mu * math.cos(INCLINE)), 0.0)
    np.testing.assert_allclose(a, expected, rtol=0.02, atol=1e-3 * G)


def test_cohesion_with_a_shaped_grain_is_refused_at_the_step():
    # the shaped contacts carry no bonds (ISSUES.md): a cohesive pair of a shaped grain's
    # material is refused before the step changes anything
    sim = _on_floor()
    sim.set_positions([[0.0, 0.5, 0.0]])
    sim.set_inv_mass([1.0])
    sim.set_pair_material(1, 1, 0.0, 0.5, cohesion=0.1)
    sim.set_material_ids([1])
    sim.set_grain_shapes([_shape(sim, "box", [0.3, 0.2, 0.1])])
    x = sim.get_positions()
    with pytest.raises(ValueError, match="cohesion with grain shapes is not supported yet"):
        sim.run(1, 1e-3)
    assert sim.time == 0.0 and (sim.get_positions() == x).all()


RING = (0.5, 0.3, 0.2)  # outer radius, full height, wall thickness: the hole's radius is 0.3


def _ring_on_floor():
    sim = _on_floor(n=2)
    ro, h, t = RING
    sim.set_positions([[0.0, 0.5 * h, 0.0], [0.0, 2.0, 0.0]])
    sim.set_inv_mass([0.0, 1.0])  # the ring is held in place
    sim.set_grain_shapes([_shape(sim, "hollow_cylinder", list(RING), sample_spacing=0.04), 0])
    return sim


@pytest.mark.slow
def test_a_sphere_smaller_than_a_rings_hole_falls_through_it_to_the_floor():
    sim = _ring_on_floor()
    r = 0.15
    sim.set_radii([0.5, r])
    sim.run(1500, 1e-3)
    np.testing.assert_allclose(sim.get_positions()[1], [0.0, r, 0.0], atol=2e-3)


@pytest.mark.slow
def test_a_sphere_larger_than_a_rings_hole_rests_on_its_inner_rim():
    # a ball on a circular rim of radius a at height h: centre at h + sqrt(R^2 - a^2)
    sim = _ring_on_floor()
    ro, h, t = RING
    a, r = ro - t, 0.4
    sim.set_radii([0.5, r])
    sim.run(1500, 1e-3)
    np.testing.assert_allclose(sim.get_positions()[1], [0.0, h + math.sqrt(r * r - a * a), 0.0], atol=2e-3)


SPHERE_OF_CYLINDER = 0.5 * 1.5 ** (1.0 / 3.0)  # radius of the sphere of a unit cylinder's volume


@pytest.mark.slow
def test_a_rod_passes_through_a_rings_hole_to_the_floor():
    # concave against convex, shape against shape: the rod (radius 0.1) fits the hole (0.3)
    sim = _ring_on_floor()
    sim.set_positions([[0.0, 0.5 * RING[1], 0.0], [0.05, 1.0, 0.0]])
    rod = _shape(sim, "cylinder", [0.1, 0.4])
    sim.set_grain_shapes([sim.get_grain_shapes()[0], rod])
    sim.run(1500, 1e-3)
    x = sim.get_positions()[1]
    assert math.hypot(x[0], x[2]) < 0.3, "the rod is not in the hole"
    # it stands on the floor, upright or leaning on the rim: the lowest point of a cylinder
    # of half length h and radius r whose axis makes cos(t) = a_y with the vertical is
    # h |a_y| + r sin(t) below its centre
    a_y = Rotation.from_quat(sim.get_orientations()[1].astype(np.float64)).apply([0.0, 1.0, 0.0])[1]
    lowest = x[1] - (0.4 * abs(a_y) + 0.1 * math.sqrt(max(0.0, 1.0 - a_y * a_y)))
    assert abs(lowest) < 2e-3, f"the rod's lowest point is {lowest:.4f} above the floor"


def _pour(n_side, layers, width, threads=1, seed=1, spacing=None, spheres=False):
    """Cylinders of aspect ratio 1 (diameter 1), or spheres of their volume, poured from a
    lattice onto a floor in a box periodic in x and z."""
    n = n_side * n_side * layers
    sim = new_sim(n, (-width / 2, -1.0, -width / 2), (width / 2, 3.0 + 1.6 * layers, width / 2),
                  SPHERE_OF_CYLINDER if spheres else 0.5, threads=threads)
    sim.enable_periodicity(True, False, True)
    sim.set_material_params(0.3, 0.0, 0.5)
    b, root = floor_tree("half_space")
    add_wall(sim, b, root, False, 0.3, 0.5)
    g = (np.arange(n_side) + 0.5) * width / n_side - width / 2
    rng = np.random.default_rng(seed)
    pos = np.array([[x, 1.0 + 1.6 * k, z] for k in range(layers) for x in g for z in g])
    sim.set_positions(pos + rng.uniform(-0.05, 0.05, (n, 3)))
    sim.set_inv_mass(np.ones(n))
    if not spheres:
        sim.set_grain_shapes(np.full(n, _shape(sim, "cylinder", [0.5, 0.5], sample_spacing=spacing)))
    sim.set_orientations(Rotation.random(n, random_state=seed + 1).as_quat())
    sim.set_velocities(rng.normal(0.0, 0.5, (n, 3)))
    return sim


@pytest.mark.slow
@pytest.mark.parametrize("threads", [2])
def test_a_pour_of_cylinders_and_spheres_is_bit_identical_across_thread_counts(threads):
    def run(t):
        sim = _pour(3, 3, 4.5, threads=t, spacing=0.12)
        ids = sim.get_grain_shapes()
        ids[::3] = 0  # a mixture: every third grain a sphere
        sim.set_grain_shapes(ids)
        sim.run(300, 2e-3)
        return b"".join(a.tobytes() for a in (sim.get_positions(), sim.get_velocities(),
                                              sim.get_angular_velocities(), sim.get_orientations(),
                                              sim.get_wall_force(0)))
    assert run(1) == run(threads)


@pytest.mark.slow
def test_a_pour_of_cylinders_resumes_from_a_checkpoint_bit_for_bit(tmp_path):
    sim = _pour(3, 3, 4.5, spacing=0.12)
    sim.run(250, 2e-3)  # in contact: the floor and each other
    sim.save_checkpoint(tmp_path / "pour.ckpt")
    resumed = dem.Simulation.load_checkpoint(tmp_path / "pour.ckpt")
    for s in (sim, resumed):
        s.run(100, 2e-3)
    for get in ("get_positions", "get_velocities", "get_angular_velocities", "get_orientations"):
        assert getattr(sim, get)().tobytes() == getattr(resumed, get)().tobytes(), get


def test_a_pour_of_cylinders_and_spheres_of_materials_resumes_from_a_checkpoint_bit_for_bit(tmp_path):
    # shapes and materials in one file (version 6): shape ids, material ids, the pair table
    # and a wall's material come back, so the pour continues as it would have
    sim = _pour(3, 2, 4.5, spacing=0.12)
    ids = sim.get_grain_shapes()
    ids[::3] = 0
    sim.set_grain_shapes(ids)
    sim.set_pair_material(0, 1, 0.2, 0.3)
    sim.set_pair_material(1, 2, 0.1, 0.8)
    sim.set_material_ids(np.arange(sim.num_particles) % 2)
    sim.set_wall_material_id(0, 2)
    sim.run(200, 2e-3)  # in contact: the floor and each other
    sim.save_checkpoint(tmp_path / "pour.ckpt")
    resumed = dem.Simulation.load_checkpoint(tmp_path / "pour.ckpt")
    assert (resumed.get_material_ids() == sim.get_material_ids()).all()
    assert (resumed.get_grain_shapes() == sim.get_grain_shapes()).all() and resumed.get_wall_material_id(0) == 2
    for s in (sim, resumed):
        s.run(100, 2e-3)
    for get in ("get_positions", "get_velocities", "get_angular_velocities", "get_orientations"):
        assert getattr(sim, get)().tobytes() == getattr(resumed, get)().tobytes(), get
    assert sim.get_wall_force(0).tobytes() == resumed.get_wall_force(0).tobytes()


def _solid_fraction(x, q, y_lo, y_hi, width, spheres=False, points=200_000, seed=0):
    """The fraction of the slab y_lo < y < y_hi inside any grain (a cylinder of radius 0.5
    and full length 1 along its drawn y, or a sphere of its volume), by point sampling:
    independent of the solver's SDFs."""
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(-width / 2, width / 2, points), rng.uniform(y_lo, y_hi, points),
                         rng.uniform(-width / 2, width / 2, points)])
    inside = np.zeros(points, bool)
    rot = Rotation.from_quat(q.astype(np.float64))
    for i in range(len(x)):
        d = p - x[i]
        d[:, [0, 2]] -= width * np.round(d[:, [0, 2]] / width)  # periodic images in x and z
        near = np.flatnonzero((np.abs(d) < 0.75).all(axis=1))
        if spheres:
            inside[near[(d[near] ** 2).sum(axis=1) < SPHERE_OF_CYLINDER ** 2]] = True
            continue
        local = rot[i].inv().apply(d[near])
        inside[near[(local[:, 0] ** 2 + local[:, 2] ** 2 < 0.25) & (np.abs(local[:, 1]) < 0.5)]] = True
    return inside.mean()


def _zou_yu_porosity(sphericity, dense):
    """Zou and Yu (Powder Technol. 88, 71-79, 1996), cylinders: the porosity of random
    loose (ln e = psi^5.58 exp(5.89 (1 - psi)) ln 0.40) and dense (psi^6.74 exp(8.00 (1 - psi))
    ln 0.36) packing against Wadell's sphericity psi; psi = 1 gives the spheres' 0.40 and 0.36."""
    a, b, e1 = (6.74, 8.00, 0.36) if dense else (5.58, 5.89, 0.40)
    return math.exp(sphericity ** a * math.exp(b * (1.0 - sphericity)) * math.log(e1))


def _poured_porosity(spheres):
    width = 6.0
    sim = _pour(4, 8, width, threads=2, spacing=0.12, spheres=spheres)
    sim.run(2500, 2e-3)
    assert np.linalg.norm(sim.get_velocities(), axis=1).max() < 0.5, "the bed has not settled"
    x, q = sim.get_positions().astype(np.float64), sim.get_orientations()
    top = np.sort(x[:, 1])[-len(x) // 8]  # below the loose top layer
    return 1.0 - _solid_fraction(x, q, 1.0, top - 1.0, width, spheres=spheres)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="ISSUES.md: poured cylinders pack 5 % looser than spheres, "
                   "Zou and Yu's loose correlation says 1 % (measured 0.445 against 0.424)")
def test_poured_cylinders_pack_relative_to_spheres_as_zou_and_yus_loose_correlation():
    # The same pour of spheres of the cylinders' volume is the reference for what the small
    # periodic bed, its floor and the friction do to a loose packing; Zou and Yu's ratio of
    # the two loose porosities (1.009 at aspect ratio 1) is then the published part.
    aspect = 1.0
    psi = 2.0 * (1.5 * aspect) ** (2.0 / 3.0) / (1.0 + 2.0 * aspect)  # equal-volume sphere area / area
    want = _zou_yu_porosity(psi, dense=False) / _zou_yu_porosity(1.0, dense=False)
    got = _poured_porosity(spheres=False) / _poured_porosity(spheres=True)
    # 0.03: a quarter of the gap between Zou and Yu's loose and dense ratios (1.009, 0.897)
    assert abs(got - want) < 0.03, f"porosity ratio cylinders / spheres {got:.3f}, Zou and Yu {want:.3f}"
