"""Stacked beds come to rest at the default sweeps (issue 28, part 2).

A bed stacked grain on grain must end at rest: the velocity pass has to carry every
resting contact's load, or grains gain speed at nearly g while the position pass holds
them in place and release it as kicks. Two stacks, in grain units (d = 1, g = 1):

- a vertical chain of 24 grains on a floor at 8 velocity sweeps, at the validation step DT
  and at DT / 2 (the small case: every load passes through 24 contacts in line);
- a column of 60 layers of 5 x 5 frictional grains in a box of half-spaces, started as a
  loose square lattice, at the default sweeps (4, 4) and the page's step; at half the
  page's step it needs 8 velocity sweeps (strict xfail at 4: ISSUES.md).

Rest means no grain faster than 0.01 sqrt(g d) after settling. Statics gives the
independent check on the loads: at rest the walls carry the whole weight, and a chain
of touching spheres stands (n - 1/2) d tall.
"""

from __future__ import annotations

import numpy as np
import pytest

from peclet.core import geom
from peclet.validation._common import DT, RADIUS, add_wall, new_simulation

REST_SPEED = 0.01   # sqrt(g d), the bound for a settled bed
PAGE_DT = 0.0070    # the stirred-column page's step in grain units (2e-3 at r = 0.4, g = 9.81)


def _box_of_half_spaces(b: geom.SceneBuilder, half_width: float) -> int:
    # floor y <= 0 and four side walls |x|, |z| >= half_width, each its own exact part
    root = b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    for nx, nz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        side = b.add_leaf("half_space", [-nx, 0.0, -nz, -half_width])   # solid where n.p >= half_width
        root = b.add_union(root, side)
    return root


def _stack(layers: int, width: int, *, dt: float, friction: float, iterations, settle_time: float,
           spacing: float, jitter: float):
    half = 0.5 * width + 0.25
    sim = new_simulation(layers * width * width + 8, (-half - 2, -2, -half - 2), (half + 2, layers + 4, half + 2),
                         friction=friction, iterations=iterations)
    b = geom.SceneBuilder()
    walls = _box_of_half_spaces(b, half) if width > 1 else b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    wall = add_wall(sim, b, walls, invert=False, restitution=0.2, friction=friction)
    g = (np.arange(width) - 0.5 * (width - 1)) * 1.0
    X, Y, Z = np.meshgrid(g, RADIUS + np.arange(layers) * spacing, g, indexing="ij")
    jitter = np.random.default_rng(0).uniform(-jitter, jitter, (X.size, 3))
    sim.set_positions((np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + jitter).astype(np.float32))
    sim.set_inv_mass(np.ones(X.size, np.float32))
    for _ in range(int(round(settle_time / dt))):
        sim.step(dt)
    fastest = 0.0
    for _ in range(int(round(2.0 / dt))):            # read over 2 time units after settling
        sim.step(dt)
        fastest = max(fastest, float(np.linalg.norm(sim.get_velocities(), axis=1).max()))
    return sim, wall, fastest


@pytest.mark.slow
@pytest.mark.parametrize("dt", [DT, DT / 2])
def test_vertical_chain_of_24_rests_at_8_sweeps(dt):
    sim, wall, fastest = _stack(24, 1, dt=dt, friction=0.5, iterations=(4, 8), settle_time=20.0, spacing=1.0,
                                 jitter=0.0)
    assert fastest < REST_SPEED, fastest
    top = float(sim.get_positions()[:, 1].max())
    assert abs(top - 23.5) < 2e-3, top                     # 23 diameters above the first centre
    assert abs(-sim.get_wall_force(wall)[1] / 24.0 - 1.0) < 0.01, sim.get_wall_force(wall)


def _assert_column_rests(dt, iterations):
    sim, wall, fastest = _stack(60, 5, dt=dt, friction=0.5, iterations=iterations, settle_time=40.0, spacing=1.02,
                                jitter=0.004)
    assert fastest < REST_SPEED, fastest
    weight = 60 * 25
    assert abs(-sim.get_wall_force(wall)[1] / weight - 1.0) < 0.01, sim.get_wall_force(wall)


@pytest.mark.slow
def test_stacked_column_of_60_layers_rests_at_default_sweeps():
    _assert_column_rests(PAGE_DT, (4, 4))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "at half the page's step and 4 velocity sweeps one grain low in the column (layer 7) keeps "
    "sliding and spinning at 0.02-0.036 sqrt(g d) after 40-80 time units; 8 sweeps rest it (ISSUES.md)"))
def test_stacked_column_of_60_layers_rests_at_half_step_and_default_sweeps():
    _assert_column_rests(PAGE_DT / 2, (4, 4))


@pytest.mark.slow
def test_stacked_column_of_60_layers_rests_at_half_step_and_8_sweeps():
    _assert_column_rests(PAGE_DT / 2, (4, 8))
