"""peclet.dem.state_digest: the bytes its docstring names, and nothing it leaves out.

The expected digests are sha256 over the getters' arrays, assembled here by hand in the
documented order, so a change of what is hashed (or of its order or dtype) fails.
"""

from __future__ import annotations

import hashlib
import warnings

import numpy as np
import pytest

from peclet import dem
from peclet.core import geom
from peclet.dem import state_digest
from peclet.validation._common import add_wall, new_simulation
from toolkit_scenes import make_column_sim


def _by_hand(sim, walls: bool) -> str:
    h = hashlib.sha256()
    for get in (sim.get_positions, sim.get_velocities, sim.get_angular_velocities, sim.get_orientations):
        h.update(np.asarray(get(), np.float32).tobytes())
    for w in range(sim.num_walls if walls else 0):
        h.update(np.asarray(sim.get_wall_force(w), np.float64).tobytes())
        h.update(np.asarray(sim.get_wall_torque(w, (0.0, 0.0, 0.0)), np.float64).tobytes())
    return h.hexdigest()


def _column():
    sim, _, _ = make_column_sim()
    sim.set_inv_mass(np.ones(sim.num_particles, np.float32))   # unit masses meant
    return sim


def test_digest_is_the_documented_bytes_in_the_documented_order():
    sim = _column()
    sim.run(150)    # the bed has reached the floor
    assert any(np.any(sim.get_wall_force(w) != 0) for w in range(sim.num_walls)), "no wall load to hash"
    assert state_digest(sim) == _by_hand(sim, walls=True)
    assert state_digest(sim, walls=False) == _by_hand(sim, walls=False) != state_digest(sim)


def test_one_ulp_of_one_grain_changes_the_digest():
    sim = _column()
    sim.run(5)
    before = state_digest(sim)
    v = sim.get_velocities().copy()
    v[17, 1] = np.nextafter(v[17, 1], np.float32(np.inf))
    sim.set_velocities(v)
    assert state_digest(sim) != before
    v[17, 1] = np.nextafter(v[17, 1], np.float32(-np.inf))
    sim.set_velocities(v)
    assert state_digest(sim) == before


def test_digest_neither_shows_nor_spends_the_unit_mass_advice():
    # the loads are hashed, not read as forces: a simulation whose masses were never set
    # is digested without a warning, and the user's own first read of a force still warns
    sim = new_simulation(4, (-2.0, -2.0, -2.0), (2.0, 2.0, 2.0))
    b = geom.SceneBuilder()
    add_wall(sim, b, b.add_leaf("half_space", [0.0, 1.0, 0.0, -1.0]), invert=False, restitution=0.0, friction=0.0)
    sim.set_positions(np.array([[0.0, -0.4, 0.0], [1.0, -0.4, 0.0]], np.float32))   # masses left unset
    sim.run(20, 1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        state_digest(sim)
    with pytest.warns(dem.UnitMassWarning):
        sim.get_wall_force(0)
