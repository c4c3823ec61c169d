"""Materials: per-grain ids, a symmetric pair table, wall materials, per-material outputs.

Closed forms: Newton's head-on law with momentum (equal masses: each grain leaves with
-e times the approach speed, halved), the sliding-to-rolling time of a sphere on a floor
t = 2 v0 / (7 mu g), and the rolling-resistance deceleration of a rolling sphere
(5/7) mu_r g (torque mu_r r N about the contact, I = 2/5 m r^2). And one arithmetic: a
table whose pairs hold the uniform values computes the uniform simulation's bits.
"""

from __future__ import annotations

import numpy as np
import pytest

from dem_scenes import G, add_wall, floor_tree, new_sim, one_grain_on_floor, state_digest
from peclet import builders, dem
from peclet.dem import analysis

DT = 1e-3


def _stirred(table: bool, rolling: float) -> str:
    """A small stirred column, 300 steps; with `table`, grains of two materials and a wall
    of a third whose pairs all hold the uniform values."""
    sim = dem.Simulation(2000)
    sim.set_num_threads(1)
    sim.set_domain((-8, -2, -8), (8, 30, 8))
    sim.set_gravity(0.0, -G, 0.0)
    sim.set_sphere_shape(0.4)
    sim.set_material_params(0.2, 0.0, 0.5)
    sim.set_rolling_friction(rolling)
    w_col = builders.column(5.0, 25.0).add_to(sim, restitution=0.3, friction=0.4)
    w_imp = builders.pitched_blade_impeller(4, 4.0, 0.8, 0.3, 0.8, 45.0, 2.0, 0.6, 4.0).add_to(sim, 0.2, 0.5)
    builders.lattice_fill(sim, lo=(-5, 0.5, -5), hi=(5, 8, 5), jitter=0.02, seed=3)
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))     # unit masses meant (the digest reads wall loads)
    if table:
        for a, b in ((0, 0), (0, 1), (1, 1)):
            sim.set_pair_material(a, b, 0.2, 0.5, rolling)
        for a in (0, 1):
            sim.set_pair_material(a, 2, 0.3, 0.4, rolling)  # the column wall's own values
        ids = np.zeros(sim.num_particles, int)
        ids[::5] = 1
        sim.set_material_ids(ids)
        sim.set_wall_material_id(w_col, 2)
    for k in range(300):
        omega = 2.0 if k >= 150 else 0.0
        sim.set_wall_transform(w_imp, (0, 0, 0), builders.quat_about((0, 1, 0), omega * (k - 150) * DT * 2))
        sim.set_wall_velocity(w_imp, (0, 0, 0), (0, omega, 0), (0, 0, 0))
        sim.step(2e-3)
    assert sim.stats()["wall_contacts"] > 0 and sim.stats()["particle_contacts"] > 0
    return state_digest(sim)


@pytest.mark.parametrize("rolling", [0.0, 0.1])
def test_a_table_of_the_uniform_values_computes_the_uniform_bits(rolling):
    # the rows look every pair up per lane, grains of two materials and a wall of a third:
    # with the same numbers in every pair, the same state to the last bit
    assert _stirred(True, rolling) == _stirred(False, rolling)


def _head_on(sim, pairs, v=1.0, gap=0.05, r=0.5):
    """Grains in pairs far apart along x, each pair closing head-on at relative speed 2v;
    returns the relative separation speed of each pair after the impact over 2v."""
    x = []
    for k in range(len(pairs)):
        c = 20.0 * k
        x += [[c - r - gap / 2, 0.0, 0.0], [c + r + gap / 2, 0.0, 0.0]]
    sim.set_positions(np.array(x, np.float32))
    vel = np.zeros((2 * len(pairs), 3), np.float32)
    vel[0::2, 0], vel[1::2, 0] = v, -v
    sim.set_velocities(vel)
    sim.set_material_ids(np.array([m for pair in pairs for m in pair]))
    for _ in range(60):
        sim.step(DT)
    u = sim.get_velocities()[:, 0].astype(np.float64)
    return (u[1::2] - u[0::2]) / (2 * v)


