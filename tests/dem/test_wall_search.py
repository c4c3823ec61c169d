"""The wall search finds exactly the contacts that evaluating every wall at every grain finds.

The solver culls that search (bounding boxes, blocks of grains, values kept at block
centres for walls that stand still); none of it may change which contacts a step has.
The reference here is independent of all of it: each wall's SDF at every grain
(``wall_sdf_at``; an inverted box, which is one part per face, by its faces' distances in
closed form) against the contact criterion of docs/solver.md, gap below the grain's reach
``min(1.5 |v + g dt| dt + 0.025 r, r)``, in float32 as the solver computes it.
"""

from __future__ import annotations

import numpy as np
import pytest

from dem_scenes import G, add_wall, new_sim, quat_axis_angle
from peclet.core import geom

R = 0.25
DT = 2e-3


def _expected_wall_contacts(sim, walls, container=None):
    """Grain-wall pairs within reach at the start of the next step: each of `walls` one
    part, and `container` (half extents, centre), an inverted axis-aligned box, one part per
    face, its faces' distances h - |x - c| along each axis in float32."""
    x = np.asarray(sim.get_positions(), np.float32)
    v = np.asarray(sim.get_velocities(), np.float32)
    r = np.float32(R)
    dv = np.float32(DT) * np.array([0.0, -G, 0.0], np.float32)
    vs = v + dv
    speed = np.sqrt((vs[:, 0] * vs[:, 0] + vs[:, 1] * vs[:, 1]) + vs[:, 2] * vs[:, 2])
    reach = np.minimum(np.float32(1.5 * DT) * speed + np.float32(0.025) * r, r)
    n = sum(int(np.count_nonzero(np.asarray(sim.wall_sdf_at(w, x), np.float32) - r < reach)) for w in walls)
    if container is not None:
        h, c = (np.asarray(a, np.float32) for a in container)
        p = x - c
        for face in (h - p, h + p):          # the faces at +h and at -h along each axis
            n += int(np.count_nonzero(face - r < reach[:, None]))
    return n


@pytest.mark.parametrize("threads", [1, 2])
def test_wall_contacts_match_a_full_evaluation_while_walls_move_and_stand(threads):
    rng = np.random.default_rng(7)
    sim = new_sim(4000, (-6.0, -4.0, -6.0), (6.0, 6.0, 6.0), R, threads=threads)
    b = geom.SceneBuilder()
    container = add_wall(sim, b, b.add_leaf("box", [5.0, 3.0, 5.0]), True, 0.3, 0.4)
    b = geom.SceneBuilder()
    paddle = add_wall(sim, b, b.add_leaf("box", [3.0, 1.0, 0.3], translation=[0.0, -1.5, 0.0]), False, 0.3, 0.4)
    g = np.arange(-4.6, 4.7, 2.3 * R)
    pts = np.stack(np.meshgrid(g, np.arange(-2.7, 0.5, 2.3 * R), g, indexing="ij"), -1).reshape(-1, 3)
    pts = (pts + rng.normal(0.0, 0.05 * R, pts.shape)).astype(np.float32)
    pts = pts[np.asarray(sim.wall_sdf_at(paddle, pts)) > 1.1 * R]
    sim.set_positions(pts)
    sim.set_velocities(rng.normal(0.0, 2.0, pts.shape).astype(np.float32))
    checked = 0
    # the paddle turns to 45 degrees, stands, turns on to 135 and stands again: its values
    # kept at 45 degrees would hide it where it now is
    angle = np.concatenate([np.linspace(0.0, 0.25 * np.pi, 30), np.full(30, 0.25 * np.pi),
                            np.linspace(0.25 * np.pi, 0.75 * np.pi, 16)[1:], np.full(15, 0.75 * np.pi)])
    for k in range(90):
        if angle[k] != angle[k - 1] or k == 0:
            sim.set_wall_transform(paddle, (0.0, 0.0, 0.0), quat_axis_angle((0.0, 1.0, 0.0), float(angle[k])))
        if k == 45:  # the container, which stood still, rises once
            sim.set_wall_transform(container, (0.0, 0.12, 0.0), (0.0, 0.0, 0.0, 1.0))
        lift = 0.12 if k >= 45 else 0.0
        expected = _expected_wall_contacts(sim, (paddle,), ((5.0, 3.0, 5.0), (0.0, lift, 0.0)))
        sim.step(DT)
        assert sim.stats()["wall_contacts"] == expected, f"step {k}"
        checked += expected
    assert checked > 90 * 100, "too few wall contacts to test the search"
