"""A granular gas: Haff's cooling law with the thermostat off, its steady state with it on.

Closed forms (inelastic hard spheres of diameter d and unit mass, restitution e, number
density n, granular temperature T = <|v - u|^2> / 3; Enskog collision frequency with the
Carnahan-Starling contact value chi = (1 - phi / 2) / (1 - phi)^3):
    omega(T) = 4 sqrt(pi) n d^2 chi sqrt(T),  dT/dt = -zeta(T) T,  zeta = (1 - e^2) omega / 3,
so that from T0 (Haff, J. Fluid Mech. 134 (1983) 401; Brilliantov & Poeschel, Kinetic
Theory of Granular Gases, 2004)
    T(t) = T0 / (1 + t / t0)^2,  t0 = 6 / ((1 - e^2) omega(T0)).
A Berendsen thermostat of target T* and coupling time tau adds (T* - T) / tau, so the
heated gas settles where (T* - T) / tau = zeta(T) T.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from peclet import dem
from peclet.dem import analysis

PHI, E, N_GRAINS = 0.05, 0.8, 1000


def _gas(seed=7, t0=1.0):
    """A periodic box at packing fraction PHI of frictionless unit grains (d = 1) with
    Maxwellian velocities of temperature t0 and no mean flow."""
    side = (N_GRAINS * math.pi / 6 / PHI) ** (1 / 3)
    sim = dem.Simulation(N_GRAINS)
    sim.set_num_threads(1)
    sim.set_domain((0, 0, 0), (side, side, side))
    sim.enable_periodicity(True, True, True)
    sim.set_sphere_shape(0.5)
    sim.set_material_params(E, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    k = math.ceil(N_GRAINS ** (1 / 3))
    g = (np.arange(k) + 0.5) * side / k
    p = np.column_stack([a.ravel() for a in np.meshgrid(g, g, g, indexing="ij")])[:N_GRAINS]
    sim.set_positions((p + rng.uniform(-0.2, 0.2, p.shape)).astype(np.float32) % np.float32(side))
    v = rng.normal(0.0, 1.0, p.shape)
    v -= v.mean(axis=0)
    v *= math.sqrt(t0 / (v ** 2).sum(axis=1).mean() * 3)
    sim.set_velocities(v.astype(np.float32))
    return sim


def _omega(t):
    n = PHI / (math.pi / 6)
    chi = (1 - PHI / 2) / (1 - PHI) ** 3
    return 4 * math.sqrt(math.pi) * n * chi * math.sqrt(t)


def test_thermostat_off_the_gas_cools_by_haffs_law():
    sim = _gas()
    t_start = analysis.granular_temperature(sim)
    assert t_start == pytest.approx(1.0, rel=1e-6)
    assert sim.get_thermostat() is None
    t0 = 6 / ((1 - E * E) * _omega(t_start))
    dt = 0.01
    for t_check in (0.25 * t0, 0.5 * t0, t0):
        sim.run(int(round(t_check / dt)) - int(round(sim.time / dt)), dt)
        haff = t_start / (1 + sim.time / t0) ** 2
        assert analysis.granular_temperature(sim) == pytest.approx(haff, rel=0.04), (sim.time, t0)


def test_thermostat_on_holds_the_temperature_the_cooling_allows():
    target, tau = 1.0, 1.0
    steady = brentq(lambda t: (target - t) / tau - (1 - E * E) * _omega(t) / 3 * t, 1e-6, target)
    sim = _gas(t0=0.25)                             # heated from a quarter of the target
    sim.set_thermostat(target, tau)
    assert sim.get_thermostat() == (target, tau)
    dt = 0.01
    sim.run(int(10 * tau / dt), dt)
    temps = []
    for _ in range(60):
        sim.run(50, dt)
        temps.append(analysis.granular_temperature(sim))
    assert np.mean(temps) == pytest.approx(steady, rel=0.02), (np.mean(temps), steady)
    # the rescaling keeps the momentum
    assert np.abs(sim.get_velocities().astype(np.float64).sum(axis=0)).max() < 1e-3 * N_GRAINS ** 0.5
    sim.set_thermostat(None)
    assert sim.get_thermostat() is None


def test_thermostat_input_is_checked():
    sim = _gas()
    with pytest.raises(ValueError, match="coupling_time must be > 0"):
        sim.set_thermostat(1.0, 0.0)
    with pytest.raises(ValueError, match="temperature must be >= 0"):
        sim.set_thermostat(-1.0, 1.0)
    with pytest.raises(TypeError, match="coupling_time"):
        sim.set_thermostat(1.0)
    assert sim.get_thermostat() is None
