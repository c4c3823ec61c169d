"""Scenes shared by the benchmarks: the stirred column of the gallery page and a periodic bed.

Nothing here imports peclet. A caller hands in the ``SceneBuilder`` class and a
``Simulation`` class (or an adapter with the same spellings, see
``tools/perf/_upstream.py``), so the very same scene is built for this project and for
upstream peclet-dem.

The column is the page's (examples/stirred-column/index.qmd): grain radius 0.4, a flat
bottomed cylinder of radius 20 and height 24 written as capsule ∩ box and inverted into
a container, a four-blade 45° pitched impeller of tip radius 16 whose centre is at
y = 3.5, a jittered lattice filled to y = 11 with seed 4 (22 121 grains), dt = 2e-3,
(4, 4) iterations, materials (0.2, 0.0, 0.5) for grains and walls alike, the impeller
turning at 1.5 rad per unit time about +y with both wall controls set before every step.
``Column.widened(f)`` multiplies the radial sizes (column and impeller radius) by f and
divides the angular speed by f, so the blade-tip speed stays 24 while the grain count
grows as f²; the bed depth does not change.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Column", "PeriodicBed", "quat_about_y", "build_column", "column_fill",
           "build_bed", "bed_fill", "time_steps", "stir_steps"]


# ----------------------------------------------------------------------------------------
# small quaternion kit, (x, y, z, w) order as the walls take it
# ----------------------------------------------------------------------------------------

def _quat(axis, angle):
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    h = 0.5 * angle
    return np.array([*(math.sin(h) * a), math.cos(h)])


def _quat_product(p, q):
    """p * q: rotate by q first, then by p."""
    pv, pw = p[:3], p[3]
    qv, qw = q[:3], q[3]
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return np.array([*v, pw * qw - pv @ qv])


def _rotate(q, v):
    qv, w = q[:3], q[3]
    t = 2.0 * np.cross(qv, v)
    return np.asarray(v, float) + w * t + np.cross(qv, t)


def quat_about_y(angle):
    """The impeller pose after turning by ``angle`` about the shaft: a tuple of 4 floats."""
    return tuple(float(c) for c in _quat((0.0, 1.0, 0.0), angle))


# ----------------------------------------------------------------------------------------
# the stirred column
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Column:
    rp: float = 0.4              # grain radius
    r_col: float = 20.0          # inner radius of the column
    h_col: float = 24.0          # height of the column (floor at y = 0)
    r_imp: float = 16.0          # blade tip radius
    y_imp: float = 3.5           # height of the blades' centres
    pitch_deg: float = 45.0
    blades: int = 4
    r_hub: float = 1.2           # blades start at this radius
    blade_half_thickness: float = 0.35
    blade_half_width: float = 1.8
    shaft_radius: float = 1.0
    gravity: float = 9.81
    fill_top: float = 11.0       # top of the initial lattice
    seed: int = 4
    dt: float = 2e-3
    omega: float = 1.5           # impeller angular speed about +y
    iterations: tuple = (4, 4)   # (position, velocity)
    material: tuple = (0.2, 0.0, 0.5)   # grain-grain (restitution, tangential, friction)
    wall_material: tuple = (0.2, 0.5)   # grain-wall (restitution, friction)
    capacity: int = 40000

    def widened(self, f: float) -> "Column":
        """Radial sizes times f, angular speed over f (tip speed kept), capacity times f²."""
        return replace(self, r_col=self.r_col * f, r_imp=self.r_imp * f, omega=self.omega / f,
                       capacity=int(self.capacity * f * f) + 1000)

    @property
    def page_steps(self):
        """(settle, stir) steps of the full page: 700 and five revolutions."""
        return 700, int(5.0 * 2.0 * math.pi / self.omega / self.dt)


def _encode(builder):
    enc = builder.encode()
    return np.ascontiguousarray(enc[0], np.int32), np.ascontiguousarray(enc[1], np.float32)


def _column_container(SceneBuilder, c: Column):
    b = SceneBuilder()
    mid = [0.0, 0.5 * c.h_col, 0.0]
    barrel = b.add_leaf("capsule", [c.r_col, c.h_col], translation=mid)       # [radius, half-length]
    slab = b.add_leaf("box", [1.5 * c.r_col, 0.5 * c.h_col, 1.5 * c.r_col], translation=mid)
    root = b.add_intersection(barrel, slab)     # the capsule with its ends cut flat
    return (*_encode(b), root)


def _column_impeller(SceneBuilder, c: Column):
    b = SceneBuilder()
    root = b.add_leaf("capsule", [c.shaft_radius, 0.5 * c.h_col], translation=[0.0, 0.5 * c.h_col, 0.0])
    half_len = 0.5 * (c.r_imp - c.r_hub)
    pitch = _quat((1.0, 0.0, 0.0), math.radians(c.pitch_deg))
    for k in range(c.blades):
        station = _quat((0.0, 1.0, 0.0), 2.0 * math.pi * k / c.blades)
        centre = _rotate(station, [c.r_hub + half_len, 0.0, 0.0]) + np.array([0.0, c.y_imp, 0.0])
        blade = b.add_leaf("box", [half_len, c.blade_half_thickness, c.blade_half_width],
                           translation=[float(x) for x in centre],
                           rotation=[float(x) for x in _quat_product(station, pitch)])
        root = b.add_union(root, blade)
    return (*_encode(b), root)


def build_column(Simulation, SceneBuilder, c: Column = Column()):
    """A Simulation holding the column and the impeller: (sim, wall_column, wall_impeller)."""
    s = Simulation(c.capacity)
    s.set_domain((-c.r_col - 4.0, -4.0, -c.r_col - 4.0), (c.r_col + 4.0, c.h_col + 4.0, c.r_col + 4.0))
    s.enable_periodicity(False, False, False)
    s.set_gravity(0.0, -c.gravity, 0.0)
    s.set_sphere_shape(1.0)
    s.set_global_scale(c.rp)
    ni, nr, root = _column_container(SceneBuilder, c)
    w_col = s.add_analytic_wall(ni, nr, root, True, *c.wall_material)
    ni, nr, root = _column_impeller(SceneBuilder, c)
    w_imp = s.add_analytic_wall(ni, nr, root, False, *c.wall_material)
    s.set_material_params(*c.material)
    s.set_solver_iterations(*c.iterations)
    return s, w_col, w_imp


def column_fill(sim, w_imp, c: Column = Column()):
    """The page's jittered lattice, minus sites in or near the impeller (float32, (N, 3))."""
    rng = np.random.default_rng(c.seed)
    pitch = 2.05 * c.rp
    xz = np.arange(-c.r_col + 1.2 * c.rp, c.r_col - 1.2 * c.rp, pitch)
    y = np.arange(1.2 * c.rp, c.fill_top, pitch)
    gx, gy, gz = np.meshgrid(xz, y, xz, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    del gx, gy, gz
    pts = pts[np.hypot(pts[:, 0], pts[:, 2]) < c.r_col - 1.3 * c.rp]
    pts = np.ascontiguousarray((pts + rng.normal(0.0, 0.06 * c.rp, pts.shape)).astype(np.float32))
    keep = np.asarray(sim.wall_sdf_at(w_imp, pts)) > 1.15 * c.rp
    return np.ascontiguousarray(pts[keep])


def place_grains(sim, pts):
    sim.set_positions(pts)
    sim.set_inv_mass(np.full(len(pts), 1.0, np.float32))


# ----------------------------------------------------------------------------------------
# a periodic bed: the scaling sweep's box
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PeriodicBed:
    """N grains on a jittered lattice, periodic in x and z, on a flat analytic floor.

    The bed is always ``layers`` lattice layers deep; the square footprint grows with N,
    so the physics per grain (depth, pressure, contacts) is the same at every size.
    """
    n: int
    rp: float = 0.4
    layers: int = 16
    gravity: float = 9.81
    dt: float = 2e-3
    seed: int = 11
    iterations: tuple = (4, 4)
    material: tuple = (0.2, 0.0, 0.5)
    wall_material: tuple = (0.2, 0.5)

    @property
    def pitch(self):
        return 2.05 * self.rp

    @property
    def sites_per_side(self):
        return max(2, int(math.ceil(math.sqrt(self.n / self.layers))))

    @property
    def side(self):
        return self.sites_per_side * self.pitch


def build_bed(Simulation, SceneBuilder, bed: PeriodicBed):
    L = bed.side
    top = bed.layers * bed.pitch + 4.0 * bed.rp
    s = Simulation(bed.n + 16)
    s.set_domain((0.0, -2.0, 0.0), (L, top + 2.0, L))
    s.enable_periodicity(True, False, True)
    s.set_gravity(0.0, -bed.gravity, 0.0)
    s.set_sphere_shape(1.0)
    s.set_global_scale(bed.rp)
    b = SceneBuilder()
    floor = b.add_leaf("box", [4.0 * L + 10.0, 1.0, 4.0 * L + 10.0], translation=[0.5 * L, -1.0, 0.5 * L])
    ni, nr = _encode(b)
    w = s.add_analytic_wall(ni, nr, floor, False, *bed.wall_material)
    s.set_material_params(*bed.material)
    s.set_solver_iterations(*bed.iterations)
    return s, w


def bed_fill(bed: PeriodicBed):
    """Exactly ``bed.n`` sites of the lattice, bottom layers first, jittered (float32)."""
    rng = np.random.default_rng(bed.seed)
    m = bed.sites_per_side
    k = np.arange(bed.n)
    layer, rest = np.divmod(k, m * m)
    ix, iz = np.divmod(rest, m)
    pts = np.empty((bed.n, 3), np.float32)
    pts[:, 0] = (ix + 0.5) * bed.pitch
    pts[:, 1] = 1.2 * bed.rp + layer * bed.pitch
    pts[:, 2] = (iz + 0.5) * bed.pitch
    pts += rng.normal(0.0, 0.06 * bed.rp, pts.shape).astype(np.float32)
    return pts


# ----------------------------------------------------------------------------------------
# timed loops (the same Python for every implementation)
# ----------------------------------------------------------------------------------------

def time_steps(sim, dt, n):
    """n calls of step(dt); the wall-clock seconds of each step as a float64 array."""
    out = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        sim.step(dt)
        out[i] = clock() - t0
    return out


def stir_steps(sim, w_imp, c: Column, n, theta=0.0):
    """n stirring steps, both wall controls before each, as on the page.

    Returns (seconds per step, final angle). Each step's time includes the two wall calls.
    """
    out = np.empty(n)
    clock = time.perf_counter
    spin = (0.0, c.omega, 0.0)
    origin = (0.0, 0.0, 0.0)
    for i in range(n):
        t0 = clock()
        theta += c.omega * c.dt
        sim.set_wall_transform(w_imp, origin, quat_about_y(theta))    # the geometry
        sim.set_wall_velocity(w_imp, origin, spin, origin)            # the surface velocity
        sim.step(c.dt)
        out[i] = clock() - t0
    return out, theta
