"""The narrow phase reads the exact distance where a wall's min / max is only a bound.

The wall is the issue's badly built conical hopper: difference(outer cone, inner cone
extended 1 d past its ends), whose bound reads a lid across the orifice 0.5 d below it
(exactly one grain radius there). References are closed forms: the funnel's meridian
profile is a parallelogram, so the distance from a point to it and the nearest point (the
orifice's rim for points in and below the orifice) are plane geometry.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from peclet import dem
from peclet.validation import hopper as H

R = 0.5            # grain radius (d = 1)
SILO_RADIUS = 6.0
ORIFICE = 6.0      # diameter: rim radius 3 at y = 0


def _sim(n, threads=1):
    sim = dem.Simulation(n)
    sim.set_num_threads(threads)
    sim.set_domain((-9.0, -8.0, -9.0), (9.0, 24.0, 9.0))
    sim.set_gravity(0.0, 0.0, 0.0)
    sim.set_sphere_shape(R)
    sim.set_global_scale(1.0)
    sim.set_material_params(0.0, 0.0, 0.0)
    tree = H.cone_tree(SILO_RADIUS, ORIFICE, 12.0, "cone_difference")
    wall = tree.add_to(sim, 0.0, 0.0)
    return sim, wall, tree


def test_no_contact_with_the_phantom_lid():
    sim, wall, _ = _sim(1)
    p = np.array([[0.0, -0.5, 0.0]], np.float32)       # centre of the orifice, 0.5 d below it
    assert sim.wall_sdf_at(wall, p)[0] == pytest.approx(R, abs=1e-6)   # the bound: touching a lid
    rim = math.hypot(3.0, 0.5)
    assert sim.wall_distance_at(wall, p)[0] == pytest.approx(rim, abs=1e-5)
    sim.set_positions(p)
    sim.step(1e-3)
    assert sim.stats()["wall_contacts"] == 0        # not even a speculative one
    np.testing.assert_array_equal(sim.get_positions(), p)


def test_a_grain_on_the_rim_is_pushed_from_the_rim():
    # a grain below the orifice's plane overlapping the rim: its contact normal points from
    # the rim to its centre, and the position pass moves it out to a radius from the rim
    sim, wall, _ = _sim(1)
    rim = np.array([3.0, 0.0, 0.0])
    u = np.array([-0.6, -0.8, 0.0])                    # from the rim, into the orifice and down
    p = (rim + 0.45 * u).astype(np.float32)[None]
    assert sim.wall_distance_at(wall, p)[0] == pytest.approx(0.45, abs=1e-5)
    sim.set_positions(p)
    sim.set_velocities((-0.1 * u).astype(np.float32)[None])   # towards the rim: the contact carries a force
    sim.step(1e-3)
    c = sim.get_contacts()
    assert list(c.wall) == [wall]
    np.testing.assert_allclose(c.normal[0], u, atol=1e-5)
    q = np.asarray(sim.get_positions(), float)[0]
    assert np.linalg.norm(q - rim) == pytest.approx(R, abs=2e-3)
    np.testing.assert_allclose((q - p[0]) / np.linalg.norm(q - p[0]), u, atol=1e-3)


def test_contacts_are_the_exact_distance_below_reach():
    # grains scattered near the orifice and along the funnel, all moving at speed 5: the
    # narrow phase finds a contact (touching or speculative) for exactly the grains within
    # the cutoff (radius + reach) by the exact distance, the reach being
    # min(1.5 |v| dt + 0.025 r, r) (tests/dem/test_wall_search.py)
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(3)
    sim, wall, tree = _sim(400)
    p = np.column_stack([rng.uniform(-4.5, 4.5, 40000), rng.uniform(-2.0, 4.0, 40000),
                         rng.uniform(-4.5, 4.5, 40000)]).astype(np.float32)
    d = sim.wall_distance_at(wall, p)
    p = p[(d > R) & (d < R + 0.2)]                    # no overlap, most within reach
    keep = np.ones(len(p), bool)
    for i, j in sorted(cKDTree(p).query_pairs(2.05 * R)):
        if keep[i] and keep[j]:
            keep[j] = False
    p = p[keep][:400]
    v = np.tile(np.float32([3.0, 4.0, 0.0]), (len(p), 1))
    dt = 0.01
    reach = np.float32(1.5 * dt * 5.0 + 0.025 * R)
    d = sim.wall_distance_at(wall, p)
    near = d - np.float32(R) < reach
    assert (np.abs(d - R - reach) > 1e-5).all()        # none on the fence
    sim.set_positions(p)
    sim.set_velocities(v)
    sim.step(dt)
    assert sim.stats()["wall_contacts"] == near.sum() > 50
    # the bound would have had more: the lid and the squared-off rim
    bound = sim.wall_sdf_at(wall, p)
    assert (bound - R < reach).sum() > near.sum()


def _discharge_hash(threads):
    rng = np.random.default_rng(5)
    sim, wall, tree = _sim(600, threads)
    sim.set_gravity(0.0, -1.0, 0.0)
    g = tree.geometry
    p = rng.uniform([-5, 0.5, -5], [5, 9, 5], (6000, 3))
    p = p[g.inside(p, clearance=0.6)]
    from scipy.spatial import cKDTree
    keep = np.ones(len(p), bool)
    for i, j in sorted(cKDTree(p).query_pairs(1.05)):
        if keep[i] and keep[j]:
            keep[j] = False
    sim.set_positions(np.ascontiguousarray(p[keep][:600], np.float32))
    sim.run(300, 0.01)
    digest = hashlib.sha256()
    for a in (sim.get_positions(), sim.get_velocities(), sim.get_angular_velocities()):
        digest.update(np.ascontiguousarray(a).tobytes())
    return digest.hexdigest(), np.asarray(sim.get_positions())


def test_discharge_through_the_orifice_is_the_same_at_any_thread_count():
    one, q = _discharge_hash(1)
    assert (q[:, 1] < -0.5).sum() > 20                # grains pass the orifice
    assert _discharge_hash(2)[0] == one


def test_check_walls_reports_the_lid_of_the_wall_as_placed():
    sim, wall, tree = _sim(1)
    region = ((-4.0, -2.0, -4.0), (4.0, 1.0, 4.0))
    (report,) = sim.check_walls(0.1, 0.5, region=region, spacing=0.1)
    assert report.phantom and not report.thin and report.name == f"wall {wall}"
    worst = max(report.phantom, key=lambda f: f.value)
    assert worst.exact > 2.9 and worst.bound < 0.6       # the lid across the orifice
    # moved up by 10, the wall's trouble leaves the region
    sim.set_wall_transform(wall, (0.0, 10.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    (moved,) = sim.check_walls(0.1, 0.5, region=region, spacing=0.1)
    assert moved.ok and moved.near == 0
