"""A container whose inside has creases, made of one inverted leaf, against the same
container made of one leaf per face.

A wall is split into parts at its tree's minimum nodes, and each part gives a grain at
most one contact (walls.cpp). An inverted box leaf is split into its faces too, so a grain
pressed into a corner of the box touches the three faces of the corner, as in the same
box written as six half-spaces (an inverted intersection: one part per face). The reference is that second box and the statics of a frictionless sphere
in a corner: at rest, with three contacts whose normals are the corner's faces.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from peclet.core import geom
from peclet.validation._common import RADIUS, add_wall, new_simulation, set_grains

HALF = 3.0                     # the box [-HALF, HALF]^3
CORNER = np.full(3, HALF - RADIUS)   # where a grain rests in the (+, +, +) corner
DT, STEPS = 2e-3, 2000


def grain_in_corner(walls: str):
    """One frictionless grain dropped from the centre, gravity along the diagonal into
    the (+, +, +) corner: its position, speed and contacts after STEPS."""
    sim = new_simulation(1, (-4.0, -4.0, -4.0), (4.0, 4.0, 4.0), friction=0.0, restitution=0.0)
    g = 1.0 / math.sqrt(3.0)
    sim.set_gravity(g, g, g)
    b = geom.SceneBuilder()
    if walls == "box leaf":
        root = b.add_leaf("box", [HALF, HALF, HALF])
    else:
        faces = [b.add_leaf("half_space", [*n, HALF]) for n in np.vstack([np.eye(3), -np.eye(3)])]
        root = faces[0]
        for f in faces[1:]:
            root = b.add_intersection(root, f)
    add_wall(sim, b, root, invert=True, restitution=0.0, friction=0.0)
    set_grains(sim, np.zeros((1, 3)))
    sim.run(STEPS, DT)
    return (np.asarray(sim.get_positions())[0], float(np.linalg.norm(np.asarray(sim.get_velocities())[0])),
            sim.get_contacts())


def test_six_half_spaces_hold_a_grain_at_rest_in_their_corner():
    p, speed, c = grain_in_corner("half-spaces")
    assert np.abs(p - CORNER).max() <= 1e-5, p
    assert speed <= 1e-6, speed
    assert sorted(map(tuple, -np.round(c.normal).astype(int))) == [(0, 0, 1), (0, 1, 0), (1, 0, 0)]


def test_a_box_leaf_holds_a_grain_at_rest_in_its_corner():
    p, speed, c = grain_in_corner("box leaf")
    assert len(c.i) == 3, c.normal
    assert speed <= 1e-6, speed
