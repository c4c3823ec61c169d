"""Writes version3_column.ckpt: a checkpoint in format version 3, written by the peclet
before materials (the core of commit b4cf53b, whose checkpoints are version 3), and
prints the digest of the state 60 steps after it, as that peclet computes it.

    PYTHONPATH=<stage of a version-3 build> python tests/toolkit/data/make_version_3_checkpoint.py

A small column with walls, friction, rolling friction and warm starts: every section a
version 3 file has. test_checkpoint.py loads the file with the current peclet, runs the
same 60 steps and compares with VERSION_3_DIGEST (kept there), so an older file loads
and continues as the older peclet would have (one material's arithmetic is the same,
materials.cpp).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "dem"))
from dem_scenes import state_digest as digest  # noqa: E402  (positions, velocities, spins, orientations, wall loads)

FILE = HERE / "version3_column.ckpt"
CONTINUE_STEPS, DT = 60, 2e-3


def column():
    """75 grains dropped into a column on a floor, after 150 steps."""
    from peclet import builders, dem

    sim = dem.Simulation(96)
    sim.set_num_threads(1)
    sim.set_domain((-3.0, -1.0, -3.0), (3.0, 12.0, 3.0))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(0.3)
    sim.set_material_params(0.3, 0.0, 0.5)
    sim.set_rolling_friction(0.05)
    builders.column(2.0, 11.0).add_to(sim, restitution=0.2, friction=0.4)
    rng = np.random.default_rng(31)
    g = np.arange(-1.2, 1.21, 0.7)
    p = np.array([(x, 1.0 + 0.7 * k, z) for k in range(5) for x in g for z in g if x * x + z * z < 1.6 ** 2])
    p += rng.uniform(-0.05, 0.05, p.shape)
    sim.set_positions(p.astype(np.float32))
    sim.set_velocities(rng.normal(0.0, 0.3, p.shape).astype(np.float32))
    sim.set_inv_mass(np.ones(len(p), np.float32))
    sim.run(150, DT)
    return sim


if __name__ == "__main__":
    sim = column()
    sim.save_checkpoint(FILE)
    assert FILE.read_bytes()[8:12] == (3).to_bytes(4, "little"), "not a version 3 peclet"
    sim.run(CONTINUE_STEPS, DT)
    print(sim.num_particles, "grains;", sim.stats()["warm_starts"], "warm starts;", "digest", digest(sim))
