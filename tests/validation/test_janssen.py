"""Case 4: Janssen saturation of the base load in a narrow column (see
peclet.validation.janssen for the law, the source, the protocol and the tolerances).
Reduced size: a column 8 d wide filled to 32 d in batches, the floor lowered slowly after
each batch so that the wall friction is mobilised, as in the experiments; the docs page
runs a wider, taller column."""

import pytest

from peclet.validation import janssen as J

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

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
    assert r.rest_speed <= J.REST_SPEED, r.rest_speed


def test_lowering_the_floor_mobilises_the_wall_friction():
    # Janssen's assumption, which the protocol is there to meet: while the column slides
    # down the wall, the wall's friction force is mu_w times its normal force
    r = column(0.2)
    assert r.wall_mobilisation.mean() >= 0.9, r.wall_mobilisation


def test_saturation_length_scales_as_inverse_wall_friction():
    low, high = column(0.2), column(0.5)
    ratio = low.saturation_length / high.saturation_length
    assert abs(ratio / (0.5 / 0.2) - 1.0) <= J.SCALING_TOL, (low.saturation_length, high.saturation_length)


@pytest.mark.parametrize("mu_w", [0.2, 0.5])
def test_janssen_ratio_in_band(mu_w):
    r = column(mu_w)
    assert J.K_BAND[0] <= r.K <= J.K_BAND[1], (r.saturation_length, r.K)


@pytest.mark.parametrize("mu_w", [0.2, 0.5])
def test_base_load_follows_the_saturating_law(mu_w):
    r = column(mu_w)
    assert r.max_overlap <= 0.01, r.max_overlap
    assert r.fit_rms <= J.FIT_TOL, r.fit_rms


def test_settled_column_presses_with_its_weight():
    # floor plus wall friction carry the weight: the forces balance the bed's weight
    r = column(0.2)
    assert abs(r.weight_check - 1.0) <= 0.03, r.weight_check


def test_settled_column_stays_at_rest():
    r = column(0.2)
    assert r.rest_speed <= J.REST_SPEED, r.rest_speed