def test_each_pair_of_materials_restitutes_with_its_own_e():
    sim = new_sim(10, (-5, -5, -5), (85, 5, 5), 0.5, gravity=(0.0, 0.0, 0.0))
    sim.set_material_params(0.9, 0.0, 0.0)          # seeds the pairs not given
    sim.set_pair_material(1, 1, 0.5, 0.0)
    sim.set_pair_material(1, 2, 0.2, 0.0)           # and (2, 1): the table is symmetric
    got = _head_on(sim, [(0, 0), (1, 1), (2, 1), (0, 2)])
    # (0, 2) was never given: it follows the global material, like (0, 0)
    np.testing.assert_allclose(got, [0.9, 0.5, 0.2, 0.9], atol=2e-3)


def test_sixty_four_materials_each_with_its_pairs():
    n = 64
    sim = new_sim(2 * n, (-5, -5, -5), (20 * n, 5, 5), 0.5, gravity=(0.0, 0.0, 0.0))
    e = lambda a, b: 0.1 + 0.8 * (a + b) / (2 * (n - 1))   # noqa: E731
    for a in range(n):
        sim.set_pair_material(a, a, e(a, a), 0.0)
        sim.set_pair_material(a, n - 1 - a, e(a, n - 1 - a), 0.0)
    pairs = [(a, n - 1 - a) if a % 2 else (a, a) for a in range(n)]
    got = _head_on(sim, pairs)
    np.testing.assert_allclose(got, [e(a, b) for a, b in pairs], atol=2e-3)


def _time_to_roll(sim, v0, r=0.5, steps=1500):
    sim.set_positions(np.array([[0.0, r, 0.0]], np.float32))
    sim.set_velocities(np.array([[v0, 0.0, 0.0]], np.float32))
    sim.set_angular_velocities(np.zeros((1, 3), np.float32))
    for i in range(steps):
        sim.step(DT)
        v, w = sim.get_velocities()[0], sim.get_angular_velocities()[0]
        if abs(v[0] + w[2] * r) < 1e-3 * v0:
            return (i + 1) * DT
    return None


def test_a_wall_of_a_material_takes_the_pair_friction_and_gives_it_back():
    sim, wall = one_grain_on_floor("half_space", radius=0.5, restitution=0.0, friction=0.1)
    sim.set_pair_material(1, 1, 0.0, 0.0)
    sim.set_pair_material(1, 2, 0.0, 0.6)
    v0 = 2.0
    sim.set_positions(np.array([[0.0, 0.5, 0.0]], np.float32))
    sim.set_material_ids([1])
    sim.set_wall_material_id(wall, 2)
    assert sim.get_wall_material_id(wall) == 2
    t = _time_to_roll(sim, v0)
    assert t == pytest.approx(2 * v0 / (7 * 0.6 * G), rel=0.03)
    sim.set_wall_material_id(wall, None)             # the wall's own friction again
    t = _time_to_roll(sim, v0)
    assert t == pytest.approx(2 * v0 / (7 * 0.1 * G), rel=0.03)


def test_rolling_friction_of_each_pair_decelerates_its_sphere():
    # two spheres rolling side by side on a floor of material 2: each decelerates at
    # (5/7) mu_r g with its own pair's mu_r
    sim = new_sim(4, (-60.0, -2.0, -5.0), (60.0, 20.0, 5.0), 0.5)
    b, root = floor_tree("half_space")
    wall = add_wall(sim, b, root, False, 0.0, 0.8)
    mu_r = {0: 0.02, 1: 0.05}
    for m, value in mu_r.items():
        sim.set_pair_material(m, 2, 0.0, 0.8, value)
    sim.set_pair_material(1, 1, 0.0, 0.0)
    sim.set_wall_material_id(wall, 2)
    sim.set_positions(np.array([[0.0, 0.5, -2.0], [0.0, 0.5, 2.0]], np.float32))
    sim.set_material_ids([0, 1])
    v0 = 1.0
    sim.set_velocities(np.array([[v0, 0, 0], [v0, 0, 0]], np.float32))
    sim.set_angular_velocities(np.array([[0, 0, -v0 / 0.5], [0, 0, -v0 / 0.5]], np.float32))
    sim.run(20, DT)
    v1 = sim.get_velocities()[:, 0].astype(np.float64)
    sim.run(500, DT)
    v2 = sim.get_velocities()[:, 0].astype(np.float64)
    decel = (v1 - v2) / (500 * DT)
    np.testing.assert_allclose(decel, [5 / 7 * mu_r[0] * G, 5 / 7 * mu_r[1] * G], rtol=0.03)


