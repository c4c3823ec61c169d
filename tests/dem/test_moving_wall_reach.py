"""Wall contacts reach as far as the grain's speed relative to the moving wall.

A wall that moves (its geometry by set_wall_transform, its surface by set_wall_velocity)
closes the gap to a resting grain at its own speed. The contact search gives a grain
against a moving wall part the margin min(1.5 w dt + 0.025 r, r), w = |v* - u(x)| +
2 r |ang|, with u(x) the surface velocity at the grain's centre (walls.cpp,
docs/solver.md). So a grain in front of a blade that moves 0.12 of a radius per step is a
speculative contact before the blade reaches it: the velocity pass gives it the blade's
normal velocity as the gap closes, and it meets the blade apart, not overlapping it.
Compared with closed forms: a plastic impact (e = 0) on a wall of infinite mass leaves
the grain at the wall's normal velocity; and for a translating wall (ang = 0) the
contacts of a step are those a full evaluation of the wall at every grain finds within
min(1.5 |v* - U| dt + 0.025 r, r). Each scene is set so that the grain's own reach would
have met the wall overlapping.
"""

from __future__ import annotations

import numpy as np
import pytest

from dem_scenes import add_wall, new_sim, quat_axis_angle
from peclet.core import geom

DT = 2e-3
R = 0.2


def _plate(sim, x_face):
    """A plate whose face toward +x is the plane x = x_face (before any transform)."""
    b = geom.SceneBuilder()
    return add_wall(sim, b, b.add_leaf("box", [0.05, 1.0, 1.0], translation=[x_face - 0.05, 0.0, 0.0]), False, 0.0, 0.0)


@pytest.mark.parametrize("speed_per_step", [0.12, 0.5])
def test_a_pushing_plate_gives_a_resting_grain_its_velocity_without_overlap(speed_per_step):
    # The plate starts 1.6 radii from the grain. With the grain's own reach (0.025 r) the
    # first gap below it would be an overlap (0.08 r at 0.12 r per step, 0.4 r at 0.5 r).
    sim = new_sim(4, (-5, -5, -5), (5, 5, 5), R, gravity=(0.0, 0.0, 0.0))
    plate = _plate(sim, -1.6 * R - R)
    sim.set_positions([[0.0, 0.0, 0.0]])
    sim.set_inv_mass([1.0])
    U = speed_per_step * R / DT
    deepest = np.inf
    for k in range(1, 30):
        sim.set_wall_transform(plate, (U * DT * k, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        sim.set_wall_velocity(plate, (U, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        # the gap the step starts from, with the plate where this step has it
        deepest = min(deepest, float(sim.wall_sdf_at(plate, sim.get_positions())[0]) - R)
        sim.step(DT)
    assert float(sim.get_velocities()[0, 0]) == pytest.approx(U, rel=1e-5)   # plastic impact: v = U
    assert deepest > -1e-4 * R


def test_a_turning_blade_meets_grains_while_they_are_still_apart():
    # A radial paddle (x in [0, 2], half thickness 0.05) turning about y at 0.12 of a
    # radius per step at r = 1, and grains at rest on its path, 0.35 rad ahead: each is
    # first touched (its velocity changes) by a step that found it apart from the paddle,
    # and ends moving at the paddle's normal speed at its place along it, omega r.
    sim = new_sim(16, (-5, -5, -5), (5, 5, 5), R, gravity=(0.0, 0.0, 0.0))
    b = geom.SceneBuilder()
    paddle = add_wall(sim, b, b.add_leaf("box", [1.0, 0.5, 0.05], translation=[1.0, 0.0, 0.0]), False, 0.0, 0.0)
    radii = np.array([0.9, 1.35, 1.8])
    # a turn about +y by theta takes +x to (cos theta, 0, -sin theta)
    sim.set_positions(np.column_stack([radii * np.cos(0.35), np.zeros(3), -radii * np.sin(0.35)]))
    sim.set_inv_mass(np.ones(3))
    omega = 0.12 * R / DT
    theta = 0.0
    first_gap = np.full(3, np.nan)
    while theta < 0.5:
        theta += omega * DT
        sim.set_wall_transform(paddle, (0.0, 0.0, 0.0), quat_axis_angle((0.0, 1.0, 0.0), theta))
        sim.set_wall_velocity(paddle, (0.0, 0.0, 0.0), (0.0, omega, 0.0), (0.0, 0.0, 0.0))
        gap = np.asarray(sim.wall_sdf_at(paddle, sim.get_positions()), float) - R
        sim.step(DT)
        touched = np.isnan(first_gap) & (np.abs(np.asarray(sim.get_velocities())).sum(axis=1) > 0)
        first_gap[touched] = gap[touched]
    assert (first_gap >= -1e-4 * R).all(), first_gap / R
    p, v = np.asarray(sim.get_positions(), float), np.asarray(sim.get_velocities(), float)
    along = p @ np.array([np.cos(theta), 0.0, -np.sin(theta)])   # place along the paddle
    motion = np.array([-np.sin(theta), 0.0, -np.cos(theta)])     # omega y x the paddle's direction
    assert v @ motion == pytest.approx(omega * along, rel=0.02)


def test_moving_wall_contacts_match_a_full_evaluation_with_the_relative_reach():
    rng = np.random.default_rng(3)
    sim = new_sim(4000, (-6.0, -4.0, -6.0), (6.0, 6.0, 6.0), R)
    plate = _plate(sim, -2.0)
    g = np.arange(-1.5, 4.0, 2.3 * R)
    pts = np.stack(np.meshgrid(g, np.arange(-0.9, 0.91, 2.3 * R), np.arange(-0.9, 0.91, 2.3 * R), indexing="ij"),
                   -1).reshape(-1, 3)
    sim.set_positions((pts + rng.normal(0.0, 0.05 * R, pts.shape)).astype(np.float32))
    sim.set_velocities(rng.normal(0.0, 1.0, pts.shape).astype(np.float32))
    U = np.array([15.0, 0.0, 0.0], np.float32)       # 0.15 of a radius per step
    x = -2.0
    checked = 0
    for k in range(60):
        x += float(U[0]) * DT
        sim.set_wall_transform(plate, (x + 2.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        sim.set_wall_velocity(plate, tuple(U), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        p = np.asarray(sim.get_positions(), np.float32)
        v = np.asarray(sim.get_velocities(), np.float32) + np.float32(DT) * np.array([0.0, -9.81, 0.0], np.float32)
        r = np.float32(R)
        own = np.minimum(np.float32(1.5 * DT) * _length(v) + np.float32(0.025) * r, r)
        reach = np.minimum(np.float32(1.5 * DT) * _length(v - U) + np.float32(0.025) * r, r)
        gap = np.asarray(sim.wall_sdf_at(plate, p), np.float32) - r
        expected = int(np.count_nonzero(gap < reach))
        sim.step(DT)
        assert sim.stats()["wall_contacts"] == expected, f"step {k}"
        checked += int(np.count_nonzero((gap < reach) != (gap < own)))
    assert checked > 20, "no contact depended on the wall's speed: the test would not see the change"


def _length(v):
    """|v| per row in float32, summed as the core's length() sums."""
    return np.sqrt((v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) + v[:, 2] * v[:, 2])
