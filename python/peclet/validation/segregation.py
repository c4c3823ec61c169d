"""Case 8: radial segregation of a bidisperse bed in a rotating drum.

What is published. A drum turning in the rolling regime, partly filled with a mixture of
small and large grains of the same material, segregates radially within a few
revolutions: the small grains percolate through the flowing layer and gather in a core
at the centre of the bed's circulation, the large ones ride round the periphery (Ottino &
Khakhar, Annu. Rev. Fluid Mech. 32 (2000) 55; Khakhar, McCarthy & Ottino, Phys. Fluids 9
(1997) 3600; in DEM with a size ratio of 2: e.g. Dury & Ristow, J. Phys. I France 7 (1997)
737). Axial banding follows in long drums only, over hundreds of revolutions; the drum
here is periodic along its axis and short, so the case is the radial core.

Set-up, in grain units (_common): a drum of radius R = 10 about z, periodic over a length
of 4 large diameters, 40 % filled with equal volumes of small (d = 0.8) and large
(d = 1.6) grains of the bulk material, grown in place (builders.grow_packing) and mixed at
random; the two sizes are materials 1 and 2, so the index below takes them from the ids.
The drum's wall (friction 1, as the drum case) turns at Froude number 1e-2 (rolling).

Measured, every half revolution: the mean distance of each species from the bed's centre
of mass in the cross-section, and their ratio r_small / r_large (about 1 mixed, below 1
with a small core), and Lacey's index of the two species over equal-area annuli about
that centre (peclet.dem.analysis.LaceyBinning.of_materials; 1 random, 0 segregated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from peclet import builders
from peclet.core import geom
from peclet.dem import analysis
from peclet.validation._common import (BULK_FRICTION, BULK_RESTITUTION, DT, G, RADIUS, add_wall, new_simulation,
                                       qaxis, settle)

SOURCE = ("Ottino & Khakhar, Annu. Rev. Fluid Mech. 32 (2000) 55; Khakhar, McCarthy & Ottino, Phys. Fluids 9 "
          "(1997) 3600; Dury & Ristow, J. Phys. I France 7 (1997) 737")

SMALL, LARGE = 0.8, 1.6          # diameters
SMALL_ID, LARGE_ID = 1, 2
FILL = 0.4
FROUDE = 1e-2
WALL_FRICTION = 1.0
#: segregated: the small grains' mean distance from the bed's centre below this fraction of the large ones'
CORE_RATIO = 0.85


class _DrumFill:
    """The part of a drum of radius R (axis z, length L from z = 0) below y = h: where the
    grains are grown (a region for builders.grow_packing)."""

    def __init__(self, radius: float, length: float, fill: float):
        self.radius, self.length = radius, length
        # the height h whose circular segment holds the fill fraction of the disc
        lo, hi = -radius, radius
        for _ in range(60):
            h = 0.5 * (lo + hi)
            lo, hi = (h, hi) if self._segment(h) < fill * math.pi * radius ** 2 else (lo, h)
        self.h = 0.5 * (lo + hi)

    def _segment(self, h: float) -> float:
        r = self.radius
        return r * r * math.acos(-h / r) + h * math.sqrt(r * r - h * h)

    @property
    def volume(self) -> float:
        return self._segment(self.h) * self.length

    def bounds(self):
        return np.array([-self.radius, -self.radius, 0.0]), np.array([self.radius, self.h, self.length])

    def contains(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        return (np.hypot(p[:, 0], p[:, 1]) <= self.radius) & (p[:, 1] <= self.h)

    def sample(self, rng, n: int) -> np.ndarray:
        lo, hi = self.bounds()
        out = np.empty((0, 3))
        while len(out) < n:
            p = lo + rng.random((2 * n + 16, 3)) * (hi - lo)
            out = np.concatenate([out, p[self.contains(p)]])
        return out[:n]


@dataclass
class Segregation:
    revolutions: np.ndarray
    core_ratio: np.ndarray            # r_small / r_large about the bed's centre of mass
    lacey: np.ndarray
    n_small: int
    n_large: int
    positions: np.ndarray = field(repr=False)
    ids: np.ndarray = field(repr=False)


def _measure(sim, ids, radius):
    x = np.asarray(sim.get_positions(), np.float64)
    c = x[:, :2].mean(axis=0)
    d = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
    ratio = float(d[ids == SMALL_ID].mean() / d[ids == LARGE_ID].mean())
    edges = np.sqrt(np.linspace(0.0, (0.7 * radius) ** 2, 7))
    z = np.array([-1.0e3, 1.0e3])
    binning = analysis.LaceyBinning.of_materials(edges, z, ids, (SMALL_ID, LARGE_ID), min_per_bin=20, axis="z",
                                                 origin=(c[0], c[1], 0.0))
    return ratio, binning.index(x).M


def rotating_drum(revolutions: float = 2.0, *, radius: float = 10.0, dt: float = DT, seed: int = 7,
                  threads: int | None = None, samples_per_revolution: int = 2) -> Segregation:
    """Fill, mix and turn the drum; measure the segregation every half revolution."""
    length = 4 * LARGE
    sim = new_simulation(int(6 * radius * radius * length), (-radius - 2.0, -radius - 2.0, 0.0),
                         (radius + 2.0, radius + 2.0, length), threads=threads, periodic=(False, False, True),
                         rolling_friction=0.1)
    b = geom.SceneBuilder()
    root = b.add_leaf("cylinder", [radius, 4.0 * length], rotation=list(qaxis([1, 0, 0], 0.5 * math.pi)))
    wall = add_wall(sim, b, root, invert=True, restitution=BULK_RESTITUTION, friction=WALL_FRICTION)
    for a, b_ in ((SMALL_ID, SMALL_ID), (SMALL_ID, LARGE_ID), (LARGE_ID, LARGE_ID)):
        sim.set_pair_material(a, b_, BULK_RESTITUTION, BULK_FRICTION, 0.1)
    sizes = builders.SizeDistribution.table([0.98 * SMALL, 1.02 * SMALL, 0.98 * LARGE, 1.02 * LARGE],
                                            [0.0, 0.5, 0.5, 1.0], basis="mass")
    region = _DrumFill(radius - 0.5, length, FILL)
    builders.grow_packing(sim, region, 0.5, sizes, seed=seed)
    r = np.asarray(sim.get_radii(), np.float64)
    ids = np.where(2 * r < 0.5 * (SMALL + LARGE), SMALL_ID, LARGE_ID)
    sim.set_material_ids(ids)
    sim.set_inv_mass(((RADIUS / r) ** 3).astype(np.float32))   # one density: unit mass at d = 1
    settle(sim, dt, max_time=20.0, min_time=3.0, speed=0.05)
    omega = math.sqrt(FROUDE * G / radius)
    sim.set_wall_velocity(wall, (0.0, 0.0, 0.0), (0.0, 0.0, omega), (0.0, 0.0, 0.0))
    per_sample = int(round(2 * math.pi / omega / samples_per_revolution / dt))
    revs, ratios, lacey = [0.0], [], []
    ratio, m = _measure(sim, ids, radius)
    ratios.append(ratio), lacey.append(m)
    for k in range(int(round(revolutions * samples_per_revolution))):
        sim.run(per_sample, dt)
        ratio, m = _measure(sim, ids, radius)
        revs.append((k + 1) / samples_per_revolution), ratios.append(ratio), lacey.append(m)
    return Segregation(np.array(revs), np.array(ratios), np.array(lacey), int((ids == SMALL_ID).sum()),
                       int((ids == LARGE_ID).sum()), np.asarray(sim.get_positions()), ids)
