"""Scenes and independent measurements for the solver acceptance tests.

Everything here is set-up or measurement done outside the solver: the closed forms the
tests compare with are written in the tests themselves. Physics tests run single-threaded
for speed on a shared 2-core machine; test_determinism.py is what shows that every thread
count produces the same bits, so a result measured at one thread holds at all of them.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from scipy.spatial import cKDTree

from peclet import dem
from peclet.dem import state_digest
from peclet.core import geom

G = 9.81


# -- quaternions (x, y, z, w) ------------------------------------------------------------

def quat_axis_angle(axis, angle: float) -> tuple[float, float, float, float]:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(0.5 * angle)
    return (float(a[0] * s), float(a[1] * s), float(a[2] * s), float(math.cos(0.5 * angle)))


def quat_product(p, q) -> tuple[float, float, float, float]:
    """Hamilton product p q (apply q first, then p)."""
    pv, pw = np.asarray(p[:3], float), float(p[3])
    qv, qw = np.asarray(q[:3], float), float(q[3])
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return (float(v[0]), float(v[1]), float(v[2]), pw * qw - float(np.dot(pv, qv)))


def quat_rotate(q, v) -> np.ndarray:
    """R(q) v for each row of v (an (M, 3) or (3,) array)."""
    qv, qw = np.asarray(q[:3], float), float(q[3])
    v = np.asarray(v, float)
    t = 2.0 * np.cross(qv, v)
    return v + qw * t + np.cross(qv, t)


# -- walls and simulations ----------------------------------------------------------------

def encoded(builder: geom.SceneBuilder):
    ints, reals = builder.encode()[:2]
    return np.asarray(ints, np.int32), np.asarray(reals, np.float32)


def add_wall(sim, builder, root, invert, restitution, friction) -> int:
    ints, reals = encoded(builder)
    return sim.add_analytic_wall(ints, reals, root, invert, restitution, friction)


def floor_tree(kind: str):
    """A floor whose top face is the plane y = 0: a box leaf or a half-space leaf."""
    b = geom.SceneBuilder()
    if kind == "box":
        root = b.add_leaf("box", [50.0, 1.0, 50.0], translation=[0.0, -1.0, 0.0])
    elif kind == "half_space":
        root = b.add_leaf("half_space", [0.0, 1.0, 0.0, 0.0])
    else:
        raise ValueError(kind)
    return b, root


def flat_cylinder_tree(radius: float, height: float):
    """The page's column construction: capsule intersected with a box, floor at y = 0."""
    b = geom.SceneBuilder()
    side = b.add_leaf("capsule", [radius, height], translation=[0.0, 0.5 * height, 0.0])
    slab = b.add_leaf("box", [1.5 * radius, 0.5 * height, 1.5 * radius], translation=[0.0, 0.5 * height, 0.0])
    return b, b.add_intersection(side, slab)


def box_container_tree(half_width: float, height: float):
    """A closed box of half width `half_width` and height `height` standing on y = 0 (add
    it inverted: a container)."""
    b = geom.SceneBuilder()
    return b, b.add_leaf("box", [half_width, 0.5 * height, half_width], translation=[0.0, 0.5 * height, 0.0])


def new_sim(capacity, lo, hi, radius, gravity=(0.0, -G, 0.0), threads=1, iterations=(4, 4)):
    sim = dem.Simulation(capacity)
    sim.set_num_threads(threads)
    sim.set_domain(lo, hi)
    sim.set_gravity(*gravity)
    sim.set_sphere_shape(radius)
    sim.set_global_scale(1.0)
    sim.set_solver_iterations(*iterations)
    return sim


def one_grain_on_floor(kind="half_space", radius=0.5, restitution=0.0, friction=0.0, gravity=-G):
    sim = new_sim(4, (-60.0, -2.0, -5.0), (60.0, 20.0, 5.0), radius, gravity=(0.0, gravity, 0.0))
    b, root = floor_tree(kind)
    wall = add_wall(sim, b, root, False, restitution, friction)
    return sim, wall


# -- independent measurements ---------------------------------------------------------------

def largest_pair_overlap(positions, radii) -> float:
    """Largest r_i + r_j - |x_i - x_j| over all grain pairs (0 if none overlap)."""
    x = np.asarray(positions, np.float64)
    r = np.asarray(radii, np.float64)
    pairs = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    return float(max(0.0, np.max(r[pairs[:, 0]] + r[pairs[:, 1]] - d)))


# -- the page's Step 7 reduced column ---------------------------------------------------------

COLUMN = SimpleNamespace(
    RP=0.4, R_COL=10.0, H_COL=14.0, R_IMP=8.0, Y_IMP=3.0, PITCH=math.radians(45.0), NBLADE=4,
    DT=2e-3, OMEGA=1.5, R_HUB=1.2, BLADE_HALF_THICKNESS=0.35, BLADE_HALF_WIDTH=1.5,
    RESTITUTION=0.2, FRICTION=0.5, SETTLE_STEPS=300,
)