def test_material_ids_follow_the_grains_through_steps_additions_and_removals(tmp_path):
    sim = dem.Simulation(600)
    sim.set_domain((-6, -1, -6), (6, 30, 6))
    sim.set_gravity(0.0, -G, 0.0)
    sim.set_sphere_shape(0.4)
    sim.set_material_params(0.2, 0.0, 0.5)
    builders.column(5.0, 25.0).add_to(sim, 0.2, 0.5)
    builders.lattice_fill(sim, lo=(-3, 0.5, -3), hi=(3, 6, 3), jitter=0.05, seed=2)
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))     # unit masses meant
    for m in (1, 2):
        sim.set_pair_material(0, m, 0.2, 0.5)
    rng = np.random.default_rng(4)
    ids = rng.integers(0, 3, sim.num_particles)
    sim.set_material_ids(ids)
    sim.run(100, 2e-3)                                 # the storage order is spatial by now
    np.testing.assert_array_equal(sim.get_material_ids(), ids)
    new = sim.add_grains(np.array([[0.0, 15.0, 0.0], [1.0, 15.0, 0.0]]), material=[2, 1])
    ids = np.concatenate([ids, [2, 1]])
    np.testing.assert_array_equal(sim.get_material_ids(), ids)
    sim.run(20, 2e-3)
    sim.remove_grains([0, 5, int(new[0])])
    ids = np.delete(ids, [0, 5, int(new[0])])
    np.testing.assert_array_equal(sim.get_material_ids(), ids)
    sim.run(20, 2e-3)
    np.testing.assert_array_equal(sim.get_material_ids(), ids)
    # a checkpoint keeps ids, table and wall material, and a resumed run is bit-identical
    sim.set_wall_material_id(0, 1)
    sim.run(5, 2e-3)
    sim.save_checkpoint(tmp_path / "m.ckpt")
    got = dem.Simulation.load_checkpoint(tmp_path / "m.ckpt")
    np.testing.assert_array_equal(got.get_material_ids(), ids)
    assert got.get_wall_material_id(0) == 1
    assert got.get_pair_material(2, 0) == sim.get_pair_material(0, 2)
    np.testing.assert_array_equal(got.get_wall_force(0, material=2), sim.get_wall_force(0, material=2))
    sim.run(30, 2e-3)
    got.run(30, 2e-3)
    assert state_digest(got) == state_digest(sim)


def test_wall_loads_and_kinetic_energy_split_by_material():
    # a monolayer resting on the floor: each material's floor load is its grains' weight
    sim = new_sim(64, (-10, -2, -10), (10, 10, 10), 0.5)
    b, root = floor_tree("half_space")
    wall = add_wall(sim, b, root, False, 0.0, 0.5)
    g = np.arange(-3.0, 3.5, 1.2)
    p = np.array([[x, 0.5, z] for x in g for z in g], np.float32)
    sim.set_positions(p)
    n = len(p)
    ids = np.arange(n) % 3
    for m in (1, 2):
        sim.set_pair_material(0, m, 0.0, 0.5)
    sim.set_material_ids(ids)
    inv_mass = (1.0 / (1.0 + np.arange(n) % 4)).astype(np.float32)
    sim.set_inv_mass(inv_mass)
    masses = 1.0 / inv_mass.astype(np.float64)
    sim.run(200, DT)
    total = sim.get_wall_force(wall)
    for m in range(3):
        f = sim.get_wall_force(wall, material=m)
        assert f[1] == pytest.approx(-masses[ids == m].sum() * G, rel=1e-3)
    np.testing.assert_allclose(sum(sim.get_wall_force(wall, material=m) for m in range(3)), total, atol=1e-9)
    # kinetic energy per material, against the sum over the grains in numpy
    rng = np.random.default_rng(1)
    v = rng.normal(size=(n, 3)).astype(np.float32)
    sim.set_velocities(v)
    for m in range(3):
        sel = ids == m
        ke = 0.5 * float((masses[sel] * (v[sel].astype(np.float64) ** 2).sum(axis=1)).sum())
        assert analysis.kinetic_energy(sim, material=m).translational == pytest.approx(ke, rel=1e-12)
    by = analysis.kinetic_energy_by_material(sim)
    assert sorted(by) == [0, 1, 2]
    assert sum(k.total for k in by.values()) == pytest.approx(analysis.kinetic_energy(sim).total, rel=1e-12)


