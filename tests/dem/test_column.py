"""The seed page's stirred column at its Step 7 size, run as the page runs it.

Scene: column radius 10, height 14, impeller tip radius 8 at y = 3, grains of radius 0.4
(2585 of them), 300 settling steps, then half a revolution at omega = 1.5 with both wall
controls driven every step (set_wall_transform for the geometry, set_wall_velocity for
the surface). Sampled every 20 steps.

Torque sign convention: get_wall_torque(wall, centre) is the torque the GRAINS exert ON
the wall. A bed resisting the blades pushes against their motion, so torque_y has the
opposite sign to omega_y and the power the grains deliver to the impeller,
torque_y * omega_y, is negative: the motor drives the grains.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dem_scenes import COLUMN as C
from dem_scenes import G, column_scene, largest_pair_overlap, stir_step

SAMPLE_EVERY = 20
STIR_STEPS = int(0.5 * 2 * math.pi / C.OMEGA / C.DT)


def _sample(sim, w_col, w_imp):
    x = sim.get_positions()
    r = sim.get_radii().astype(np.float64)
    sc = np.asarray(sim.wall_sdf_at(w_col, x), np.float64)
    si = np.asarray(sim.wall_sdf_at(w_imp, x), np.float64)
    return dict(
        min_sdf_col=float(sc.min()), min_sdf_imp=float(si.min()),
        wall_pen=float(max(np.max(r - sc), np.max(r - si), 0.0)),
        pair_overlap=largest_pair_overlap(x, r), reported_overlap=sim.max_overlap(),
        peak_speed=float(np.linalg.norm(sim.get_velocities(), axis=1).max()),
        torque_y=float(sim.get_wall_torque(w_imp, (0.0, 0.0, 0.0))[1]),
    )


@pytest.fixture(scope="module")
def column_run():
    sim, w_col, w_imp = column_scene(threads=1)
    n = sim.num_particles
    settle, still_torque = [], []
    for i in range(C.SETTLE_STEPS):
        sim.step(C.DT)
        if i >= C.SETTLE_STEPS - 50:
            still_torque.append(sim.get_wall_torque(w_imp, (0.0, 0.0, 0.0))[1])
        if i % SAMPLE_EVERY == SAMPLE_EVERY - 1:
            settle.append(_sample(sim, w_col, w_imp))
    settled = _sample(sim, w_col, w_imp)
    stir, theta = [], 0.0
    for i in range(STIR_STEPS):
        theta = stir_step(sim, w_imp, theta)
        if i % SAMPLE_EVERY == 0:
            stir.append(_sample(sim, w_col, w_imp))
    return SimpleNamespace(n=n, settle=settle, settled=settled, stir=stir,
                           still_torque=np.array(still_torque), final=_sample(sim, w_col, w_imp))


def _series(samples, key):
    return np.array([s[key] for s in samples])


def test_scene_is_the_pages(column_run):
    assert column_run.n == 2585, "the reduced column should hold the page's 2585 grains"
    assert STIR_STEPS == 1047


def test_no_grain_outside_column_or_inside_impeller(column_run):
    every = column_run.settle + column_run.stir + [column_run.final]
    col = _series(every, "min_sdf_col")
    imp = _series(every, "min_sdf_imp")
    assert col.min() >= 0.0, f"a grain centre left the column (min SDF {col.min():+.4f})"
    assert imp.min() >= 0.0, f"a grain centre entered the impeller (min SDF {imp.min():+.4f})"
    # and no grain sinks deep into either surface
    pen = _series(column_run.stir, "wall_pen").max()
    assert pen < 0.05 * C.RP, f"deepest wall penetration while stirring {pen:.4f} = {pen / C.RP:.1%} of r"


def test_settled_overlap_below_one_percent(column_run):
    s = column_run.settled
    worst = max(s["pair_overlap"], s["wall_pen"], s["reported_overlap"])
    assert worst < 0.01 * C.RP, (f"settled: grain-grain {s['pair_overlap']:.2e}, wall {s['wall_pen']:.2e}, "
                                 f"max_overlap() {s['reported_overlap']:.2e}; r = {C.RP}")


def test_stirring_overlap_below_five_percent(column_run):
    pair = _series(column_run.stir, "pair_overlap").max()
    reported = _series(column_run.stir, "reported_overlap").max()
    assert max(pair, reported) < 0.05 * C.RP, \
        f"while stirring: grain-grain {pair:.3e} ({pair / C.RP:.2%} of r), max_overlap() {reported:.3e}"


#: the median per-sample peak speed over the tip speed: the measured scatter's band (below)
PEAK_RATIO_BAND = (1.05, 1.23)


def test_median_peak_speed_is_the_tip_speed(column_run):
    """The page's guardrail: the fastest grain of a typical sample moves about as fast as
    the blade tip omega R_IMP, the fastest point of the machine driving it.

    Measured over eight fills of this column (lattice jitter seeds 1-8; the test's is 7):
    1.102 to 1.168, mean 1.138, standard deviation 0.022 (seed 7: 1.137). The band is the
    mean +- 4 standard deviations: a solver that flings grains faster (an energy leak) or
    drags them slower than that fails. Above 1, as the page's full column is (1.08):
    grains leave a turning blade faster than its tip (ISSUES.md).
    """
    tip = C.OMEGA * C.R_IMP
    peaks = _series(column_run.stir, "peak_speed")[1:]
    ratio = float(np.median(peaks) / tip)
    lo, hi = PEAK_RATIO_BAND
    assert lo <= ratio <= hi, (f"median per-sample peak speed / tip speed = {ratio:.3f} "
                               f"(worst sample {peaks.max() / tip:.3f})")


def test_impeller_torque_still_and_turning(column_run):
    weight = column_run.n * 1.0 * G  # unit masses
    scale = weight * C.R_IMP
    still = float(np.mean(column_run.still_torque))
    turning = _series(column_run.stir, "torque_y")[5:]  # after the first ~0.05 revolution
    mean_turning = float(turning.mean())
    assert abs(still) < 0.1 * scale, f"still impeller: torque_y {still:.1f} = {still / scale:.3f} W R_imp"
    assert abs(mean_turning) > 0.3 * scale, f"turning: mean torque_y {mean_turning:.1f} = {mean_turning / scale:.3f} W R_imp"
    assert abs(mean_turning) > 5 * abs(still)
    power = mean_turning * C.OMEGA
    assert power < 0, (f"torque_y {mean_turning:.1f} has the sign of omega {C.OMEGA}: the grains would be "
                       "driving the blades")
    assert (turning * C.OMEGA < 0).mean() > 0.9, "the torque should resist the rotation in nearly every sample"
