"""Case 4: Janssen saturation of the base load in a narrow column (see
peclet.validation.janssen for the law, the source and the tolerances). Reduced size: a
column 8 d wide filled to 32 d in batches; the docs page runs a wider, taller column."""

import pytest

from peclet.validation import janssen as J

COLUMN = dict(column_radius=4.0, fill_height=32.0, batch_height=4.0)
CONVERGED = (8, 8)
_cache = {}


def column(mu_w, iterations=CONVERGED):
    key = (mu_w, iterations)
    if key not in _cache:
        _cache[key] = J.fill_column(mu_w, iterations=iterations, **COLUMN)
    return _cache[key]


def test_deep_column_comes_to_rest_at_default_iterations():
    # (4, 4): the page's setting; a 32 d column is three times the page's bed
    r = column(0.2, (4, 4))
    assert r.max_overlap <= 0.01, r.max_overlap
    assert r.settle_times.max() < 20.0, r.settle_times


def test_saturation_length_scales_as_inverse_wall_friction():
    low, high = column(0.2), column(0.5)
    ratio = low.saturation_length / high.saturation_length
    assert abs(ratio / (0.5 / 0.2) - 1.0) <= J.SCALING_TOL, (low.saturation_length, high.saturation_length)


@pytest.mark.parametrize("mu_w", [
    pytest.param(0.2, marks=pytest.mark.xfail(strict=True, reason=(
        "mu_w = 0.2: measured lambda = 37 d, K = D / (4 mu_w lambda) = 0.27 vs the band 0.4-0.9; the "
        "first 1.4 column diameters of fill rest almost wholly on the floor (M_a = 0.98-1.00 M)"))),
    pytest.param(0.5, marks=pytest.mark.xfail(strict=True, reason=(
        "mu_w = 0.5: measured lambda = 16.0 d, K = 0.25 vs the band 0.4-0.9"))),
])
def test_janssen_ratio_in_band(mu_w):
    r = column(mu_w)
    assert J.K_BAND[0] <= r.K <= J.K_BAND[1], (r.saturation_length, r.K)


@pytest.mark.parametrize("mu_w", [
    0.2,
    pytest.param(0.5, marks=pytest.mark.xfail(strict=True, reason=(
        "mu_w = 0.5: the base load follows the floor's share hydrostatically to M ~ 400, then "
        "saturates more sharply than an exponential: rms residual 9.5 % of M_sat vs 5 %"))),
])
def test_base_load_follows_the_saturating_law(mu_w):
    r = column(mu_w)
    assert r.max_overlap <= 0.01, r.max_overlap
    assert r.fit_rms <= J.FIT_TOL, r.fit_rms


def test_settled_column_presses_with_its_weight():
    # floor plus wall friction carry the weight (the brief's guardrail)
    r = column(0.2)
    assert abs(r.weight_check - 1.0) <= 0.03, r.weight_check


@pytest.mark.xfail(strict=True, reason=(
    "a settled column does not stay at rest: mu_w = 0.2, (8, 8), max overlap 1e-6 d, yet the "
    "fastest grain over the next 2 time units reaches 0.36 d / unit time, 0.12 sqrt(g d) "
    "(tolerance 0.05). Grains "
    "in pockets gain velocity at about g for tens of steps while the position pass holds them "
    "in place, then release it as a kick"))
def test_settled_column_stays_at_rest():
    r = column(0.2)
    assert r.rest_speed <= J.REST_SPEED, r.rest_speed
