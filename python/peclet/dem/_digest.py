"""``state_digest``: one hash of a simulation's state, the check of the determinism contract.

peclet promises bit-identical results at every thread count, across a checkpoint resume
and between its SIMD builds (docs/determinism.md). Whether two runs kept that promise is
a comparison of their digests: equal digests mean the same state to the last bit (up to a
sha256 collision), and any difference in any grain changes the digest. The project's own
determinism tests and its build comparisons (tools/perf/compare_builds.py) use this one
function, and so can a user checking a set-up of their own.

This module imports nothing of the compiled core and reads only a Simulation's public
getters, so that tools/perf/compare_builds.py can load it from the source tree and hash
two builds, older ones included, with the same function.
"""

from __future__ import annotations

import hashlib
import warnings

import numpy as np

__all__ = ["state_digest"]


def state_digest(sim, walls: bool = True) -> str:
    """The sha256 hex digest of ``sim``'s state: equal for runs that computed the same bits.

    Hashed, in this order:

    * the float32 bytes of the positions (N, 3), velocities (N, 3), angular velocities
      (N, 3) and orientations (N, 4, quaternions x, y, z, w), each in the user's grain
      order (``get_positions()`` and the like), never the solver's storage order;
    * with ``walls=True``, for every wall in index order, the float64 bytes of the force
      and of the torque about the origin the grains exerted on it over the last step
      (``get_wall_force``, ``get_wall_torque``). These are sums over contacts, so they
      also check that the sums were taken in the same order.

    Not hashed: the time, the settings, radii, masses and the warm-start memory; a
    difference in any of them shows in the state after the next step. Pass
    ``walls=False`` to compare states whose walls differ (or that have none).

    Determinism check, the contract's own form::

        a, b = make_run(threads=1), make_run(threads=2)
        assert state_digest(a) == state_digest(b)
    """
    h = hashlib.sha256()
    for a in (sim.get_positions(), sim.get_velocities(), sim.get_angular_velocities(), sim.get_orientations()):
        h.update(np.ascontiguousarray(a, dtype=np.float32).tobytes())
    if walls:
        _hash_wall_loads(h, sim)
    return h.hexdigest()


def _hash_wall_loads(h, sim) -> None:
    """The loads are hashed, not read as forces: the once-per-simulation advice that they
    are per unit grain mass (UnitMassWarning, a UserWarning) is neither shown nor spent
    here, so the user's own first read of a force still gets it."""
    warned = getattr(sim, "_unit_mass_warned", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for w in range(sim.num_walls):
            h.update(np.asarray(sim.get_wall_force(w), np.float64).tobytes())
            h.update(np.asarray(sim.get_wall_torque(w, (0.0, 0.0, 0.0)), np.float64).tobytes())
    if warned is not None:
        sim._unit_mass_warned = warned
