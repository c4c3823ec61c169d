"""What the API calls mean, as the Simulation docstrings and docs/solver.md state them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_scenes import (G, add_wall, encoded, floor_tree, impeller_tree, new_sim, quat_axis_angle,
                        quat_product, quat_rotate)
from peclet import dem
from peclet.core import geom

R = 0.5


# -- step() with no argument ------------------------------------------------------------------

def test_step_without_dt_advances_nothing_but_relaxes_overlap():
    sim = new_sim(8, (-5.0,) * 3, (5.0,) * 3, R)  # gravity on: it must not act
    b, root = floor_tree("half_space")
    add_wall(sim, b, root, False, 0.5, 0.5)
    p = np.array([[0.0, 2.0, 0.0], [0.8, 2.0, 0.0],   # overlapping pair, 0.2 deep
                  [3.0, 0.3, 0.0],                    # 0.2 into the floor
                  [-3.0, 3.0, 2.0]], np.float32)      # free grain
    v = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 0.0], [0.5, 0.0, 0.0], [-2.0, 0.0, 1.0]], np.float32)
    w = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, -1.0]], np.float32)
    sim.set_positions(p)
    sim.set_velocities(v)
    sim.set_angular_velocities(w)
    for _ in range(10):
        sim.step()
    assert sim.time == 0.0
    assert np.array_equal(sim.get_velocities(), v) and np.array_equal(sim.get_angular_velocities(), w)
    x = sim.get_positions()
    assert np.linalg.norm(x[0] - x[1]) == pytest.approx(2 * R, abs=1e-5), "the overlap was not projected out"
    assert x[0, 1] == pytest.approx(2.0, abs=1e-6) and x[1, 1] == pytest.approx(2.0, abs=1e-6)
    assert x[2, 1] == pytest.approx(R, abs=1e-5), "the floor overlap was not projected out"
    assert np.array_equal(x[3], p[3]), "a grain without contacts moved"
    assert sim.max_overlap() < 1e-5


def test_free_spin_turns_the_orientation_by_w_t():
    # a grain without contacts keeps its spin, so its orientation turns by |w| t about the
    # world axis w: spun about y, then about a tilted axis, it ends at R(w2 t) R(w1 t)
    # (the integrator's first-order error is (|w| dt)^3 / 12 per step: 1e-4 rad here)
    sim = new_sim(4, (-9.0,) * 3, (9.0,) * 3, R, gravity=(0.0, 0.0, 0.0))
    sim.set_positions(np.array([[0.0, 0.0, 0.0]], np.float32))
    dt, steps = 1e-3, 600
    exact = (0.0, 0.0, 0.0, 1.0)  # grains start unrotated
    for w in ((0.0, 10.0, 0.0), (3.0, -4.0, 12.0)):
        sim.set_angular_velocities(np.array([w], np.float32))
        for _ in range(steps):
            sim.step(dt)
        exact = quat_product(quat_axis_angle(w, float(np.linalg.norm(w)) * dt * steps), exact)
    q = sim.get_orientations()[0].astype(float)
    angle = 2.0 * math.acos(min(1.0, abs(float(np.dot(q, exact)))))
    assert angle < 1e-3, f"the orientation is {angle:.2e} rad from R(w2 t) R(w1 t)"
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-6)


# -- wall transforms ---------------------------------------------------------------------------

def _probe_points(n=4000, seed=5):
    rng = np.random.default_rng(seed)
    return np.ascontiguousarray(rng.uniform(-9.0, 9.0, (n, 3)), np.float32)


def test_set_wall_transform_is_absolute_no_drift():
    sim = new_sim(1, (-20.0,) * 3, (20.0,) * 3, R)
    b, root = impeller_tree()
    wall = add_wall(sim, b, root, False, 0.2, 0.5)
    pts = _probe_points()
    home = np.asarray(sim.wall_sdf_at(wall, pts)).copy()
    rng = np.random.default_rng(9)
    theta = 0.0
    for _ in range(1000):  # a thousand small increments, as a stirring loop makes them
        theta += 1.5 * 2e-3
        sim.set_wall_transform(wall, tuple(rng.uniform(-1, 1, 3)), quat_axis_angle(rng.normal(size=3), theta))
    sim.set_wall_transform(wall, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    assert np.array_equal(np.asarray(sim.wall_sdf_at(wall, pts)), home), "placements compounded"


def test_set_wall_transform_places_the_authored_tree_rigidly():
    """wall_sdf_at(T p) after set_wall_transform(T) equals the authored tree's SDF at p,
    evaluated independently by the geometry layer."""
    sim = new_sim(1, (-20.0,) * 3, (20.0,) * 3, R)
    b, root = impeller_tree()
    wall = add_wall(sim, b, root, False, 0.2, 0.5)
    pts = _probe_points(2000).astype(np.float64)
    authored = np.asarray(b.evaluate(np.ascontiguousarray(pts, np.float32), root), np.float64)
    t = np.array([0.3, -0.7, 1.1])
    q = quat_product(quat_axis_angle([0, 1, 0], 0.9), quat_axis_angle([1, 0, 1], 0.3))
    sim.set_wall_transform(wall, tuple(t), q)
    moved = quat_rotate(q, pts) + t
    placed = np.asarray(sim.wall_sdf_at(wall, np.ascontiguousarray(moved, np.float32)), np.float64)
    assert np.max(np.abs(placed - authored)) < 1e-4


def test_wall_velocity_and_transform_are_independent():
    sim = new_sim(1, (-20.0,) * 3, (20.0,) * 3, R)
    b, root = impeller_tree()
    wall = add_wall(sim, b, root, False, 0.2, 0.5)
    pts = _probe_points(500)
    before = np.asarray(sim.wall_sdf_at(wall, pts)).copy()
    sim.set_wall_velocity(wall, (1.0, 2.0, 3.0), (0.0, 5.0, 0.0), (0.0, 0.0, 0.0))
    assert np.array_equal(np.asarray(sim.wall_sdf_at(wall, pts)), before), "a velocity moved the geometry"


# -- wall SDF sign -----------------------------------------------------------------------------

def test_wall_sdf_sign_container_positive_inside_solid_positive_outside():
    sim = new_sim(1, (-20.0,) * 3, (20.0,) * 3, R)
    b = geom.SceneBuilder()
    box = b.add_leaf("box", [2.0, 3.0, 4.0], translation=[1.0, 0.0, 0.0])
    container = add_wall(sim, b, box, True, 0.0, 0.0)
    solid = add_wall(sim, b, box, False, 0.0, 0.0)
    pts = np.array([[1.0, 0.0, 0.0],    # centre: 2 from the nearest face
                    [2.5, 0.0, 0.0],    # inside, 0.5 from the +x face
                    [5.0, 0.0, 0.0],    # outside, 2 beyond the +x face
                    [1.0, 0.0, -6.0]], np.float32)  # outside, 2 beyond the -z face
    inside_distance = np.array([2.0, 0.5, -2.0, -2.0])
    assert np.asarray(sim.wall_sdf_at(container, pts)) == pytest.approx(inside_distance, abs=1e-6)
    assert np.asarray(sim.wall_sdf_at(solid, pts)) == pytest.approx(-inside_distance, abs=1e-6)


def test_every_part_of_a_wall_with_many_parts_holds_grains():
    # a union of 70 spheres splits into 70 parts; the first 64 are culled by blocks of
    # grains, the rest are evaluated for every grain: both kinds must stop a grain dropped
    # on them, which then rests with its centre r_sphere + r_grain from the sphere's
    b = geom.SceneBuilder()
    centres = [(3.0 * k, 0.0, 0.0) for k in range(70)]
    root = b.add_leaf("sphere", [1.0], translation=list(centres[0]))
    for c in centres[1:]:
        root = b.add_union(root, b.add_leaf("sphere", [1.0], translation=list(c)))
    sim = new_sim(8, (-5.0, -5.0, -5.0), (215.0, 6.0, 5.0), R)
    add_wall(sim, b, root, False, 0.0, 0.0)
    on = [0, 63, 64, 69]
    sim.set_positions(np.array([[centres[k][0], 1.0 + R + 0.1, 0.0] for k in on], np.float32))
    for _ in range(300):
        sim.step(1e-3)
    x = sim.get_positions()
    for row, k in enumerate(on):
        d = float(np.linalg.norm(x[row] - np.array(centres[k])))
        assert d == pytest.approx(1.0 + R, abs=1e-3), f"sphere {k}: the grain's centre is {d:.4f} from its centre"


def test_grain_in_container_touches_the_inside():
    """A grain dropped in an inverted box rests on its floor from inside, at y = -hy + r."""
    sim = new_sim(1, (-5.0,) * 3, (5.0,) * 3, R)
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("box", [2.0, 2.0, 2.0]), True, 0.0, 0.5)
    sim.set_positions(np.array([[0.0, 1.0, 0.0]], np.float32))
    sim.run(600, 2e-3)
    assert sim.get_positions()[0, 1] == pytest.approx(-2.0 + R, abs=1e-3 * R)


# -- periodic axes -----------------------------------------------------------------------------

def test_periodic_axis_wraps_grains():
    sim = new_sim(2, (0.0, 0.0, 0.0), (10.0, 10.0, 10.0), R, gravity=(0.0, 0.0, 0.0))
    sim.enable_periodicity(True, False, False)
    sim.set_positions(np.array([[9.9, 5.0, 5.0], [0.2, 2.0, 2.0]], np.float32))
    sim.set_velocities(np.array([[10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]], np.float32))
    for _ in range(3):
        sim.step(0.01)
    x = sim.get_positions()
    assert x[0, 0] == pytest.approx(0.2, abs=1e-5) and x[1, 0] == pytest.approx(9.9, abs=1e-5)
    assert np.all((x[:, 0] >= 0.0) & (x[:, 0] < 10.0))
    assert np.array_equal(sim.get_velocities()[:, 0], np.array([10.0, -10.0], np.float32))


@pytest.mark.parametrize("box", [10.0, 2.4])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_contact_across_a_periodic_face(axis, box):
    """Two grains overlapping through a periodic face are pushed apart, equal and
    opposite, exactly as the same pair in the middle of the box. In the 2.4 box the
    pair's separation (0.9) is more than a quarter period, where the minimum image takes
    its full formula, also in the middle."""
    def relaxed(offset):
        sim = new_sim(2, (0.0, 0.0, 0.0), (box, box, box), R, gravity=(0.0, 0.0, 0.0))
        sim.enable_periodicity(True, True, True)
        p = np.full((2, 3), box / 2)
        p[0, axis], p[1, axis] = offset - 0.45, offset + 0.45  # 0.1 overlap
        p %= box
        sim.set_positions(p.astype(np.float32))
        for _ in range(5):
            sim.step()
        return sim.get_positions().astype(np.float64) - p

    across, middle = relaxed(0.0), relaxed(box / 2)
    assert across[0, axis] == pytest.approx(-0.05, abs=1e-5) and across[1, axis] == pytest.approx(0.05, abs=1e-5)
    assert np.abs(across - middle).max() < 1e-5


@pytest.mark.parametrize("threads", [1, 2])
def test_every_contact_of_a_still_periodic_lattice_is_warm_started(threads):
    """A cubic lattice of touching grains at rest in a fully periodic box keeps all its
    contacts from step to step, so from the second step on every contact must find the
    impulse of the step before, the ones across the periodic faces included (the z face
    joins the last slab of contacts to the first)."""
    n_side, d = 12, 2 * R
    sim = new_sim(n_side ** 3, (0.0, 0.0, 0.0), (n_side * d,) * 3, R, gravity=(0.0, 0.0, 0.0), threads=threads)
    sim.enable_periodicity(True, True, True)
    g = (np.arange(n_side) + 0.5) * d
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    sim.set_positions(np.ascontiguousarray(p, np.float32))
    sim.step(1e-3)
    assert sim.stats()["warm_starts"] == 0
    for _ in range(3):
        sim.step(1e-3)
        st = sim.stats()
        assert st["slabs"] > 2
        assert st["particle_contacts"] == 3 * n_side ** 3  # six touching neighbours each
        assert st["warm_starts"] == st["particle_contacts"]


# -- leaving the domain ------------------------------------------------------------------------

def test_step_error_when_a_grain_would_leave_and_state_is_unchanged():
    sim = new_sim(3, (0.0, 0.0, 0.0), (10.0, 10.0, 10.0), R)
    p = np.array([[9.9, 5.0, 5.0], [5.0, 5.0, 5.0], [2.0, 2.0, 2.0]], np.float32)
    v = np.array([[10.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], np.float32)
    sim.set_positions(p)
    sim.set_velocities(v)
    sim.step(1e-3)
    before = [sim.get_positions().copy(), sim.get_velocities().copy(), sim.get_angular_velocities().copy()]
    t0 = sim.time
    with pytest.raises(dem.StepError, match="outside the domain"):
        sim.step(0.1)
    after = [sim.get_positions(), sim.get_velocities(), sim.get_angular_velocities()]
    assert all(np.array_equal(a, b) for a, b in zip(before, after)) and sim.time == t0
    # the simulation is still usable: a smaller step is accepted
    sim.step(1e-3)
    assert sim.time == pytest.approx(t0 + 1e-3)


def test_step_error_for_a_step_that_overflows_and_state_is_unchanged():
    sim = new_sim(1, (0.0, 0.0, 0.0), (10.0, 10.0, 10.0), R)
    sim.set_positions(np.array([[5.0, 5.0, 5.0]], np.float32))
    sim.set_velocities(np.array([[3e38, 0.0, 0.0]], np.float32))  # finite, but x + v dt is not
    with pytest.raises(dem.StepError, match="non-finite"):
        sim.step(10.0)
    assert np.array_equal(sim.get_positions(), np.array([[5.0, 5.0, 5.0]], np.float32)) and sim.time == 0.0


def test_non_finite_input_is_a_value_error():
    sim = new_sim(1, (0.0, 0.0, 0.0), (10.0, 10.0, 10.0), R)
    sim.set_positions(np.array([[5.0, 5.0, 5.0]], np.float32))
    with pytest.raises(ValueError, match="non-finite"):
        sim.set_velocities(np.array([[np.nan, 0.0, 0.0]], np.float32))


# -- polydisperse radii ------------------------------------------------------------------------

def test_set_radii_changes_contact_distance_and_inertia():
    sim = new_sim(2, (-5.0,) * 3, (5.0,) * 3, R, gravity=(0.0, 0.0, 0.0))
    sim.set_positions(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], np.float32))
    radii = np.array([0.3, 0.9], np.float32)
    sim.set_radii(radii)
    assert sim.get_radii() == pytest.approx(radii, rel=1e-6)
    for _ in range(5):
        sim.step()
    x = sim.get_positions()
    assert np.linalg.norm(x[0] - x[1]) == pytest.approx(1.2, abs=1e-5)  # 0.3 + 0.9, not 2 * 0.5
    # inertia of a uniform solid sphere of the actual radius: I = 2/5 m r^2 (unit mass)
    assert sim.get_inv_inertia() == pytest.approx(1.0 / (0.4 * radii.astype(np.float64) ** 2), rel=1e-5)


def test_polydisperse_grains_rest_on_floor_at_their_own_radius():
    sim = new_sim(3, (-5.0, -1.0, -5.0), (5.0, 5.0, 5.0), R)
    b, root = floor_tree("box")
    add_wall(sim, b, root, False, 0.0, 0.5)
    radii = np.array([0.2, 0.5, 1.1], np.float32)
    sim.set_positions(np.array([[-3.0, 1.5, 0.0], [0.0, 1.5, 0.0], [3.0, 1.5, 0.0]], np.float32))
    sim.set_radii(radii)
    sim.run(800, 2e-3)
    assert sim.get_positions()[:, 1] == pytest.approx(radii, abs=1e-3 * float(radii.min()))


def test_global_scale_sets_radius():
    sim = dem.Simulation(1)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(0.4)
    sim.set_positions(np.zeros((1, 3), np.float32))
    assert sim.get_radii()[0] == pytest.approx(0.4)
    assert sim.get_inv_inertia()[0] == pytest.approx(1.0 / (0.4 * 0.4 * 0.4), rel=1e-5)


def test_wall_force_reports_what_grains_exert():
    """One grain of mass 2 resting on the floor pushes down with 2 g; the torque about a
    point beside it is r x F (the lever arm is the contact point)."""
    sim = new_sim(1, (-5.0, -1.0, -5.0), (5.0, 5.0, 5.0), R)
    b, root = floor_tree("half_space")
    wall = add_wall(sim, b, root, False, 0.0, 0.5)
    sim.set_positions(np.array([[1.0, R, 0.0]], np.float32))
    sim.set_inv_mass(np.array([0.5], np.float32))
    sim.run(50, 2e-3)
    f = sim.get_wall_force(wall)
    assert f == pytest.approx([0.0, -2 * G, 0.0], abs=1e-4)
    # contact point (1, 0, 0) about centre (-1, 0, 0): arm (2, 0, 0), torque = arm x F
    tq = sim.get_wall_torque(wall, (-1.0, 0.0, 0.0))
    assert tq == pytest.approx(np.cross([2.0, 0.0, 0.0], [0.0, -2 * G, 0.0]), abs=1e-3)
    assert math.isclose(tq[2], -4 * G, rel_tol=1e-4)
