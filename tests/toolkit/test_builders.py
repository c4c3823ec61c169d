"""Builders' distances against closed forms, and grains through the hopper's orifice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from peclet import builders, dem
from peclet.core import geom


def _both(tree, points):
    """The wall SDF from the compiled tree and from a simulation wall: they must agree."""
    pts = np.asarray(points, dtype=np.float32)
    sim = dem.Simulation(1)
    w = tree.add_to(sim, 0.0, 0.0)
    from_sim = np.asarray(sim.wall_sdf_at(w, pts), dtype=np.float64)
    np.testing.assert_allclose(tree.wall_sdf(pts), from_sim, atol=1e-5)
    return from_sim


def test_column_distances():
    R, H = 20.0, 24.0
    pts = [[0, 5, 0], [15, 12, 0], [0, 12, -19], [3, 0.5, 4], [0, 23, 0], [25, 5, 0], [0, -2, 0]]
    # inside: nearest of side (R - r), floor (y) and lid (H - y); outside: minus the distance
    want = [5.0, 5.0, 1.0, 0.5, 1.0, -5.0, -2.0]
    np.testing.assert_allclose(_both(builders.column(R, H), pts), want, atol=1e-5)
    ni, nr, root = builders.column(R, H)
    assert ni.dtype == np.int32 and nr.dtype == np.float32 and builders.column(R, H).invert


def test_column_is_the_pages_tree():
    # the page: capsule [R, H] and box [1.5 R, H/2, 1.5 R], both at y = H/2, intersected
    b = geom.SceneBuilder()
    root = b.add_intersection(b.add_leaf("capsule", [20.0, 24.0], translation=[0, 12.0, 0]),
                              b.add_leaf("box", [30.0, 12.0, 30.0], translation=[0, 12.0, 0]))
    ni, nr, _, _ = b.encode()
    tree = builders.column(20.0, 24.0)
    np.testing.assert_array_equal(tree.node_ints, ni)
    np.testing.assert_array_equal(tree.node_reals, np.asarray(nr, np.float32))
    assert tree.root == root


def test_drum_distances():
    R, L = 5.0, 3.0
    pts = [[0, 0, 0], [4, 0, 0], [0, -4.5, 0.2], [0, 0, 1.2], [3, 4, 0], [0, 0, 2.0], [6, 0, 0]]
    want = [1.5, 1.0, 0.5, 0.3, 0.0, -0.5, -1.0]
    np.testing.assert_allclose(_both(builders.drum(R, L), pts), want, atol=1e-5)
    shifted = builders.drum(R, L, center=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(_both(shifted, [[5.0, 2.0, 3.0]]), [1.0], atol=1e-5)


def test_impeller_distances():
    tip, hub, t, w, h = 8.0, 1.0, 0.25, 1.0, 3.0
    pitch = 30.0
    imp = builders.pitched_blade_impeller(4, tip, hub, t, w, pitch, h, 0.5, 6.0)
    p = math.radians(pitch)
    c0 = np.array([0.5 * (tip + hub), h, 0.0])            # blade 0 centre, on +x
    normal0 = np.array([0.0, math.cos(p), math.sin(p)])    # its face normal, pitched about x
    pts = [c0 + (t + 0.4) * normal0,                       # 0.4 above blade 0's face
           c0 - (t + 0.3) * normal0,                       # 0.3 below it
           [tip + 0.6, h, 0.0],                            # 0.6 beyond blade 0's tip
           [0.0, h, -(tip + 0.2)],                         # blade 1 swung to -z (about +y by 90 deg)
           [0.9, 9.0, 0.0],                                # 0.4 from the shaft, far above the blades
           [0.0, 12.0 + 0.5 + 0.7, 0.0],                   # 0.7 above the shaft's top cap
           c0]                                             # inside blade 0: -half thickness
    want = [0.4, 0.3, 0.6, 0.2, 0.4, 0.7, -t]
    np.testing.assert_allclose(_both(imp, pts), want, atol=2e-5)
    assert not imp.invert


def test_impeller_is_the_pages_tree():
    # the page's stirrer: shaft capsule [1, 12] at y = 12, then four boxes [L, 0.35, 1.8]
    # swung by 2 pi k / 4 after a 45 degree pitch about x, at radius 1.2 + L, y = 3.5
    b = geom.SceneBuilder()
    L = 0.5 * (16.0 - 1.2)
    root = b.add_leaf("capsule", [1.0, 12.0], translation=[0, 12.0, 0])
    for k in range(4):
        th = 2 * math.pi * k / 4
        q = builders.quat_mul(builders.quat_about((0, 1, 0), th), builders.quat_about((1, 0, 0), math.radians(45)))
        c = builders.rotate(builders.quat_about((0, 1, 0), th), (1.2 + L, 0, 0))
        root = b.add_union(root, b.add_leaf("box", [L, 0.35, 1.8], translation=[c[0], 3.5 + c[1], c[2]],
                                            rotation=list(q)))
    ni, nr, _, _ = b.encode()
    tree = builders.pitched_blade_impeller(4, 16.0, 1.2, 0.35, 1.8, 45.0, 3.5, 1.0, 12.0)
    np.testing.assert_array_equal(tree.node_ints, ni)
    np.testing.assert_array_equal(tree.node_reals, np.asarray(nr, np.float32))
    assert tree.root == root


R, H, R_O = 3.0, 4.0, 1.2
T = 0.3                      # floor thickness


def test_hopper_distances_are_exact_at_the_orifice():
    hop = builders.hopper(R, H, R_O, floor_thickness=T, wall_thickness=0.6)
    pts = [[0, 0, 0],                   # the orifice centre, level with the floor: r_o to the rim
           [0, -0.5 * T, 0],            # halfway down the hole: r_o
           [0, 2.0, 0],                 # on the axis above: min(rim distance, side)
           [2.5, 1.0, 0],               # near the side: R - r
           [2.0, 0.4, 0],               # above the plate, outside the hole: the height
           [0, -T - 0.5, 0],            # below the plate, on the axis: distance to the rim below
           [0, -T - H + 0.25, 0],       # just above the bin floor
           [3.3, 2.0, 0],               # inside the silo wall: -(distance to the nearer face)
           ]
    want = [R_O, R_O, min(math.hypot(R_O, 2.0), R), 0.5, 0.4, math.hypot(R_O, 0.5), 0.25, -0.3]
    np.testing.assert_allclose(_both(hop, pts), want, atol=1e-5)


def test_naive_joined_voids_show_the_false_lid_the_hopper_avoids():
    # the trap (docs/geometry.md): a container made by inverting a union of voids, with the
    # orifice void overlapping the silo by only `ov`, reads about ov/2 at the junction,
    # where the true clearance is the orifice radius
    ov = 0.2
    b = geom.SceneBuilder()
    silo = b.add_leaf("cylinder", [R, 0.5 * H], translation=[0, 0.5 * H, 0])
    hole = b.add_leaf("cylinder", [R_O, 0.5 * (T + ov)], translation=[0, 0.5 * (ov - T), 0])
    naive = builders.WallTree(b, b.add_union(silo, hole), invert=True)
    lid = _both(naive, [[0, 0.5 * ov, 0]])[0]
    assert lid == pytest.approx(0.5 * ov, abs=1e-5)       # a 0.1 lid: a 0.2-radius grain stops
    exact = _both(builders.hopper(R, H, R_O, floor_thickness=T), [[0, 0.5 * ov, 0]])[0]
    assert exact == pytest.approx(math.hypot(R_O, 0.5 * ov), abs=1e-5)


def test_grains_discharge_through_the_hopper_orifice():
    rp = 0.2
    hop = builders.hopper(R, H, R_O, floor_thickness=T)
    sim = dem.Simulation(3000)
    sim.set_num_threads(1)
    sim.set_domain((-R - 2, -T - H - 2, -R - 2), (R + 2, H + 3, R + 2))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(rp)
    w = hop.add_to(sim, 0.2, 0.5)
    sim.set_material_params(0.2, 0.0, 0.5)
    P = builders.lattice_fill(sim, None, (-R, 0.0, -R), (R, 2.5, R), jitter=0.02, seed=1,
                              region=lambda p: np.hypot(p[:, 0], p[:, 2]) < R - rp)
    n = len(P)
    assert n > 500
    dem.run(sim, 300, 2e-3, progress=False)
    Q = sim.get_positions()
    below = Q[:, 1] < -T
    # D / d = 6: a free-flowing orifice (a false lid, or an arch, passes none). Beverloo,
    # W = C rho sqrt(g) (D - k d)^(5/2) with C = 0.58, k = 1.5 and rho = 0.6 / (4/3 pi rp^3)
    # grains per unit volume, gives about 140 grains per unit time: ~70 in the 0.5 time
    # units after the first grains reach the hole. Ask for half of that.
    assert below.sum() > 35
    assert (np.asarray(sim.wall_sdf_at(w, Q)) > 0).all()
    r = np.hypot(Q[:, 0], Q[:, 2])
    assert (r < R).all() and (Q[:, 1] > -T - H).all()


def _polygon_distance(q, corners):
    """Distance from rows of q (N, 2) to the boundary of a convex polygon, and inside-ness."""
    d = np.full(len(q), np.inf)
    inside = np.ones(len(q), bool)
    for a, b in zip(corners, corners[1:] + corners[:1]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        e = b - a
        t = np.clip((q - a) @ e / (e @ e), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(q - (a + t[:, None] * e), axis=1))
        inside &= (e[0] * (q[:, 1] - a[1]) - e[1] * (q[:, 0] - a[0])) >= 0     # counter-clockwise
    return d, inside


def test_conical_hopper_distances_are_exact():
    # the meridian profile is the funnel (a parallelogram) and the tube (a rectangle): on the
    # grains' side the distance is the nearer of the two polygons' boundaries
    R, H, r_o, w = 4.0, 5.0, 1.5, 0.4
    tree = builders.conical_hopper(R, H, r_o, 30.0, wall_thickness=w)
    g = tree.geometry
    ta = math.tan(math.radians(30.0))
    assert g.cone_height == pytest.approx((R - r_o) / ta) and g.top == pytest.approx(g.cone_height + H)
    hc, dr = g.cone_height, w / math.cos(math.radians(30.0))
    funnel = [(r_o, 0.0), (r_o + dr, 0.0), (R + dr, hc), (R, hc)]
    tube = [(R, hc), (R + w, hc), (R + w, hc + H), (R, hc + H)]
    rng = np.random.default_rng(2)
    rho, phi, y = rng.uniform(0, 6, 20000), rng.uniform(0, 2 * np.pi, 20000), rng.uniform(-3, hc + H + 2, 20000)
    pts = np.column_stack([rho * np.cos(phi), y, rho * np.sin(phi)]).astype(np.float32)
    q = np.column_stack([np.hypot(pts[:, 0], pts[:, 2]), pts[:, 1]]).astype(np.float64)
    (df, inf_), (dt, int_) = _polygon_distance(q, funnel), _polygon_distance(q, tube)
    free = ~inf_ & ~int_
    want = np.minimum(df, dt)[free]
    got = tree.wall_distance(pts)[free]
    np.testing.assert_allclose(got, want, atol=2e-5)
    sim = dem.Simulation(1)
    wall = tree.add_to(sim, 0.0, 0.0)
    np.testing.assert_allclose(sim.wall_distance_at(wall, pts[free]), want, atol=2e-5)
    # the bound is lower near the rims, never higher
    assert (tree.wall_sdf(pts)[free] <= got + 1e-5).all() and (tree.wall_sdf(pts)[free] < got - 0.1).any()
    # inside(points, clearance) is the hopper's inside at that clearance from the wall
    ok = g.inside(pts, clearance=0.3)
    assert ok.sum() > 1000 and (tree.wall_distance(pts[ok]) >= 0.3 - 1e-5).all()
    assert not g.inside(np.array([[0.0, -0.1, 0.0], [0.0, g.top + 0.1, 0.0], [R - 0.1, hc + 1, 0.0]]), 0.2).any()


def test_conical_hopper_refuses_bad_sizes():
    with pytest.raises(ValueError, match="orifice_radius"):
        builders.conical_hopper(2.0, 3.0, 2.5)
    with pytest.raises(ValueError, match="half_angle"):
        builders.conical_hopper(2.0, 3.0, 1.0, 90.0)
    with pytest.raises(ValueError, match="wall_thickness"):
        builders.conical_hopper(2.0, 3.0, 1.0, wall_thickness=-1.0)


def test_lattice_fill_counts_and_clearance():
    sim = dem.Simulation(100)
    P = builders.lattice_fill(sim, None, (0, 0, 0), (1, 1, 1), radius=0.2, spacing=0.5)
    assert len(P) == 27 and sim.num_particles == 27            # 3 x 3 x 3 centres
    np.testing.assert_allclose(np.unique(P[:, 0]), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(sim.get_radii(), 0.2)            # the radius asked for
    # with a wall, every kept centre clears it by margin * radius: a column of radius 1
    sim2 = dem.Simulation(1000)
    w = builders.column(1.0, 2.0).add_to(sim2, 0.0, 0.0)
    P2 = builders.lattice_fill(sim2, [w], (-1, 0, -1), (1, 2, 1), radius=0.1, spacing=0.2, jitter=0.02, seed=5,
                               place=False)
    d = np.asarray(sim2.wall_sdf_at(w, P2))
    assert (d > 0.1 * 1.15).all() and len(P2) > 100 and sim2.num_particles == 0
    # the same seed gives the same fill; a region masks it; capacity is enforced
    np.testing.assert_array_equal(P2, builders.lattice_fill(sim2, [w], (-1, 0, -1), (1, 2, 1), 0.1, 0.2, 0.02, 5,
                                                            place=False))
    P3 = builders.lattice_fill(sim2, [w], (-1, 0, -1), (1, 2, 1), 0.1, 0.2, region=lambda p: p[:, 0] > 0,
                               place=False)
    assert (P3[:, 0] > 0).all()
    with pytest.raises(ValueError, match="capacity"):
        builders.lattice_fill(dem.Simulation(5), None, (0, 0, 0), (1, 1, 1), radius=0.2, spacing=0.5)


def _min_pair_distance(P, period=None):
    """Brute force: the smallest centre distance over all pairs (minimum image on the
    axes of ``period`` that are finite)."""
    d = P[:, None, :].astype(np.float64) - P[None, :, :]
    if period is not None:
        per = np.asarray(period, np.float64)
        wrap = np.isfinite(per)
        d[..., wrap] -= per[wrap] * np.round(d[..., wrap] / per[wrap])
    dist = np.sqrt((d ** 2).sum(-1))
    return dist[~np.eye(len(P), dtype=bool)].min()


def test_lattice_fill_adds_to_the_bed_and_replaces_only_when_asked():
    sim = dem.Simulation(500)
    sim.set_domain((-2, -2, -2), (2, 4, 2))
    sim.set_sphere_shape(0.2)
    first = builders.lattice_fill(sim, None, (-1, 0, -1), (1, 0.8, 1))
    v = np.tile(np.array([[0.1, -0.2, 0.3]], np.float32), (len(first), 1))
    sim.set_velocities(v)
    # a second layer overlapping the first: sites on top of grains are skipped
    second = builders.lattice_fill(sim, None, (-1, 0.5, -1), (1, 2.0, 1), jitter=0.002, seed=2)
    n1, n2 = len(first), len(second)
    assert sim.num_particles == n1 + n2 and n2 > 0
    np.testing.assert_array_equal(sim.get_positions()[:n1], first)       # the bed is kept as it was
    np.testing.assert_array_equal(sim.get_velocities()[:n1], v)
    np.testing.assert_array_equal(sim.get_velocities()[n1:], 0.0)
    assert _min_pair_distance(sim.get_positions()) >= 2 * 0.2 - 1e-6     # no grain on top of another
    again = builders.lattice_fill(sim, None, (-1, 0, -1), (1, 0.8, 1), replace=True)
    assert sim.num_particles == len(again) == n1


def test_lattice_fill_raises_when_nothing_or_too_little_fits():
    sim = dem.Simulation(5000)
    sim.set_domain((-6, -2, -6), (6, 10, 6))
    sim.set_sphere_shape(0.3)
    col = builders.column(4.0, 6.0)
    sim.add_analytic_wall(*col, False, 0.2, 0.5)                         # invert=True forgotten
    with pytest.raises(ValueError, match="invert=True"):
        builders.lattice_fill(sim, None, (-3.5, 0.5, -3.5), (3.5, 3.0, 3.5))   # every site in the metal
    with pytest.raises(ValueError, match="invert=True"):
        builders.lattice_fill(sim, None, (-4, 0.36, -4), (4, 3.2, 4))   # a few corners outside: too few
    assert sim.num_particles == 0
    sim2 = dem.Simulation(5000)
    sim2.set_domain((-6, -2, -6), (6, 10, 6))
    sim2.set_sphere_shape(0.3)
    col.add_to(sim2, 0.2, 0.5)
    with pytest.raises(ValueError, match="outside the domain"):
        builders.lattice_fill(sim2, None, (20, 0, 20), (22, 2, 22))
    with pytest.raises(ValueError, match="4000 grains were asked for"):
        builders.lattice_fill(sim2, None, (-4, 0.36, -4), (4, 3.2, 4), count=4000)
    P = builders.lattice_fill(sim2, None, (-4, 0.36, -4), (4, 3.2, 4), count=100)
    assert len(P) == 100 == sim2.num_particles
    assert P[:, 1].max() <= np.sort(builders.lattice_fill(sim2, None, (-4, 0.36, -4), (4, 3.2, 4),
                                                          replace=True, place=False)[:, 1])[99]   # the lowest


def test_lattice_fill_tiles_periodic_axes_and_keeps_jitter_inside():
    L = 3.0
    sim = dem.Simulation(5000)
    sim.set_domain((0, 0, 0), (L, 3, L))
    sim.enable_periodicity(True, False, True)
    sim.set_sphere_shape(0.3)
    spacing = 0.7
    P = builders.lattice_fill(sim, None, (0, 0, 0), (L, 3, L), spacing=spacing, jitter=0.02, seed=4)
    per_row = int(L // spacing)                                  # 4 sites tile the period
    assert len(P) == per_row * per_row * (int(3 // spacing) + 1)
    # across the seam the nearest image is as far as any neighbour (>= spacing, less the
    # jitter): no doubled grains (a plain lattice of 0.7 would put 2.8 next to 0's image at 3)
    assert _min_pair_distance(P, (L, np.inf, L)) >= spacing - 2 * 0.02 * math.sqrt(3) - 1e-6
    assert (P >= 0).all() and (P <= np.array([L, 3, L])).all()   # inside the domain, jitter included
    # the box is the domain on the non-periodic axis: jitter must not push a grain out of it
    sim2 = dem.Simulation(200)
    sim2.set_domain((0, 0, 0), (1, 1, 1))
    Q = builders.lattice_fill(sim2, None, (0, 0, 0), (1, 1, 1), radius=0.1, spacing=0.25, jitter=0.02, seed=1)
    assert len(Q) == 125 and (Q >= 0).all() and (Q <= 1).all()
    sim2.step(1e-3)                                              # and the state is steppable


def test_builders_refuse_bad_sizes():
    with pytest.raises(ValueError):
        builders.column(-1.0, 2.0)
    with pytest.raises(ValueError):
        builders.hopper(2.0, 3.0, 2.5)
    with pytest.raises(ValueError):
        builders.pitched_blade_impeller(0, 2.0, 0.5, 0.1, 0.2, 45, 1.0, 0.2, 1.0)
    with pytest.raises(ValueError):
        builders.pitched_blade_impeller(3, 2.0, 2.5, 0.1, 0.2, 45, 1.0, 0.2, 1.0)
