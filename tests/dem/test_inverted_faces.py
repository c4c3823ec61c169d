"""An inverted leaf whose inside has creases is one constraint per face (walls.cpp, split_wall).

A container written as one inverted box (or cylinder, cone, hollow cylinder) has a value
that is the nearest face's distance, so as one constraint a grain in a corner would feel
only that face and slide into the others. The solver makes each face a part of its own.
References: the force balance of a grain at rest in a corner (the faces' normals and their
loads under gravity are closed forms), the same container written by hand as an
intersection of its faces (whose parts are those faces), and a resting column's speeds
against the scale gravity gives them in one step, g dt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem_scenes import G, add_wall, new_sim
from peclet.core import geom

R = 0.5
DT = 1e-3


def _grain_in(tree, pos, gravity_dir, steps=50):
    """One unit-mass grain of radius R at `pos` in the inverted `tree` (builder, root),
    pulled by g along `gravity_dir`; its contacts after `steps` steps."""
    gdir = np.asarray(gravity_dir, float) / np.linalg.norm(gravity_dir)
    sim = new_sim(4, (-6.0, -2.0, -6.0), (6.0, 8.0, 6.0), R, gravity=tuple(G * gdir))
    b, root = tree
    add_wall(sim, b, root, True, 0.0, 0.0)
    sim.set_positions(np.array([pos], np.float32))
    sim.set_inv_mass(np.ones(1, np.float32))
    for _ in range(steps):
        sim.step(DT)
    return sim.get_contacts(), root


def _leaf(kind, params, y=0.0):
    b = geom.SceneBuilder()
    return b, b.add_leaf(kind, params, translation=[0.0, y, 0.0])


def _check_balance(contacts, root, normals, loads):
    """The contacts are the given faces' (unit normals, any order) with the given loads."""
    assert len(contacts.i) == len(normals), contacts.normal
    assert (contacts.wall == 0).all() and (contacts.wall_node == root).all()
    for n, f in zip(normals, loads):
        k = int(np.argmax(contacts.normal @ np.asarray(n)))
        np.testing.assert_allclose(contacts.normal[k], n, atol=1e-6)
        assert abs(contacts.force_normal[k] - f) <= 1e-3 * f, (n, contacts.force_normal[k], f)


@pytest.mark.parametrize("gravity_dir, faces", [((-1, -1, -1), 3), ((-1, -1, 0), 2)])
def test_a_grain_in_a_box_corner_touches_its_faces(gravity_dir, faces):
    # the corner of an inverted box 4 x 4 x 4 standing on y = 0, the grain touching the
    # floor and the faces x = -2 (and z = -2): pulled into the corner it rests on every face
    # it touches, each with the load m g / sqrt(faces) along that face's inward normal
    c, root = _grain_in(_leaf("box", [2.0, 2.0, 2.0], 2.0), (-1.5, 0.5, -1.5), gravity_dir)
    normals = [(1, 0, 0), (0, 1, 0), (0, 0, 1)][:faces] if faces == 3 else [(1, 0, 0), (0, 1, 0)]
    _check_balance(c, root, normals, [G / math.sqrt(faces)] * faces)


def test_a_grain_at_a_cylinders_floor_rim_touches_floor_and_side():
    # inverted cylinder of radius 3 on y = 0, the grain in the crease of floor and side,
    # pulled outwards and down at 45 degrees: g / sqrt 2 on each
    c, root = _grain_in(_leaf("cylinder", [3.0, 2.0], 2.0), (2.5, 0.5, 0.0), (1, -1, 0))
    _check_balance(c, root, [(0, 1, 0), (-1, 0, 0)], [G / math.sqrt(2.0)] * 2)


