"""Mixing indices, flow maps, energies and speeds against hand-computed values."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from peclet import dem
from peclet.dem import analysis as an


# -- indices from counts: every expected value below is worked by hand ----------------------

def test_lacey_three_bins_by_hand():
    # x = (1/2, 1/4, 1/2), p = 5/12: deviations (1, -2, 1)/12, s^2 = (6/144)/2 = 1/48;
    # s0^2 = 35/144, n_bar = 4, sr^2 = 35/576: M = (32/144) / (105/576) = 128/105
    assert an.lacey_index([2, 4, 6], [1, 1, 3], 5 / 12) == pytest.approx(128 / 105, rel=1e-12)


def test_ashton_valentin_and_rsd_three_bins_by_hand():
    # ln(s0^2 / s^2) = ln(35/144 * 48) = ln(35/3); ln(s0^2 / sr^2) = ln 4
    assert an.ashton_valentin_index([2, 4, 6], [1, 1, 3], 5 / 12) == pytest.approx(
        math.log(35 / 3) / math.log(4), rel=1e-12)
    # s = sqrt(1/48), mean x = 5/12: RSD = (12/5)/sqrt(48) = sqrt(3)/5
    assert an.relative_standard_deviation([2, 4, 6], [1, 1, 3]) == pytest.approx(math.sqrt(3) / 5, rel=1e-12)


def test_segregated_four_bins_by_hand():
    # pure bins x = (1, 1, 0, 0), n = 10: s^2 = 1/3, s0^2 = 1/4, sr^2 = 1/40 -> M = -10/27
    assert an.lacey_index([10] * 4, [10, 10, 0, 0], 0.5) == pytest.approx(-10 / 27, rel=1e-12)


def test_uniform_bins_by_hand():
    # every bin exactly at p: s^2 = 0, so M = s0^2 / (s0^2 - s0^2/n) = 1 / (1 - 1/10)
    assert an.lacey_index([10] * 5, [5] * 5, 0.5) == pytest.approx(10 / 9, rel=1e-12)
    assert an.ashton_valentin_index([10] * 5, [5] * 5, 0.5) == math.inf
    assert an.relative_standard_deviation([10] * 5, [5] * 5) == 0.0


def test_sparse_bins_are_left_out():
    full = an.lacey_index([2, 4, 6], [1, 1, 3], 5 / 12)
    assert an.lacey_index([2, 4, 6, 1], [1, 1, 3, 1], 5 / 12, min_per_bin=2) == full


@pytest.mark.parametrize("counts, tracer, p", [([5], [2], 0.4), ([5, 5], [2, 6], 0.4), ([5, 5], [2, 3], 1.0)])
def test_bad_counts_are_refused(counts, tracer, p):
    with pytest.raises(ValueError):
        an.lacey_index(counts, tracer, p)


# -- the fixed binning ------------------------------------------------------------------------

def test_binning_assigns_hand_placed_grains():
    # r edges (0, 1, 2), y edges (0, 1, 2): bin = i_r * 2 + i_y
    pos = np.array([[0.5, 0.5, 0.0],    # r 0.5, y 0.5 -> (0, 0) = 0
                    [0.0, 1.5, 1.5],    # r 1.5, y 1.5 -> (1, 1) = 3
                    [0.0, 0.2, 1.0],    # r 1.0 (an edge: the upper bin), y 0.2 -> (1, 0) = 2
                    [3.0, 9.0, 0.0],    # beyond both outer edges: clipped to (1, 1) = 3
                    [0.1, -1.0, 0.0]])  # below the first y edge: clipped to (0, 0) = 0
    b = an.LaceyBinning([0, 1, 2], [0, 1, 2], np.array([True, False, True, False, True]), min_per_bin=1)
    np.testing.assert_array_equal(b.assign(pos), [0, 3, 2, 3, 0])
    n, k = b.counts(pos)
    np.testing.assert_array_equal(n, [[2, 0], [1, 2]])
    np.testing.assert_array_equal(k, [[2, 0], [1, 0]])


def test_equal_area_edges_like_the_page():
    ref = np.array([[0.0, 1.0, 0.0], [1.0, 3.0, 0.0]])
    b = an.LaceyBinning.equal_area(ref, np.array([True, False]), radius=2.0, n_r=2, n_y=2, min_per_bin=1)
    np.testing.assert_allclose(b.r_edges, [0.0, math.sqrt(2.0), 2.0])
    np.testing.assert_allclose(b.y_edges, [1.0 - 1e-6, 2.0, 3.0 + 1e-6])


def _grid_bed(n_r=5, n_y=8, per_bin=40):
    """Grains spread evenly over equal-area annuli (radius 1) and unit y slices."""
    rng = np.random.default_rng(0)
    pts = []
    edges = np.sqrt(np.linspace(0, 1, n_r + 1))
    for i in range(n_r):
        for j in range(n_y):
            r = rng.uniform(edges[i] + 1e-3, edges[i + 1] - 1e-3, per_bin)
            th = rng.uniform(0, 2 * np.pi, per_bin)
            y = rng.uniform(j + 1e-3, j + 1 - 1e-3, per_bin)
            pts.append(np.column_stack([r * np.cos(th), y, r * np.sin(th)]))
    return np.concatenate(pts), edges, np.arange(n_y + 1, dtype=float)


def test_fully_segregated_bed_gives_the_closed_form_near_zero():
    pos, re, ye = _grid_bed()
    tracer = pos[:, 1] < 4.0          # lower half: every bin pure
    b = an.LaceyBinning(re, ye, tracer, min_per_bin=10)
    M, bins, n_bar = b.index(pos)
    B, n = 40, 40
    assert (bins, n_bar) == (B, n)
    # pure bins, half of them tracer: s^2 = s0^2 B/(B-1) -> M = -(1/(B-1)) / (1 - 1/n)
    assert M == pytest.approx(-(1 / (B - 1)) / (1 - 1 / n), rel=1e-12)
    assert abs(M) < 0.03


def test_binomially_random_bed_gives_one():
    # 40 bins x 500 grains, tracer drawn with p = 1/2: E[s^2] = sr^2 and sd(s^2) / sr^2 =
    # sqrt(2/(B-1)) = 0.23, so sd(M) = 0.23 / (n - 1) = 4.5e-4 (Lacey) and
    # 0.23 / ln(n) = 0.036 (Ashton-Valentin). Tolerances: about 5 sd.
    pos, re, ye = _grid_bed(per_bin=500)
    tracer = np.random.default_rng(11).random(len(pos)) < 0.5
    b = an.LaceyBinning(re, ye, tracer, min_per_bin=50)
    assert b.index(pos).M == pytest.approx(1.0, abs=2.5e-3)
    assert b.ashton_valentin(pos).M == pytest.approx(1.0, abs=0.2)
    # RSD of binomial bins: sqrt(p(1-p)/n)/p = sqrt(1/500) = 0.0447, sd about 11%
    assert b.rsd(pos) == pytest.approx(math.sqrt(1 / 500), rel=0.35)


def test_binning_refuses_bad_input():
    with pytest.raises(TypeError):
        an.LaceyBinning([0, 1], [0, 1], np.array([1, 0]))
    with pytest.raises(ValueError):
        an.LaceyBinning([0, 1], [0, 1], np.array([True, True]))
    with pytest.raises(ValueError):
        an.LaceyBinning([1, 0], [0, 1], np.array([True, False]))
    b = an.LaceyBinning([0, 1], [0, 1], np.array([True, False]), min_per_bin=1)
    with pytest.raises(ValueError):
        b.assign(np.zeros((3, 3)))


# -- the meridional map -------------------------------------------------------------------------

def test_meridional_map_of_rigid_rotation_plus_radial_and_axial_flow():
    # v = w e_y x x + c e_r + u e_y: u_theta = w r, u_r = c, u_y = u in every cell
    rng = np.random.default_rng(1)
    n = 4000
    r = rng.uniform(0.05, 2.0, n)
    th = rng.uniform(0, 2 * np.pi, n)
    y = rng.uniform(0.0, 3.0, n)
    pos = np.column_stack([r * np.cos(th), y, r * np.sin(th)])
    w, c, u = 1.5, 0.25, -0.5
    e_r = np.column_stack([np.cos(th), np.zeros(n), np.sin(th)])
    vel = w * np.cross([0.0, 1.0, 0.0], pos) + c * e_r + u * np.array([0.0, 1.0, 0.0])
    m = an.meridional_average(pos, vel, [0.0, 1.0, 2.0], [0.0, 1.5, 3.0])
    assert m.counts.sum() == n
    np.testing.assert_allclose(m.u_r, c, atol=1e-12)
    np.testing.assert_allclose(m.u_y, u, atol=1e-12)
    # mean of w r over a cell: w * (mean r of its grains)
    for i, (lo, hi) in enumerate([(0.0, 1.0), (1.0, 2.0)]):
        for j, (ylo, yhi) in enumerate([(0.0, 1.5), (1.5, 3.0)]):
            sel = (r >= lo) & (r < hi) & (y >= ylo) & (y <= yhi)
            assert m.counts[i, j] == sel.sum()
            assert m.u_theta[i, j] == pytest.approx(w * r[sel].mean(), rel=1e-12)
    np.testing.assert_allclose(m.r_centres, [0.5, 1.5])
    np.testing.assert_allclose(m.y_centres, [0.75, 2.25])


def test_meridional_map_by_hand_and_sparse_cells():
    pos = np.array([[1.0, 0.5, 0.0], [0.0, 0.5, -1.0], [3.0, 0.5, 0.0]])
    vel = np.array([[2.0, 1.0, 0.0],     # r along +x: u_r = 2, u_y = 1
                    [0.0, 3.0, -4.0],    # r along -z: u_r = 4, u_y = 3
                    [9.0, 9.0, 9.0]])    # outside the grid: left out
    m = an.meridional_average(pos, vel, [0.0, 2.0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(m.counts, [[2, 0]])
    assert m.u_r[0, 0] == pytest.approx(3.0) and m.u_y[0, 0] == pytest.approx(2.0)
    assert np.isnan(m.u_r[0, 1])
    sparse = an.meridional_average(pos, vel, [0.0, 2.0], [0.0, 1.0, 2.0], min_count=3)
    assert np.isnan(sparse.u_r).all()


# -- energy and speeds -----------------------------------------------------------------------------

def test_kinetic_energy_by_hand():
    e = an.kinetic_energy(velocities=[[3.0, 4.0, 0.0], [1.0, 0.0, 0.0], [7.0, 7.0, 7.0]],
                          inv_mass=[0.5, 1.0, 0.0],                   # the last is kinematic
                          angular_velocities=[[0.0, 0.0, 2.0], [1.0, 1.0, 0.0], [5.0, 0, 0]],
                          inv_inertia=[0.25, 2.0, 0.0])
    assert e.translational == pytest.approx(0.5 * 2 * 25 + 0.5 * 1 * 1)       # 25.5
    assert e.rotational == pytest.approx(0.5 * 4 * 4 + 0.5 * 0.5 * 2)          # 8.5
    assert e.total == pytest.approx(34.0)


def test_kinetic_energy_of_a_simulation_uses_its_masses_and_inertia():
    sim = dem.Simulation(4)
    sim.set_sphere_shape(1.0)
    sim.set_global_scale(0.4)
    sim.set_positions([[0, 0, 0], [2, 0, 0]])
    sim.set_inv_mass([0.5, 1.0])
    sim.set_velocities([[1.0, 0, 0], [0, 2.0, 0]])
    sim.set_angular_velocities([[0, 0, 10.0], [0, 0, 0]])
    e = an.kinetic_energy(sim)
    assert e.translational == pytest.approx(0.5 * 2 * 1 + 0.5 * 1 * 4)
    # solid sphere of radius 0.4 and mass 2: I = 2/5 * 2 * 0.16 = 0.128
    assert e.rotational == pytest.approx(0.5 * 0.128 * 100, rel=1e-6)


def test_peak_speed_and_summary():
    assert an.peak_speed([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]]) == 5.0
    assert an.peak_speed(np.zeros((0, 3))) == 0.0
    s = an.peak_speed_summary([0.0, 10.0, 30.0, 12.0, 11.0], reference=10.0, skip=1)
    assert (s.peak, s.median) == (30.0, 11.5)
    assert (s.peak_ratio, s.median_ratio) == (3.0, 1.15)
    assert math.isnan(an.peak_speed_summary([1.0]).median_ratio)


# -- the wall-load recorder's arithmetic -----------------------------------------------------

class _FakeSim:
    """Loads fixed by hand: the recorder must only combine them."""

    time = 0.5

    def get_wall_velocity(self, wall):
        return (0.0, 0.0, 0.0), (0.0, 1.5, 0.0), (1.0, 0.0, 0.0)

    def get_wall_force(self, wall):
        return (1.0, 2.0, 3.0)

    def get_wall_torque(self, wall, center):
        assert center == (1.0, 0.0, 0.0)
        return (0.5, -2.0, 0.0)


def test_wall_load_recorder_power_convention():
    rec = an.WallLoadRecorder(_FakeSim(), 0)
    rec.sample(7)
    rec(None, 8)
    np.testing.assert_array_equal(rec.axis, [0.0, 1.0, 0.0])   # from the wall's ang_vel
    np.testing.assert_array_equal(rec.steps, [7, 8])
    np.testing.assert_array_equal(rec.axial_torque, [-2.0, -2.0])
    # motor power = -(torque on the wall) . omega = -(-2 * 1.5) = 3
    np.testing.assert_array_equal(rec.power, [3.0, 3.0])
    # a scalar omega about an explicit axis, or a callable of time, give the same
    rec2 = an.WallLoadRecorder(_FakeSim(), 0, axis=(0, 2, 0), omega=lambda t: 3.0 * t)
    rec2.sample()
    assert rec2.power[0] == pytest.approx(3.0)
    assert rec2.as_dict()["force"].shape == (1, 3)


def test_binning_reproduces_the_pages_lacey_function():
    # the page's Step 3, spelled out independently: equal-area annuli x equal y slices,
    # out-of-range grains clipped into the edge bins, bins under min_per_bin dropped
    rng = np.random.default_rng(4)
    n = 3000
    r = 5.0 * np.sqrt(rng.random(n))
    th = rng.uniform(0, 2 * np.pi, n)
    Q0 = np.column_stack([r * np.cos(th), rng.uniform(0.4, 6.0, n), r * np.sin(th)])
    tracer = Q0[:, 1] < np.median(Q0[:, 1])
    NR, NY, R = 5, 8, 5.0
    r_edges = np.sqrt(np.linspace(0, R ** 2, NR + 1))
    y_edges = np.linspace(Q0[:, 1].min() - 1e-6, Q0[:, 1].max() + 1e-6, NY + 1)
    p = tracer.mean()

    def page_lacey(Q, min_per_bin=50):
        rr = np.hypot(Q[:, 0], Q[:, 2])
        b = (np.clip(np.digitize(rr, r_edges) - 1, 0, NR - 1) * NY
             + np.clip(np.digitize(Q[:, 1], y_edges) - 1, 0, NY - 1))
        cnt = np.bincount(b, minlength=NR * NY)
        k = np.bincount(b, weights=tracer.astype(float), minlength=NR * NY)
        ok = cnt >= min_per_bin
        x = k[ok] / cnt[ok]
        s0 = p * (1 - p)
        return (s0 - x.var(ddof=1)) / (s0 - s0 / cnt[ok].mean()), int(ok.sum()), float(cnt[ok].mean())

    binning = an.LaceyBinning.equal_area(Q0, tracer, R, NR, NY, min_per_bin=50)
    stirred = Q0 + rng.normal(0, 1.5, Q0.shape)          # some grains leave the edges
    for Q in (Q0, stirred):
        want = page_lacey(Q)
        got = binning.index(Q)
        assert got.M == pytest.approx(want[0], rel=1e-12, abs=1e-12)
        assert (got.bins, got.mean_count) == (want[1], pytest.approx(want[2]))


def test_analysis_is_an_attribute_of_peclet_dem():
    # in a fresh interpreter: here other tests have imported the submodule already
    code = "import peclet.dem as d; print(d.analysis.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "peclet.dem.analysis"


def test_kinetic_energy_uses_a_user_set_inertia():
    sim = dem.Simulation(2)
    sim.set_sphere_shape(0.4)
    sim.set_positions([[0, 0, 0], [2, 0, 0]])
    sim.set_angular_velocities([[0, 0, 10.0], [0, 3.0, 0]])
    sim.set_inv_inertia([4.0, 0.5])      # I = 0.25 and 2, not the solid sphere's 0.064
    assert an.kinetic_energy(sim).rotational == pytest.approx(0.5 * 0.25 * 100 + 0.5 * 2.0 * 9, rel=1e-6)
