"""Bed preparation: size distributions, a packing grown in place, grains poured in over time.

Independent values: scipy's lognormal and a direct count of the samples against the
given sieve table; the packing fraction of the grown bed measured by Monte Carlo points
in its interior (not from the radii the generator chose); the pour's insertion count
against rate times time; overlaps of inserted grains against a k-d tree of all grains.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from peclet import builders, dem

SizeDistribution = builders.SizeDistribution


def test_lognormal_by_number_is_scipys_lognormal():
    d = SizeDistribution.lognormal(0.8, 0.25).sample(5000, np.random.default_rng(1))
    assert stats.kstest(d, stats.lognorm(s=0.25, scale=0.8).cdf).pvalue > 0.01


def test_lognormal_by_mass_has_its_mass_median():
    d = SizeDistribution.lognormal(0.8, 0.25, basis="mass").sample(40000, np.random.default_rng(2))
    order = np.argsort(d)
    mass = np.cumsum(d[order] ** 3) / (d ** 3).sum()
    assert d[order][np.searchsorted(mass, 0.5)] == pytest.approx(0.8, rel=0.02)
    clipped = SizeDistribution.lognormal(0.8, 0.25, clip=(0.6, 1.0)).sample(2000, np.random.default_rng(3))
    assert clipped.min() >= 0.6 and clipped.max() <= 1.0


@pytest.mark.parametrize("basis", ["mass", "number"])
def test_a_sieve_table_is_drawn_with_its_fractions(basis):
    sizes, finer = [0.5, 0.7, 1.0, 1.6], [0.0, 0.2, 0.7, 1.0]
    d = SizeDistribution.table(sizes, finer, basis=basis).sample(60000, np.random.default_rng(4))
    weight = d ** 3 if basis == "mass" else np.ones_like(d)
    got = [float(weight[d <= s].sum() / weight.sum()) for s in sizes]
    np.testing.assert_allclose(got, finer, atol=0.01)


@pytest.mark.parametrize("table, match", [
    (([0.5, 0.4], [0.0, 1.0]), "strictly increasing"),
    (([0.5, 0.7], [0.1, 1.0]), "rise from 0 to 1"),
    (([0.5, 0.7, 0.9], [0.0, 1.0]), "one cumulative fraction each"),
])
def test_bad_tables_are_refused(table, match):
    with pytest.raises(ValueError, match=match):
        SizeDistribution.table(*table)


def _box_container(sim, half, height):
    b = builders.geom.SceneBuilder()
    box = b.add_leaf("box", [half, 0.5 * height, half], translation=[0.0, 0.5 * height, 0.0])
    ni, nr, _, _ = b.encode()
    return sim.add_analytic_wall(np.asarray(ni, np.int32), np.asarray(nr, np.float32), box, True, 0.2, 0.5)


def _overlap_and_packing(x, r, box, rng, points=60000, cell=None):
    """The largest overlap (k-d tree over all pairs) and the packing fraction of `box`
    measured by random points (a point is solid if it lies in a grain); `cell` is the
    periodic box (lo, hi) if the domain is periodic."""
    size = None
    if cell is not None:
        size = np.asarray(cell[1], float) - np.asarray(cell[0], float)
        x = np.mod(x - cell[0], size)
        x[x >= size] = 0.0
    tree = cKDTree(x, boxsize=size)
    pairs = tree.query_pairs(2 * r.max(), output_type="ndarray")
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    if size is not None:
        d -= size * np.round(d / size)
    overlap = float((r[pairs[:, 0]] + r[pairs[:, 1]] - np.linalg.norm(d, axis=1)).max())
    pts = box.sample(rng, points)
    if size is not None:
        pts = np.mod(pts - cell[0], size)
    dist, k = tree.query(pts, k=8)
    return overlap, float((dist < r[k]).any(axis=1).mean())


def test_grow_packing_reaches_the_packing_fraction_without_overlaps():
    # a periodic box: no wall orders the grains, so any part of it holds the packing
    # fraction asked for
    side, phi = 8.0, 0.58
    sim = dem.Simulation(12000)
    sim.set_domain((0, 0, 0), (side, side, side))
    sim.enable_periodicity(True, True, True)
    region = builders.BoxRegion((0, 0, 0), (side, side, side))
    sizes = SizeDistribution.table([0.35, 0.45, 0.6], [0.0, 0.5, 1.0], basis="mass")
    pk = builders.grow_packing(sim, region, phi, sizes, seed=2)
    x, r = sim.get_positions().astype(np.float64), sim.get_radii().astype(np.float64)
    assert len(pk.indices) == sim.num_particles > 2000
    cell = ((0, 0, 0), (side, side, side))
    overlap, measured = _overlap_and_packing(x, r, region, np.random.default_rng(0), cell=cell)
    assert overlap < 2e-3 * r.min()
    assert measured == pytest.approx(phi, abs=0.01)
    core = builders.BoxRegion((2.0, 2.0, 2.0), (6.0, 6.0, 6.0))
    assert _overlap_and_packing(x, r, core, np.random.default_rng(1), cell=cell)[1] == pytest.approx(phi, abs=0.02)
    # the radii are the table's
    w = (2 * r) ** 3
    assert float(w[2 * r <= 0.45].sum() / w.sum()) == pytest.approx(0.5, abs=0.03)


def test_grow_packing_fills_a_container_inside_its_walls():
    sim = dem.Simulation(10000)
    sim.set_domain((-5, -1, -5), (5, 12, 5))
    half, height, phi = 4.0, 8.0, 0.55
    _box_container(sim, half, height)
    region = builders.BoxRegion((-half, 0.0, -half), (half, height, half))
    pk = builders.grow_packing(sim, region, phi, SizeDistribution.lognormal(0.5, 0.1), seed=3)
    x, r = sim.get_positions().astype(np.float64), sim.get_radii().astype(np.float64)
    lo, hi = region.bounds()
    slack = 2e-3 * r[:, None]
    assert ((x - r[:, None] >= lo - slack) & (x + r[:, None] <= hi + slack)).all()   # inside the walls
    overlap, measured = _overlap_and_packing(x, r, region, np.random.default_rng(0))
    assert overlap < 2e-3 * r.min()
    assert measured == pytest.approx(phi, abs=0.01)
    assert pk.packing_fraction == pytest.approx(phi, abs=0.005)


def test_grow_packing_refuses_a_packing_too_dense_to_grow():
    sim = dem.Simulation(3000)
    sim.set_domain((-5, -1, -5), (5, 12, 5))
    sim.enable_periodicity(True, False, True)
    with pytest.raises(ValueError, match="packing_fraction must be in"):
        builders.grow_packing(sim, builders.BoxRegion((-5, 0, -5), (5, 5, 5)), 0.8, SizeDistribution.mono(0.5))


def _column(capacity):
    sim = dem.Simulation(capacity)
    sim.set_domain((-5, -1, -5), (5, 30, 5))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_material_params(0.2, 0.0, 0.5)
    builders.column(4.0, 28.0).add_to(sim, 0.2, 0.5)
    return sim


def test_pour_inserts_at_its_rate_without_overlaps_from_its_size_distribution():
    sim = _column(3000)
    sizes = SizeDistribution.lognormal(0.6, 0.15, clip=(0.4, 0.9))
    region = builders.CylinderRegion(3.5, 18.0, 26.0)
    worst = []

    def check(s, idx):
        x, r = s.get_positions().astype(np.float64), s.get_radii().astype(np.float64)
        tree = cKDTree(x)
        for i in idx:
            j = np.array(tree.query_ball_point(x[i], r[i] + r.max()))
            j = j[j != i]
            if len(j):
                worst.append(float((np.linalg.norm(x[j] - x[i], axis=1) - r[j] - r[i]).min()))

    rate, duration, dt = 600.0, 1.0, 2e-3
    res = builders.pour(sim, region, rate, sizes, duration=duration, dt=dt, insert_every=0.1,
                        velocity=(0.0, -1.0, 0.0), material=0, callback=check)
    assert res.duration == pytest.approx(duration, abs=1e-9)
    assert len(res.indices) + res.not_inserted == pytest.approx(rate * res.duration, abs=1)
    assert res.not_inserted == 0
    assert min(worst) >= -1e-5
    d = 2 * sim.get_radii()[res.indices].astype(np.float64)
    ref = stats.truncnorm((math.log(0.4) - math.log(0.6)) / 0.15, (math.log(0.9) - math.log(0.6)) / 0.15,
                          loc=math.log(0.6), scale=0.15)
    assert stats.kstest(np.log(d), ref.cdf).pvalue > 0.01


def test_pour_stops_at_its_count_with_grains_of_its_material():
    sim = _column(600)
    sim.set_pair_material(0, 3, 0.2, 0.5)
    res = builders.pour(sim, builders.CylinderRegion(3.5, 18.0, 26.0), 800.0, SizeDistribution.mono(0.6),
                        count=250, dt=2e-3, material=3, density=2.0)
    assert len(res.indices) == 250 == sim.num_particles
    assert (sim.get_material_ids() == 3).all()
    np.testing.assert_allclose(sim.get_inv_mass(), 1.0 / (2.0 * 4 / 3 * math.pi * 0.3 ** 3), rtol=1e-6)
    with pytest.raises(TypeError, match="count= or duration="):
        builders.pour(sim, builders.CylinderRegion(3.5, 18.0, 26.0), 10.0, SizeDistribution.mono(0.6), dt=2e-3)
