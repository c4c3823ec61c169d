"""Cohesion: a pendular bridge's force against Willett's closed form, its rupture and
history, dry adhesion's pull-off force, and the energy a bond may give back.

Independent values, written here:
* Willett, Darton, Hill & Seville, Langmuir 16 (2000) 9396, the closed form for a
  pendular bridge of volume V between spheres of radii R1, R2 (harmonic mean R; a plane:
  R = 2 R1): F = 2 pi R gamma cos(theta) / (1 + 2.1 S + 10 S^2), S = (s / 2) sqrt(R / V);
  rupture at s_c = (1 + theta / 2) V^(1/3) (Lian, Thornton & Adams 1993);
* JKR's and DMT's pull-off forces 1.5 pi W R* and 2 pi W R*, R* = R1 R2 / (R1 + R2);
* the work a bridge does between contact and rupture, W = int_0^s_c F ds (scipy's quad),
  which bounds what the attraction may give back.

The force is read where a user reads it: get_contacts' force_normal (negative: a pull).
"Held at a separation" is a grain of huge mass (inverse mass 1e-6) moving at a constant
speed: the bridge cannot change its speed measurably, so each step's pull is the law's
force at that step's starting gap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from dem_scenes import add_wall, floor_tree, new_sim
from peclet import dem
from peclet.core import geom

GAMMA, THETA_DEG, VOLUME = 0.07, 20.0, 0.01


def willett(s, r1, r2=None, gamma=GAMMA, theta_deg=THETA_DEG, volume=VOLUME):
    r = 2.0 * r1 if r2 is None else 2.0 * r1 * r2 / (r1 + r2)
    big_s = 0.5 * np.maximum(s, 0.0) * np.sqrt(r / volume)
    return 2 * math.pi * r * gamma * math.cos(math.radians(theta_deg)) / (1 + 2.1 * big_s + 10.0 * big_s ** 2)


S_C = (1 + 0.5 * math.radians(THETA_DEG)) * VOLUME ** (1 / 3)


def _bridged(r1, r2, dt=0.01):
    """Grain 0 (heavy, free) and grain 1 (r2; None: a floor wall instead) touching along x."""
    sim = dem.Simulation(4)
    sim.set_num_threads(1)
    sim.set_domain((-20, -20, -20), (20, 20, 20))
    sim.set_sphere_shape(1.0)
    sim.set_pair_material(0, 0, 0.0, 0.0, cohesion=dem.LiquidBridge(GAMMA, THETA_DEG, VOLUME))
    if r2 is None:
        b, root = floor_tree("half_space")
        wall = add_wall(sim, b, root, False, 0.0, 0.0)
        sim.set_wall_material_id(wall, 0)
        sim.set_positions(np.array([[0.0, r1, 0.0]], np.float32))
        sim.set_radii(np.array([r1], np.float32))
        sim.set_inv_mass(np.array([1e-6], np.float32))
    else:
        sim.set_positions(np.array([[0.0, 0.0, 0.0], [r1 + r2, 0.0, 0.0]], np.float32))
        sim.set_radii(np.array([r1, r2], np.float32))
        sim.set_inv_mass(np.array([1e-6, 0.0], np.float32))  # grain 1 kinematic: driven
    return sim


def _pull_apart(sim, speed, steps, dt=0.01):
    """Moves the pair apart at `speed` (the kinematic grain, or the heavy grain off the
    floor); returns per step the starting gap, the normal force and the bond."""
    pair = sim.num_particles == 2
    r = sim.get_radii().astype(np.float64)
    v = np.zeros((sim.num_particles, 3), np.float32)
    if pair:
        v[1, 0] = speed
    else:
        v[0, 1] = speed
    sim.set_velocities(v)
    out = []
    for _ in range(steps):
        x = sim.get_positions().astype(np.float64)
        gap = np.linalg.norm(x[1] - x[0]) - r.sum() if pair else x[0, 1] - r[0]
        sim.step(dt)
        c = sim.get_contacts()
        out.append((gap, float(c.force_normal[0]) if len(c.i) else 0.0, bool(c.bonded.any())))
    return np.array(out)


@pytest.mark.parametrize("r1, r2", [(1.0, 1.0), (1.0, 2.0), (1.5, None)])
def test_bridge_force_follows_willett_until_rupture(r1, r2):
    sim = _bridged(r1, r2)
    steps = int(1.2 * S_C / (0.02 * 0.01))
    out = _pull_apart(sim, 0.02, steps)
    gap, force, bonded = out[:, 0], out[:, 1], out[:, 2].astype(bool)
    held = gap <= S_C
    assert held.sum() > 100 and (~held).sum() > 100
    expect = willett(gap[held], r1, r2)
    np.testing.assert_allclose(-force[held], expect, rtol=2e-4)
    assert bonded[held].all()
    # beyond s_c: ruptured, no force, no bond
    assert (force[~held] == 0.0).all() and not bonded[~held].any()
    # the pull at contact against the textbook limits: 2 pi R gamma cos(theta) for equal
    # spheres, 4 pi R gamma cos(theta) against a plane
    if r2 == r1 or r2 is None:
        k = 2.0 if r2 is None else 1.0
        assert -force[0] == pytest.approx(2 * k * math.pi * r1 * GAMMA * math.cos(math.radians(THETA_DEG)), rel=1e-5)


def test_a_bridge_to_a_moving_wall_follows_willett_until_rupture():
    # the floor moves away from a heavy grain: a moving wall's contacts reach by the
    # grain's speed relative to it, and a bond must still be found out to its rupture
    r1, speed, dt = 1.5, 0.02, 0.01
    sim = _bridged(r1, None)
    wall = sim.num_walls - 1
    out = []
    for k in range(int(1.2 * S_C / (speed * dt))):
        floor_y = -speed * k * dt
        sim.set_wall_transform(wall, (0.0, floor_y, 0.0), (0.0, 0.0, 0.0, 1.0))
        sim.set_wall_velocity(wall, (0.0, -speed, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        gap = float(sim.get_positions()[0, 1]) - r1 - floor_y
        sim.step(dt)
        c = sim.get_contacts()
        out.append((gap, float(c.force_normal[0]) if len(c.i) else 0.0))
    gap, force = np.array(out).T
    held = gap <= S_C
    assert held.sum() > 100 and (~held).sum() > 100
    np.testing.assert_allclose(-force[held], willett(gap[held], r1), rtol=2e-4)
    assert (force[~held] == 0.0).all()


def test_a_ruptured_bridge_forms_again_only_at_contact():
    sim = _bridged(1.0, 1.0)
    _pull_apart(sim, 0.05, int(1.3 * S_C / (0.05 * 0.01)))
    # back toward each other, stopping at half the rupture distance: no bridge
    back = _pull_apart(sim, -0.05, int(0.8 * S_C / (0.05 * 0.01)))
    assert back[-1, 0] < 0.6 * S_C
    assert (back[:, 1] == 0.0).all() and not back[:, 2].any()
    # on to contact: the bridge forms, and pulls at the next separation
    touch = _pull_apart(sim, -0.05, 400)
    assert touch[:, 2].any()
    again = _pull_apart(sim, 0.02, 50)
    assert again[:, 2].all()
    np.testing.assert_allclose(-again[:, 1], willett(again[:, 0], 1.0, 1.0), rtol=2e-4)


@pytest.mark.parametrize("model, factor", [("JKR", 1.5), ("DMT", 2.0)])
@pytest.mark.parametrize("against", ["wall", "grain"])
def test_adhesion_holds_below_its_pull_off_force_and_lets_go_above(model, factor, against):
    # a grain hanging from a ceiling (or from a fixed grain above it) under gravity m g: it
    # stays while m g < the pull-off force factor pi W R*, and falls once m g exceeds it
    r, w = 0.5, 0.2
    r_star = r if against == "wall" else r * r / (2 * r)
    pull_off = factor * math.pi * w * r_star
    for ratio, stays in ((0.95, True), (1.05, False)):
        sim = new_sim(4, (-10, -10, -10), (10, 10, 10), r, gravity=(0.0, -ratio * pull_off, 0.0))
        sim.set_pair_material(0, 0, 0.0, 0.3, cohesion=dem.Adhesion(surface_energy=w, model=model))
        if against == "wall":
            b = geom.SceneBuilder()
            ceiling = b.add_leaf("half_space", [0.0, -1.0, 0.0, -2.0])   # grains live below y = 2
            sim.set_wall_material_id(add_wall(sim, b, ceiling, False, 0.0, 0.3), 0)
            sim.set_positions(np.array([[0.0, 2.0 - r, 0.0]], np.float32))
        else:
            sim.set_positions(np.array([[0.0, 2.0 + r, 0.0], [0.0, 2.0 - r, 0.0]], np.float32))
            sim.set_inv_mass(np.array([0.0, 1.0], np.float32))
        sim.run(2000, 1e-3)
        y = sim.get_positions()[-1, 1]
        assert (abs(y - (2.0 - r)) < 1e-3) == stays, (model, against, ratio, y)


def _bridge_work(r1, r2):
    return quad(lambda s: willett(s, r1, r2), 0.0, S_C)[0]


def _bridge_potential(s, r1, r2):
    """V(s) = -int_s^s_c F: the energy a bonded pair at gap s gets back by closing (< 0)."""
    return -quad(lambda x: willett(x, r1, r2), max(s, 0.0), S_C)[0] if s < S_C else 0.0


@pytest.mark.parametrize("escape", [True, False])
def test_a_bridge_gives_back_no_more_than_its_potential(escape):
    # two free unit grains bonded at contact, parted at relative speed u: with
    # mu u^2 / 2 above the bridge's work W they escape with mu u^2 / 2 - W at most, below
    # it they stay bound, and KE + V never rises above where it started
    r = 1.0
    work = _bridge_work(r, r)
    mu = 0.5                                       # reduced mass of two unit grains
    u = math.sqrt(2 * work / mu) * (1.3 if escape else 0.8)
    sim = dem.Simulation(2)
    sim.set_num_threads(1)
    sim.set_domain((-50, -50, -50), (50, 50, 50))
    sim.set_sphere_shape(r)
    sim.set_pair_material(0, 0, 0.0, 0.0, cohesion=dem.LiquidBridge(GAMMA, THETA_DEG, VOLUME))
    sim.set_positions(np.array([[0.0, 0.0, 0.0], [2 * r, 0.0, 0.0]], np.float32))
    sim.step(1e-3)                                 # the bond forms at contact
    assert sim.get_contacts().bonded.all()
    sim.set_velocities(np.array([[-0.5 * u, 0, 0], [0.5 * u, 0, 0]], np.float32))
    dt = 1e-3
    e0 = 0.5 * mu * u * u + _bridge_potential(0.0, r, r)
    energies = []
    for _ in range(6000):
        sim.step(dt)
        x, v = sim.get_positions().astype(np.float64), sim.get_velocities().astype(np.float64)
        s = np.linalg.norm(x[1] - x[0]) - 2 * r
        ke = 0.5 * float((v ** 2).sum())
        bonded = bool(sim.get_contacts().bonded.any()) if len(sim.get_contacts().i) else False
        energies.append(ke + (_bridge_potential(s, r, r) if bonded else 0.0))
    energies = np.array(energies)
    assert energies.max() <= e0 + 1e-6 * work
    if escape:
        ke_final = energies[-1]
        assert ke_final <= 0.5 * mu * u * u - work + 1e-6 * work
        assert ke_final == pytest.approx(0.5 * mu * u * u - work, rel=0.02)   # and not much less: the law's work
    else:
        assert s < S_C                             # still bound


@pytest.mark.slow   # 600 steps of a 216-grain gas
def test_a_cohesive_gas_never_gains_energy():
    # a periodic box of grains with bridges, colliding at e = 0.5: kinetic energy plus the
    # potential of the bridges held never rises (the bonds and gaps read back each step)
    rng = np.random.default_rng(3)
    n_side, spacing, r = 6, 1.3, 0.5
    ext = n_side * spacing
    sim = dem.Simulation(n_side ** 3)
    sim.set_num_threads(1)
    sim.set_domain((0, 0, 0), (ext, ext, ext))
    sim.enable_periodicity(True, True, True)
    sim.set_sphere_shape(r)
    gamma, volume = 0.5, 0.005
    bridge = dem.LiquidBridge(gamma, 0.0, volume)
    sim.set_pair_material(0, 0, 0.5, 0.0, cohesion=bridge)
    g = (np.arange(n_side) + 0.5) * spacing
    p = np.column_stack([a.ravel() for a in np.meshgrid(g, g, g, indexing="ij")])
    sim.set_positions((p + rng.uniform(-0.1, 0.1, p.shape)).astype(np.float32))
    sim.set_velocities(rng.normal(0.0, 0.5, p.shape).astype(np.float32))
    s_c = bridge.rupture_distance

    def potential(s):
        return -quad(lambda x: willett(x, r, r, gamma, 0.0, volume), max(s, 0.0), s_c)[0] if s < s_c else 0.0

    def energy():
        v = sim.get_velocities().astype(np.float64)
        w = sim.get_angular_velocities().astype(np.float64)
        e = 0.5 * float((v ** 2).sum()) + 0.5 * 0.4 * r * r * float((w ** 2).sum())
        c = sim.get_contacts()
        x = sim.get_positions().astype(np.float64)
        for i, j in zip(c.i[c.bonded], c.j[c.bonded]):
            d = x[i] - x[j]
            d -= ext * np.round(d / ext)
            e += potential(np.linalg.norm(d) - 2 * r)
        return e, int(c.bonded.sum())

    sim.step(2e-3)
    e_prev, _ = energy()
    worst, bonds = -np.inf, 0
    for _ in range(600):
        sim.step(2e-3)
        e, nb = energy()
        worst = max(worst, e - e_prev)
        bonds = max(bonds, nb)
        e_prev = e
    assert bonds >= 50, "too few bridges formed for the test to mean anything"
    assert worst <= 1e-6 * abs(e_prev) + 1e-9, (worst, e_prev)