def test_lacey_index_of_two_material_species():
    # three materials; the index of species (1, 2) ignores material 0. Segregated halves
    # (1 below, 2 above) give M near 0, a random assignment M near 1.
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (6000, 3))
    ids = np.where(p[:, 1] < 0, 1, 2)
    ids[rng.random(6000) < 0.3] = 0
    r_edges, y_edges = np.linspace(0, 1.5, 4), np.linspace(-1, 1, 5)
    seg = analysis.LaceyBinning.of_materials(r_edges, y_edges, ids, (1, 2), min_per_bin=20)
    assert seg.index(p).M < 0.1
    mixed_ids = np.where(ids == 0, 0, rng.choice([1, 2], 6000))
    mix = analysis.LaceyBinning.of_materials(r_edges, y_edges, mixed_ids, (1, 2), min_per_bin=20)
    assert mix.index(p).M > 0.8
    # the same as the boolean tracer over the members alone
    members = (ids == 1) | (ids == 2)
    ref = analysis.LaceyBinning(r_edges, y_edges, (ids == 1)[members], min_per_bin=20)
    assert seg.index(p).M == ref.index(p[members]).M


# -- bad input ---------------------------------------------------------------------------

def _table_state(sim):
    return ([sim.get_pair_material(a, b) for a in range(3) for b in range(3) if sim.material_defined(a)
             and sim.material_defined(b)], sim.get_material_ids().tobytes(), sim.get_wall_material_id(0))


@pytest.mark.parametrize("call, error, match", [
    (lambda s: s.set_material_ids([0, 5, 1]), ValueError, "5 is not a defined material"),
    (lambda s: s.set_material_ids([0, 1]), ValueError, "shape"),
    (lambda s: s.set_material_ids([0, 1, 1, 0]), ValueError, "shape"),
    (lambda s: s.set_material_ids([0, -1, 1]), ValueError, "-1 is not a defined material"),
    (lambda s: s.set_material_ids([0, 300, 1]), ValueError, "300 is not a defined material"),
    (lambda s: s.set_material_ids([0.0, 1.0, 1.0]), TypeError, "integer"),
    (lambda s: s.set_pair_material(0, 1, 0.5, -0.1), ValueError, "friction must be >= 0"),
    (lambda s: s.set_pair_material(0, 1, 1.2, 0.1), ValueError, "restitution must be <= 1"),
    (lambda s: s.set_pair_material(0, 1, -0.1, 0.1), ValueError, "restitution must be >= 0"),
    (lambda s: s.set_pair_material(0, 1, 0.5, 0.1, rolling_friction=-1.0), ValueError, "rolling_friction"),
    (lambda s: s.set_pair_material(0, 256, 0.5, 0.1), ValueError, "b must be <= 255"),
    (lambda s: s.set_pair_material(0, 1, 0.5, 0.1, cohesion=-2.0), ValueError, "cohesion must be > 0"),
    (lambda s: s.set_pair_material(0, 1, 0.5, 0.1, cohesion="wet"), TypeError, "cohesion must be"),
    (lambda s: s.set_wall_material_id(0, 7), ValueError, "7 is not a defined material"),
    (lambda s: s.set_wall_material_id(3, 1), IndexError, "wall 3 does not exist"),
    (lambda s: s.get_wall_force(0, material=9), ValueError, "9 is not a defined material"),
    (lambda s: s.add_grains([[0.0, 5.0, 0.0]], material=4), ValueError, "4 is not a defined material"),
    (lambda s: s.get_pair_material(0, 6), ValueError, "6 is not a defined material"),
])
def test_bad_material_input_is_refused_and_changes_nothing(call, error, match):
    sim, wall = one_grain_on_floor()
    sim.set_positions(np.array([[0.0, 0.5, 0.0], [2.0, 0.5, 0.0], [4.0, 0.5, 0.0]], np.float32))
    sim.set_pair_material(0, 1, 0.4, 0.3)
    sim.set_material_ids([0, 1, 1])
    sim.set_wall_material_id(wall, 1)
    before = _table_state(sim), sim.num_particles
    with pytest.raises(error, match=match):
        call(sim)
    assert (_table_state(sim), sim.num_particles) == before


