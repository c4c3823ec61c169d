"""The solver stores grains in spatial order; users must only ever see their own numbering.

User order is chosen against the grid (grain 0 on top, the last grain at the bottom, x
reversed), so the storage order the solver sorts into every step is a non-trivial
permutation, and grains move between cells while the test runs. Every per-grain value a
user set must come back at the user's index: exact attributes, and kinematic grains
(inverse mass 0) whose positions follow x + v dt in float32, step by step.
"""

import numpy as np

from peclet import dem

DT = 2e-3


def _scene(n_side=6):
    rng = np.random.default_rng(5)
    g = np.arange(n_side, dtype=np.float32)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()]).astype(np.float32) * 1.1 + 1.0
    pts = pts[np.lexsort((-pts[:, 0], -pts[:, 1], -pts[:, 2]))]     # against the cell order
    n = len(pts)
    sim = dem.Simulation(n)
    sim.set_domain((-5, -5, -5), (15, 15, 15))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(0.5)
    sim.set_material_params(0.5, 0.0, 0.3)
    sim.set_positions(pts)
    v = rng.normal(0.0, 1.0, (n, 3)).astype(np.float32)
    sim.set_velocities(v)
    scales = (0.8 + 0.2 * rng.random(n)).astype(np.float32)
    sim.set_scales(scales)
    inv_mass = (0.5 + rng.random(n)).astype(np.float32)
    kinematic = np.arange(0, n, 37)
    inv_mass[kinematic] = 0.0
    sim.set_inv_mass(inv_mass)
    return sim, pts, v, scales, inv_mass, kinematic


def test_attributes_and_kinematic_grains_stay_at_their_user_index():
    sim, pts, v, scales, inv_mass, kinematic = _scene()
    x_kin = pts[kinematic].copy()
    v_kin = v[kinematic].copy()
    start = sim.get_positions()
    for _ in range(150):
        sim.step(DT)
        x_kin = x_kin + np.float32(DT) * v_kin
    assert np.abs(sim.get_positions() - start).max() > 0.3, "grains must have moved"
    assert sim.get_scales().tobytes() == scales.tobytes()
    assert sim.get_inv_mass().tobytes() == inv_mass.tobytes()
    np.testing.assert_array_equal(sim.get_positions()[kinematic], x_kin)
    np.testing.assert_array_equal(sim.get_velocities()[kinematic], v_kin)


def test_setters_after_stepping_reach_the_users_grain():
    sim, *_ = _scene()
    for _ in range(20):
        sim.step(DT)
    n = sim.num_particles
    v = sim.get_velocities()
    v[7] = (3.0, 4.0, 5.0)
    sim.set_velocities(v)
    assert tuple(sim.get_velocities()[7]) == (3.0, 4.0, 5.0)
    inv_mass = sim.get_inv_mass()
    inv_mass[n - 1] = 0.0
    sim.set_inv_mass(inv_mass)
    x = sim.get_positions()[n - 1].copy()
    vv = sim.get_velocities()[n - 1].copy()
    sim.step(DT)
    np.testing.assert_array_equal(sim.get_positions()[n - 1], x + np.float32(DT) * vv)