@pytest.mark.parametrize("kind, params, pos, side", [
    ("hollow_cylinder", [4.0, 4.0, 2.0], (3.5, 0.5, 0.0), (-1, 0, 0)),   # outer side of the annulus
    ("hollow_cylinder", [4.0, 4.0, 2.0], (2.5, 0.5, 0.0), (1, 0, 0)),    # inner side
])
def test_a_grain_in_an_annular_cell_touches_floor_and_side(kind, params, pos, side):
    # an annulus 2 < rho < 4 as a container (a Couette cell): floor and the side the grain
    # is pulled against, g / sqrt 2 on each
    c, root = _grain_in(_leaf(kind, params, 2.0), pos, (side[0] * -1, -1, 0))
    _check_balance(c, root, [(0, 1, 0), side], [G / math.sqrt(2.0)] * 2)


def test_a_grain_at_a_cones_floor_rim_touches_floor_and_side():
    # inverted cone widening upwards, radius 2 at its floor y = 0 and 4 at y = 4: its side
    # in the meridian is rho = 2 + y / 2, inward normal (-2, 1) / sqrt 5. A grain touching
    # floor and side (centre at y = R, R from the side), pulled outwards and down at 45
    # degrees: the side carries g sqrt 5 / (2 sqrt 2), the floor g / (2 sqrt 2)
    y = R
    rho = 2.0 + 0.5 * y - R * math.sqrt(1.25)
    c, root = _grain_in(_leaf("cone", [2.0, 4.0, 2.0], 2.0), (rho, y, 0.0), (1, -1, 0))
    side = (-2.0 / math.sqrt(5.0), 1.0 / math.sqrt(5.0), 0.0)
    _check_balance(c, root, [(0, 1, 0), side], [G / (2 * math.sqrt(2.0)), G * math.sqrt(5.0) / (2 * math.sqrt(2.0))])


def _faces_by_hand(kind, params, y):
    """The inverted leaf written as the intersection of its faces: half-spaces for its flat
    faces, for a curved side the same leaf 100 times as tall (its side value does not read
    its height)."""
    b = geom.SceneBuilder()
    t = [0.0, y, 0.0]
    if kind == "box":
        faces = [b.add_leaf("half_space", [s * (k == 0), s * (k == 1), s * (k == 2), params[k]], translation=t)
                 for k in range(3) for s in (1.0, -1.0)]
    elif kind == "cylinder":
        faces = [b.add_leaf("cylinder", [params[0], 100.0 * params[1]], translation=t),
                 b.add_leaf("half_space", [0.0, 1.0, 0.0, params[1]], translation=t),
                 b.add_leaf("half_space", [0.0, -1.0, 0.0, params[1]], translation=t)]
    else:  # hollow_cylinder: r_outer, height, thickness
        faces = [b.add_leaf("hollow_cylinder", [params[0], 100.0 * params[1], params[2]], translation=t),
                 b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.5 * params[1]], translation=t),
                 b.add_leaf("half_space", [0.0, -1.0, 0.0, 0.5 * params[1]], translation=t)]
    root = faces[0]
    for f in faces[1:]:
        root = b.add_intersection(root, f)
    return b, root


@pytest.mark.parametrize("kind, params", [("box", [2.0, 1.5, 1.0]), ("cylinder", [2.0, 1.5]),
                                          ("hollow_cylinder", [3.0, 3.0, 1.5])])
def test_the_faces_read_the_leaf_bit_for_bit(kind, params):
    # inside the leaf, the nearest face's value is the leaf's own, to the bit: the faces'
    # minimum (the hand-built intersection, inverted) equals the inverted leaf everywhere in it
    sim = new_sim(4, (-6.0, -2.0, -6.0), (6.0, 8.0, 6.0), R)
    leaf = add_wall(sim, *_leaf(kind, params, 2.0), True, 0.0, 0.0)
    hand = add_wall(sim, *_faces_by_hand(kind, params, 2.0), True, 0.0, 0.0)
    rng = np.random.default_rng(5)
    p = rng.uniform((-3.0, -0.5, -3.0), (3.0, 4.5, 3.0), (20000, 3)).astype(np.float32)
    a = np.asarray(sim.wall_sdf_at(leaf, p))
    p = p[a > 0]
    assert len(p) > 2000
    np.testing.assert_array_equal(np.asarray(sim.wall_sdf_at(hand, p)), np.asarray(sim.wall_sdf_at(leaf, p)))


