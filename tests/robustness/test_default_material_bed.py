"""The seed page's first failure must not happen here (issue 8, part 5).

The page warns: with dem's default body-body material (frictionless, e = 0) a deep bed
behaves like a liquid, the position solve could not hold its hydrostatic load, and the
first version of the page lost grains through the floor (centres 1.7 radii below it)
with peak speeds four to six times the blade tip's.

Here the page's Step 7 column (radius 10, height 14, impeller tip radius 8 at y = 3,
grains of radius 0.4) is filled to y = 8 (3810 grains, about 10 layers) and run with the
DEFAULT material, never calling set_material_params: 300 settling steps, then half a
revolution of the impeller with both wall controls driven. Every 20 steps every grain
centre must be inside the column and outside the impeller by about a radius (the floor
included), the peak speed must stay near the blade tip's while stirring and below a
free fall from the top of the fill while settling.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robust_scenes import OMEGA, R_IMP, RP, column_sim, lattice_fill, stir

DT = 2e-3
SETTLE = 300
STIR = int(0.5 * 2 * math.pi / OMEGA / DT)  # half a revolution: 1047 steps
EVERY = 20
FILL_TOP = 8.0


def _sample(sim, w_col, w_imp):
    x = sim.get_positions()
    return dict(col=float(sim.wall_sdf_at(w_col, x).min()), imp=float(sim.wall_sdf_at(w_imp, x).min()),
                floor=float(x[:, 1].min()), speed=float(np.linalg.norm(sim.get_velocities(), axis=1).max()),
                n=len(x))


@pytest.fixture(scope="module")
def bed():
    sim, w_col, w_imp = column_sim(capacity=8000)  # material=None: the default is kept
    material = sim.get_material_params()
    P = lattice_fill(sim, w_imp, FILL_TOP)
    settle, stirring = [], []
    for i in range(SETTLE):
        sim.step(DT)
        if i % EVERY == EVERY - 1:
            settle.append(_sample(sim, w_col, w_imp))
    theta = 0.0
    for i in range(STIR):
        theta = stir(sim, w_imp, theta, DT)
        if i % EVERY == 0:
            stirring.append(_sample(sim, w_col, w_imp))
    return SimpleNamespace(material=material, n=len(P), settle=settle, stir=stirring,
                           top=float(sim.get_positions()[:, 1].max()), overlap=sim.max_overlap())


def _worst(samples, key):
    return min(s[key] for s in samples)


@pytest.mark.slow
def test_the_material_is_the_default_and_the_bed_is_deep(bed):
    assert bed.material == (0.0, 0.0, 0.0)
    assert bed.n == 3810
    assert bed.top > 6.0, "the bed should be about ten grain layers deep"


@pytest.mark.parametrize("phase", ["settle", "stir"])
def test_every_grain_stays_inside_the_column(phase, bed):
    samples = getattr(bed, phase)
    assert all(s["n"] == bed.n for s in samples)
    assert _worst(samples, "col") >= 0.0, "a grain centre went through the column wall"
    assert _worst(samples, "col") >= 0.9 * RP, f"a grain sank {RP - _worst(samples, 'col'):.3f} into the column"
    assert _worst(samples, "floor") >= 0.9 * RP, f"a grain sank into the floor (lowest centre y = " \
                                                 f"{_worst(samples, 'floor'):.3f}, radius {RP})"


def test_no_grain_enters_the_impeller(bed):
    assert _worst(bed.settle + bed.stir, "imp") >= 0.9 * RP


def test_speeds_stay_near_the_blade_tip(bed):
    tip = OMEGA * R_IMP
    peaks = np.array([s["speed"] for s in bed.stir])
    assert np.median(peaks) <= 1.5 * tip, f"median peak speed {np.median(peaks):.2f} vs tip {tip:.2f}"
    assert peaks.max() <= 3.0 * tip, f"peak speed {peaks.max():.2f} vs tip {tip:.2f}"
    # settling: nothing faster than a free fall from the top of the fill to the floor
    fall = math.sqrt(2.0 * 9.81 * FILL_TOP)
    assert max(s["speed"] for s in bed.settle) <= fall, "settling grains outran a free fall"


def test_overlap_stays_small(bed):
    assert bed.overlap < 0.05 * RP