@pytest.mark.parametrize("make, match", [
    (lambda: dem.LiquidBridge(-0.07, 0.0, 0.01), "surface_tension must be > 0"),
    (lambda: dem.LiquidBridge(0.07, 95.0, 0.01), "below 90 degrees"),
    (lambda: dem.LiquidBridge(0.07, 0.0, 0.0), "volume must be > 0"),
    (lambda: dem.LiquidBridge(0.07, 0.0, 0.01, rupture_distance=float("nan")), "finite"),
    (lambda: dem.Adhesion(), "either pull_off_force or surface_energy"),
    (lambda: dem.Adhesion(1.0, surface_energy=0.1), "either pull_off_force or surface_energy"),
    (lambda: dem.Adhesion(surface_energy=0.1, model="Hertz"), "'JKR' or 'DMT'"),
    (lambda: dem.Adhesion(-1.0), "pull_off_force must be > 0"),
])
def test_bad_cohesion_is_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _wet_table_gas(threads):
    """A periodic box of two materials with bridges between them and a thermostat."""
    rng = np.random.default_rng(8)
    n_side, spacing = 7, 1.3
    ext = n_side * spacing
    sim = dem.Simulation(n_side ** 3)
    sim.set_num_threads(threads)
    sim.set_domain((0, 0, 0), (ext, ext, ext))
    sim.enable_periodicity(True, True, True)
    sim.set_sphere_shape(0.5)
    sim.set_pair_material(0, 0, 0.5, 0.3, 0.05, cohesion=dem.LiquidBridge(0.5, 10.0, 0.005))
    sim.set_pair_material(0, 1, 0.7, 0.2, cohesion=dem.Adhesion(0.3))
    sim.set_pair_material(1, 1, 0.9, 0.1)
    g = (np.arange(n_side) + 0.5) * spacing
    p = np.column_stack([a.ravel() for a in np.meshgrid(g, g, g, indexing="ij")])
    sim.set_positions((p + rng.uniform(-0.1, 0.1, p.shape)).astype(np.float32))
    sim.set_velocities(rng.normal(0.0, 0.5, p.shape).astype(np.float32))
    sim.set_material_ids(rng.integers(0, 2, len(p)))
    sim.set_thermostat(0.2, 0.5)
    return sim


def test_materials_cohesion_and_the_thermostat_give_the_same_bits_at_every_thread_count(tmp_path):
    digests = []
    for threads in (1, 2):
        sim = _wet_table_gas(threads)
        sim.run(150, 2e-3)
        assert sim.get_contacts().bonded.sum() > 20
        digests.append(state_digest(sim))
    assert digests[0] == digests[1]
    # and a checkpoint carries the bonds and the thermostat: the resumed run is the same run
    sim = _wet_table_gas(1)
    sim.run(100, 2e-3)
    sim.save_checkpoint(tmp_path / "wet.ckpt")
    got = dem.Simulation.load_checkpoint(tmp_path / "wet.ckpt")
    assert got.get_thermostat() == sim.get_thermostat()
    assert got.get_pair_material(0, 0) == sim.get_pair_material(0, 0)
    sim.run(50, 2e-3)
    got.run(50, 2e-3)
    assert state_digest(got) == digests[0] == state_digest(sim)
    # the resumed run is not the same by accident: forgetting the bonds and warm starts
    # at the checkpoint (set_positions does) parts it
    forgetful = dem.Simulation.load_checkpoint(tmp_path / "wet.ckpt")
    forgetful.set_positions(forgetful.get_positions())
    forgetful.run(50, 2e-3)
    assert state_digest(forgetful) != digests[0]
