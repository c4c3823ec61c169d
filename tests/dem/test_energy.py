"""No free energy: a closed box of colliding grains never gains kinetic energy.

Without gravity and with motionless walls nothing does work on the grains, so the total
kinetic energy (translational plus rotational with the inertia get_inv_inertia reports:
peclet.dem.analysis.kinetic_energy) may only fall from one step to the next: every
contact impulse is dissipative or, at e = 1 without friction, conservative. The only
allowance is float32 rounding of the state, relative 1e-5 per step.
"""

from __future__ import annotations

import numpy as np
import pytest

from dem_scenes import add_wall, new_sim
from peclet.core import geom
from peclet.dem.analysis import kinetic_energy

R = 0.5
HALF = 5.0  # the box's inner half extent
ROUNDING = 1e-5


def closed_box(e, mu, n=500, seed=1):
    sim = new_sim(n, (-HALF - 1,) * 3, (HALF + 1,) * 3, R, gravity=(0.0, 0.0, 0.0))
    b = geom.SceneBuilder()
    root = b.add_leaf("box", [HALF, HALF, HALF])
    wall = add_wall(sim, b, root, True, e, mu)  # inverted: a container
    sim.set_material_params(e, 0.0, mu)
    g = np.arange(-HALF + 0.6, HALF - 0.6 + 1e-6, 1.1)
    gx, gy, gz = np.meshgrid(g, g, g, indexing="ij")
    p = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])[:n]
    rng = np.random.default_rng(seed)
    sim.set_positions(np.ascontiguousarray(p, np.float32))
    sim.set_velocities(np.ascontiguousarray(rng.normal(0.0, 2.0, p.shape), np.float32))
    sim.set_angular_velocities(np.ascontiguousarray(rng.normal(0.0, 2.0, p.shape), np.float32))
    return sim, wall


# Frictional simultaneous impacts at e = 1 still gain energy: with friction re-projected
# inside the restitution sweeps (which fixed the frictionless and the box cases), the
# 60-degree cluster at mu = 0.3 gains +0.69 % in one step (it was +12 % with a single
# restitution sweep). Coupled Coulomb rows are not energy-consistent under Newton's law
# in general; see ISSUES.md.
_FRICTIONAL_CLUSTER = pytest.mark.xfail(
    strict=True,
    reason="coupled frictional impacts at e = 1: +0.69 % kinetic energy in one step")

SEEDS = range(6)


@pytest.mark.parametrize("e,mu", [
    (0.5, 0.3),
    (1.0, 0.3),
    (0.5, 0.0),
    (1.0, 0.0),
])
def test_closed_box_never_gains_kinetic_energy(e, mu):
    """~500 grains with random velocities and spins in an inverted box, 500 steps, for
    several seeds (a gain needs a particular multi-grain impact, so one seed may miss it)."""
    failures = []
    for seed in SEEDS:
        sim, wall = closed_box(e, mu, seed=seed)
        ke = [kinetic_energy(sim).total]
        for _ in range(500):
            sim.step(2e-3)
            ke.append(kinetic_energy(sim).total)
        ke = np.array(ke)
        gain = np.diff(ke) / ke[:-1]
        worst = int(np.argmax(gain))
        n_bad = int((gain > ROUNDING).sum())
        if n_bad:
            failures.append(f"seed {seed}: KE rose in {n_bad} of 500 steps, worst step {worst} "
                            f"by {gain[worst]:.3e}")
        assert np.asarray(sim.wall_sdf_at(wall, sim.get_positions())).min() > 0.0, "a grain left the box"
    assert not failures, f"allowed relative gain per step {ROUNDING:.0e}; " + "; ".join(failures)


def _impact_cluster(angle_deg):
    """Grain 1 at rest at the origin, struck at once by grain 0 along x and grain 2 along
    a direction `angle_deg` away; at 60 degrees grains 0 and 2 also touch each other."""
    a = np.radians(angle_deg)
    u0, u2 = np.array([1.0, 0.0, 0.0]), np.array([np.cos(a), np.sin(a), 0.0])
    p = np.array([u0 * (2 * R + 0.003), [0.0, 0.0, 0.0], u2 * (2 * R + 0.006)])
    v = np.array([-5.0 * u0, [0.0, 0.0, 0.0], -4.5 * u2])
    return p, v