def impeller_tree(c=COLUMN):
    """Shaft capsule plus NBLADE boxes, each pitched about its radial axis, then swung
    to its station about y (the page's impeller)."""
    b = geom.SceneBuilder()
    half_len = 0.5 * (c.R_IMP - c.R_HUB)
    root = b.add_leaf("capsule", [1.0, 0.5 * c.H_COL], translation=[0.0, 0.5 * c.H_COL, 0.0])
    for k in range(c.NBLADE):
        station = quat_axis_angle([0, 1, 0], 2.0 * math.pi * k / c.NBLADE)
        rot = quat_product(station, quat_axis_angle([1, 0, 0], c.PITCH))
        centre = quat_rotate(station, [c.R_HUB + half_len, 0.0, 0.0])
        blade = b.add_leaf("box", [half_len, c.BLADE_HALF_THICKNESS, c.BLADE_HALF_WIDTH],
                           translation=[float(centre[0]), c.Y_IMP + float(centre[1]), float(centre[2])],
                           rotation=list(rot))
        root = b.add_union(root, blade)
    return b, root


def column_scene(threads=None, c=COLUMN, seed=7, comm=None):
    """The page's reduced column before settling: (sim, column wall, impeller wall); `seed`
    jitters the lattice fill (the page's is 7); spread over the ranks of `comm` if given
    (tests/distributed)."""
    sim = dem.Simulation(20000, comm=comm)
    if threads is not None:
        sim.set_num_threads(threads)
    sim.set_domain((-c.R_COL - 4, -4.0, -c.R_COL - 4), (c.R_COL + 4, c.H_COL + 4, c.R_COL + 4))
    sim.enable_periodicity(False, False, False)
    sim.set_gravity(0.0, -G, 0.0)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(c.RP)
    bc, rc = flat_cylinder_tree(c.R_COL, c.H_COL)
    w_col = add_wall(sim, bc, rc, True, c.RESTITUTION, c.FRICTION)
    bi, ri = impeller_tree(c)
    w_imp = add_wall(sim, bi, ri, False, c.RESTITUTION, c.FRICTION)
    sim.set_material_params(c.RESTITUTION, 0.0, c.FRICTION)
    sim.set_solver_iterations(4, 4)
    # a jittered cubic lattice, clipped to the column and cleared around the impeller
    rng = np.random.default_rng(seed)
    spacing = 2.05 * c.RP
    xs = np.arange(-c.R_COL + 1.2 * c.RP, c.R_COL - 1.2 * c.RP, spacing)
    ys = np.arange(1.2 * c.RP, 6.0, spacing)
    gx, gy, gz = np.meshgrid(xs, ys, xs, indexing="ij")
    p = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    p = p[np.hypot(p[:, 0], p[:, 2]) < c.R_COL - 1.3 * c.RP]
    p = np.ascontiguousarray((p + rng.normal(0.0, 0.06 * c.RP, p.shape)).astype(np.float32))
    p = np.ascontiguousarray(p[np.asarray(sim.wall_sdf_at(w_imp, p)) > 1.15 * c.RP])
    sim.set_positions(p)
    sim.set_inv_mass(np.ones(len(p), np.float32))
    sim.set_dt(c.DT)
    return sim, w_col, w_imp


def stir_step(sim, w_imp, theta, c=COLUMN) -> float:
    """Both wall controls from the same omega (the page's Step 4), then one step."""
    theta += c.OMEGA * c.DT
    sim.set_wall_transform(w_imp, (0.0, 0.0, 0.0), quat_axis_angle([0, 1, 0], theta))
    sim.set_wall_velocity(w_imp, (0.0, 0.0, 0.0), (0.0, c.OMEGA, 0.0), (0.0, 0.0, 0.0))
    sim.step(c.DT)
    return theta


def column_digest_run(threads, settle_steps, stir_steps, comm=None) -> str:
    """Digest of the reduced column after settle_steps still and stir_steps stirred."""
    sim, _, w_imp = column_scene(threads, comm=comm)
    for _ in range(settle_steps):
        sim.step(COLUMN.DT)
    theta = 0.0
    for _ in range(stir_steps):
        theta = stir_step(sim, w_imp, theta)
    return state_digest(sim)


def periodic_box_scene(threads=None, n_side=11, spacing=1.05, radius=0.5, seed=3, comm=None):
    """A fully periodic box of grains with random velocities and no walls or gravity,
    dense enough that contacts cross the periodic faces every step."""
    ext = n_side * spacing
    sim = dem.Simulation(n_side ** 3, comm=comm)
    if threads is not None:
        sim.set_num_threads(threads)
    sim.set_domain((0.0, 0.0, 0.0), (ext, ext, ext))
    sim.enable_periodicity(True, True, True)
    sim.set_gravity(0.0, 0.0, 0.0)
    sim.set_sphere_shape(radius)
    sim.set_global_scale(1.0)
    sim.set_material_params(0.5, 0.0, 0.3)
    sim.set_solver_iterations(4, 4)
    g = (np.arange(n_side) + 0.5) * spacing
    gx, gy, gz = np.meshgrid(g, g, g, indexing="ij")
    rng = np.random.default_rng(seed)
    p = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    p = (p + rng.uniform(-0.02, 0.02, p.shape)) % ext
    sim.set_positions(np.ascontiguousarray(p, np.float32))
    sim.set_velocities(np.ascontiguousarray(rng.normal(0.0, 3.0, p.shape), np.float32))
    return sim