LAYERS, HALF_WIDTH = 24, 1.01
HEIGHT = LAYERS + 2.0


def _column(tree, steps):
    """24 layers of 2 x 2 grains (d = 1, friction 0.5, restitution 0) in the inverted box
    `tree`, 2.02 d wide: every grain stands in a vertical crease of two side faces."""
    sim = new_sim(128, (-3.0, -1.0, -3.0), (3.0, HEIGHT + 2.0, 3.0), R)
    add_wall(sim, *tree, True, 0.0, 0.5)
    sim.set_material_params(0.0, 0.0, 0.5)
    rng = np.random.default_rng(3)
    p = np.array([[x, R + 1.02 * k, z] for k in range(LAYERS) for x in (-0.5, 0.5) for z in (-0.5, 0.5)])
    p[:, [0, 2]] += rng.uniform(-0.004, 0.004, (len(p), 2))
    sim.set_positions(p.astype(np.float32))
    sim.set_inv_mass(np.ones(len(p), np.float32))
    for _ in range(steps):
        sim.step(DT)
    return sim


def test_a_column_in_an_inverted_box_comes_to_rest():
    # as one constraint the box let every grain slide into its second side face, and the
    # column never rested (fastest grain near 0.1 d/s, mean |v_y| 0.05, 4 000 steps on). As
    # faces it rests: its fastest grain far below what gravity gives in one step, g dt, and
    # the same bits as the box written by hand as six half-spaces
    box = _leaf("box", [HALF_WIDTH, 0.5 * HEIGHT, HALF_WIDTH], 0.5 * HEIGHT)
    sim = _column(box, 3000)
    speed = np.linalg.norm(np.asarray(sim.get_velocities(), float), axis=1)
    assert speed.max() < 0.1 * G * DT, speed.max()
    assert speed.max() < 0.01 * math.sqrt(G * 2 * R)              # issue 28's resting criterion
    hand = _column(_faces_by_hand("box", [HALF_WIDTH, 0.5 * HEIGHT, HALF_WIDTH], 0.5 * HEIGHT), 3000)
    for get in ("get_positions", "get_velocities", "get_angular_velocities"):
        np.testing.assert_array_equal(getattr(sim, get)(), getattr(hand, get)())


def test_a_cones_faces_read_the_leaf_to_rounding():
    # a cone of radius 1 at y = 0.5 and 2.5 at y = 3.5 (slope 1/2): its side is the cone along
    # the same line from the apex (y = -1.5) to 3 past the top (radius 4), its ends the planes.
    # The side is measured along another segment, so the two agree to float rounding only
    sim = new_sim(4, (-6.0, -2.0, -6.0), (6.0, 8.0, 6.0), R)
    leaf = add_wall(sim, *_leaf("cone", [1.0, 2.5, 1.5], 2.0), True, 0.0, 0.0)
    b = geom.SceneBuilder()
    faces = [b.add_leaf("cone", [0.0, 4.0, 4.0], translation=[0.0, 2.5, 0.0]),
             b.add_leaf("half_space", [0.0, 1.0, 0.0, 1.5], translation=[0.0, 2.0, 0.0]),
             b.add_leaf("half_space", [0.0, -1.0, 0.0, 1.5], translation=[0.0, 2.0, 0.0])]
    hand = add_wall(sim, b, b.add_intersection(b.add_intersection(faces[0], faces[1]), faces[2]), True, 0.0, 0.0)
    rng = np.random.default_rng(6)
    p = rng.uniform((-2.5, 0.4, -2.5), (2.5, 3.6, 2.5), (20000, 3)).astype(np.float32)
    a = np.asarray(sim.wall_sdf_at(leaf, p))
    p = p[a > 0]
    assert len(p) > 2000
    np.testing.assert_allclose(np.asarray(sim.wall_sdf_at(hand, p)), np.asarray(sim.wall_sdf_at(leaf, p)),
                               rtol=0, atol=4e-6)