@pytest.mark.parametrize("angle,e,mu", [
    (60, 1.0, 0.0),
    pytest.param(60, 1.0, 0.3, marks=_FRICTIONAL_CLUSTER),
    (60, 0.8, 0.0),
    (60, 0.8, 0.3),
    (80, 1.0, 0.0),
    (80, 1.0, 0.3),
    (80, 0.8, 0.0),
    (90, 1.0, 0.0),
    (120, 1.0, 0.0),
])
def test_simultaneous_impacts_never_gain_energy(angle, e, mu):
    """Newton's law on simultaneous contacts is energy-consistent when it is solved as
    one problem (every active row ends at v_n = -e v_n0, so the energy change
    1/2 sum lambda_i (v_n0,i + v_n,i) is <= 0 for e <= 1). One step of the solver over
    this cluster must therefore not raise the kinetic energy."""
    p, v = _impact_cluster(angle)
    sim = new_sim(3, (-10.0,) * 3, (10.0,) * 3, R, gravity=(0.0, 0.0, 0.0))
    sim.set_material_params(e, 0.0, mu)
    sim.set_positions(p.astype(np.float32))
    sim.set_velocities(v.astype(np.float32))
    k0 = kinetic_energy(sim).total
    sim.step(2e-3)
    k1 = kinetic_energy(sim).total
    assert k1 <= k0 * (1 + ROUNDING), f"KE {k0:.6f} -> {k1:.6f} ({(k1 - k0) / k0:+.3e}) in one step"


def test_closed_box_cools_with_inelastic_contacts():
    """Sanity of the measurement: e = 0.5 with friction removes most of the energy."""
    sim, _ = closed_box(0.5, 0.3)
    k0 = kinetic_energy(sim).total
    sim.run(500, 2e-3)
    assert kinetic_energy(sim).total < 0.3 * k0


@pytest.mark.parametrize("offset", [0.0, 0.3, 0.6, 0.9])
def test_isolated_elastic_frictionless_binary_collision_conserves_energy(offset):
    """e = 1, mu = 0, equal masses: head-on and glancing collisions (impact parameter b =
    `offset` diameters) keep KE and momentum and exchange the relative velocity's
    component along the line of centres at contact, n = (sqrt(D^2 - b^2), b) / D."""
    sim = new_sim(2, (-10.0,) * 3, (10.0,) * 3, R, gravity=(0.0, 0.0, 0.0))
    sim.set_material_params(1.0, 0.0, 0.0)
    b, d = offset * 2 * R, 2 * R
    v1, v2 = np.array([3.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    sim.set_positions(np.array([[-1.5, 0.0, 0.0], [1.5, b, 0.0]], np.float32))
    sim.set_velocities(np.array([v1, v2], np.float32))
    k0 = kinetic_energy(sim).total
    for _ in range(1500):
        sim.step(1e-3)
        assert kinetic_energy(sim).total <= k0 * (1 + ROUNDING)
    assert kinetic_energy(sim).total == pytest.approx(k0, rel=1e-4)
    n = np.array([np.sqrt(d * d - b * b), b, 0.0]) / d
    dv = np.dot(v1 - v2, n) * n
    v = sim.get_velocities().astype(np.float64)
    assert v[0] == pytest.approx(v1 - dv, abs=0.03) and v[1] == pytest.approx(v2 + dv, abs=0.03), \
        f"velocities after the collision {v.tolist()}, closed form {[(v1 - dv).tolist(), (v2 + dv).tolist()]}"
    assert v.sum(axis=0) == pytest.approx(v1 + v2, abs=1e-5)


@pytest.mark.parametrize("e", [0.5, 1.0])
def test_isolated_binary_collision_with_friction_never_gains_energy(e):
    """A glancing collision of spinning grains with friction: KE may only fall."""
    sim = new_sim(2, (-10.0,) * 3, (10.0,) * 3, R, gravity=(0.0, 0.0, 0.0))
    sim.set_material_params(e, 0.0, 0.5)
    sim.set_positions(np.array([[-1.5, 0.0, 0.0], [1.5, 0.45, 0.2]], np.float32))
    sim.set_velocities(np.array([[3.0, 0.5, 0.0], [-1.0, 0.0, 0.3]], np.float32))
    sim.set_angular_velocities(np.array([[0.0, 4.0, 7.0], [-5.0, 0.0, 2.0]], np.float32))
    ke = [kinetic_energy(sim).total]
    for _ in range(1500):
        sim.step(1e-3)
        ke.append(kinetic_energy(sim).total)
    gain = np.diff(ke) / np.array(ke[:-1])
    assert gain.max() < ROUNDING, f"largest step gain {gain.max():.3e}"
    assert ke[-1] < ke[0] * (1 - 1e-3), "friction and restitution removed no energy: no collision?"
