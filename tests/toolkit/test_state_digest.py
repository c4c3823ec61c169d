"""peclet.dem.state_digest: the bytes its docstring names, and nothing it leaves out.

The expected digests are sha256 over the getters' arrays, assembled here by hand in the
documented order, so a change of what is hashed (or of its order or dtype) fails.
"""

from __future__ import annotations

import hashlib

import numpy as np

from peclet.dem import state_digest
from toolkit_scenes import make_column_sim


def _by_hand(sim, walls: bool) -> str:
    h = hashlib.sha256()
    for get in (sim.get_positions, sim.get_velocities, sim.get_angular_velocities, sim.get_orientations):
        h.update(np.asarray(get(), np.float32).tobytes())
    for w in range(sim.num_walls if walls else 0):
        h.update(np.asarray(sim.get_wall_force(w), np.float64).tobytes())
        h.update(np.asarray(sim.get_wall_torque(w, (0.0, 0.0, 0.0)), np.float64).tobytes())
    return h.hexdigest()


def test_digest_is_the_documented_bytes_in_the_documented_order():
    sim, _, _ = make_column_sim()
    sim.run(150)    # the bed has reached the floor
    assert any(np.any(sim.get_wall_force(w) != 0) for w in range(sim.num_walls)), "no wall load to hash"
    assert state_digest(sim) == _by_hand(sim, walls=True)
    assert state_digest(sim, walls=False) == _by_hand(sim, walls=False) != state_digest(sim)


def test_one_ulp_of_one_grain_changes_the_digest():
    sim, _, _ = make_column_sim()
    sim.run(5)
    before = state_digest(sim)
    v = sim.get_velocities().copy()
    v[17, 1] = np.nextafter(v[17, 1], np.float32(np.inf))
    sim.set_velocities(v)
    assert state_digest(sim) != before
    v[17, 1] = np.nextafter(v[17, 1], np.float32(-np.inf))
    sim.set_velocities(v)
    assert state_digest(sim) == before
