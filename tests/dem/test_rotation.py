"""Free rotation of shaped grains: the gyroscopic term of a full inertia tensor.

A free rigid body conserves its angular momentum (vector) and its kinetic energy; spun
about its intermediate principal axis it flips over and back periodically (the
Dzhanibekov effect), with a period fixed by those two invariants. The reference is
Euler's equations integrated by scipy at high accuracy.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from peclet import dem
from peclet.core import geom

HALF = (0.1, 0.2, 0.3)  # box half extents: moments about x > y > z, y intermediate
MOMENTS = np.array([(HALF[1] ** 2 + HALF[2] ** 2) / 3, (HALF[0] ** 2 + HALF[2] ** 2) / 3,
                    (HALF[0] ** 2 + HALF[1] ** 2) / 3])  # per unit mass
DT, STEPS = 1e-3, 10_000
# rad/s in the body frame: about y, a little off. The flip period grows as the log of the
# distance to the separatrix, which is second order in the off-axis spin: at 0.05 rad/s an
# energy error of 1e-6 (float32 state) would shift the later flips by 1 % of a period,
# at 0.3 rad/s by far less, so the flips test the integrator, not the rounding.
W0 = np.array([0.3, 10.0, 0.3])


def _box_sim(n=1, threads=1):
    sim = dem.Simulation(n)
    sim.set_num_threads(threads)
    sim.set_gravity(0.0, 0.0, 0.0)
    sim.set_positions(np.column_stack([np.arange(n) * 3.0, np.zeros(n), np.zeros(n)]))
    b = geom.SceneBuilder()
    root = b.add_leaf("box", list(HALF))
    ints, reals = b.encode()[:2]
    # the closed-form moments, so that the test measures the integrator, not the quadrature
    # (whose 1e-4 error on the moments moves the flips, tests/dem/test_shapes.py checks it)
    shape = sim.add_grain_shape(ints, reals, root, inv_inertia=1.0 / MOMENTS)
    sim.set_grain_shapes(np.full(n, shape))
    return sim, shape


def _body_rates(sim):
    """The body-frame angular velocity of each grain (the box is drawn along its principal axes)."""
    rot = Rotation.from_quat(sim.get_orientations().astype(np.float64))
    return rot.inv().apply(sim.get_angular_velocities().astype(np.float64))


def _world_momentum(sim, m=1.0):
    rot = Rotation.from_quat(sim.get_orientations().astype(np.float64))
    return rot.apply(m * MOMENTS * _body_rates(sim))


def _euler(t_end, w0):
    def rhs(_, w):
        i1, i2, i3 = MOMENTS
        return [(i2 - i3) / i1 * w[1] * w[2], (i3 - i1) / i2 * w[2] * w[0], (i1 - i2) / i3 * w[0] * w[1]]
    t = np.arange(0, STEPS + 1) * DT
    return solve_ivp(rhs, (0, t_end), w0, t_eval=t[t <= t_end], rtol=1e-11, atol=1e-12, method="DOP853")


def _crossings(t, y):
    """Times where y changes sign (linear interpolation)."""
    k = np.flatnonzero(np.sign(y[1:]) != np.sign(y[:-1]))
    return t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])


@pytest.mark.slow
def test_a_free_box_flips_about_its_intermediate_axis_and_keeps_its_invariants():
    sim, _ = _box_sim()
    sim.set_angular_velocities([W0])  # the grain starts at the identity: body = world
    l0 = _world_momentum(sim)[0]
    e0 = 0.5 * np.sum(MOMENTS * W0 ** 2)
    wy, l_err, e_err = [W0[1]], [], []
    for _ in range(STEPS // 10):
        sim.run(10, DT)
        wb = _body_rates(sim)[0]
        wy.append(wb[1])
        l_err.append(np.linalg.norm(_world_momentum(sim)[0] - l0) / np.linalg.norm(l0))
        e_err.append(abs(0.5 * np.sum(MOMENTS * wb ** 2) / e0 - 1))
    t = np.arange(len(wy)) * 10 * DT
    ref = _euler(STEPS * DT, W0)
    flips_ref = _crossings(ref.t, ref.y[1])
    flips = _crossings(t, np.asarray(wy))
    assert len(flips_ref) >= 3, "the scene flips too rarely to test the period"
    assert len(flips) == len(flips_ref)
    period = np.diff(flips_ref).mean()
    np.testing.assert_allclose(flips, flips_ref, atol=0.01 * period)
    assert max(l_err) < 1e-5, f"angular momentum drifted by {max(l_err):.2e}"
    assert max(e_err) < 1e-4, f"kinetic energy drifted by {max(e_err):.2e}"


def test_a_sphere_shaped_shape_keeps_a_constant_spin():
    # equal moments: no gyroscopic term, the spin is constant and the body turns at |w|
    sim = dem.Simulation(1)
    sim.set_gravity(0.0, 0.0, 0.0)
    sim.set_positions([[0.0, 0.0, 0.0]])
    b = geom.SceneBuilder()
    root = b.add_leaf("box", [0.3, 0.3, 0.3])
    ints, reals = b.encode()[:2]
    sim.set_grain_shapes([sim.add_grain_shape(ints, reals, root)])
    w = np.array([[1.0, 2.0, -0.5]], np.float32)
    sim.set_angular_velocities(w)
    sim.run(500, 2e-3)
    np.testing.assert_allclose(sim.get_angular_velocities(), w, rtol=1e-5)
    angle = np.linalg.norm(w) * 500 * 2e-3
    got = Rotation.from_quat(sim.get_orientations()[0].astype(np.float64))
    want = Rotation.from_rotvec(angle * w[0] / np.linalg.norm(w))
    assert (got * want.inv()).magnitude() < 1e-4


def test_a_kinematic_shaped_grain_keeps_its_spin():
    sim, _ = _box_sim()
    sim.set_inv_mass([0.0])
    sim.set_angular_velocities([W0])
    sim.run(100, DT)
    np.testing.assert_allclose(sim.get_angular_velocities()[0], W0, rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("threads", [2, 3])
def test_tumbling_spins_are_bit_identical_across_thread_counts(threads):
    def run(n_threads):
        sim, _ = _box_sim(n=40, threads=n_threads)
        rng = np.random.default_rng(3)
        sim.set_angular_velocities(rng.normal(0, 5, (40, 3)))
        sim.run(200, DT)
        return sim.get_orientations().tobytes() + sim.get_angular_velocities().tobytes()
    assert run(1) == run(threads)
