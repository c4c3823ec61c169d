"""Case 3: angle of repose of a lifted-cylinder heap (see peclet.validation.repose for
what is published, the set-up and the bands). Reduced size: a tube of radius 7 d filled
14 d deep (about 2 000 grains); the docs page runs larger heaps and more frictions."""

import pytest

from peclet.validation import repose as R
from peclet.validation._common import DT

_cache = {}


def heap(mu, mu_r, dt=DT, seed=3):
    key = (mu, mu_r, dt, seed)
    if key not in _cache:
        _cache[key] = R.lifted_cylinder(mu, mu_r, dt=dt, seed=seed)
    return _cache[key]


@pytest.mark.xfail(strict=True, reason=(
    "mu = 0.5, mu_r = 0: measured 16.9 +- 2.5 deg at dt and 17.3 +- 2.4 at dt/2 (mean +- sector "
    "std, 1 962 grains) vs the published 20-25 deg (band with the fit uncertainty: 18-27)"))
def test_no_rolling_resistance_gives_a_low_angle():
    h = heap(0.5, 0.0)
    lo, hi = R.NO_ROLLING_BAND
    assert lo <= h.angle_deg <= hi, (h.angle_deg, h.angle_std)


def test_angle_rises_with_rolling_resistance():
    a0, a1 = heap(0.5, 0.0).angle_deg, heap(0.5, 0.1).angle_deg
    assert a1 - a0 >= R.MIN_RISE_ROLLING, (a0, a1)


def test_angle_rises_with_sliding_friction():
    # with rolling resistance, so that sliding friction is what holds the slope
    a_low, a_high = heap(0.2, 0.1).angle_deg, heap(0.5, 0.1).angle_deg
    assert a_high > a_low, (a_low, a_high)


def test_angle_converged_in_dt():
    # two heaps (two seeds) at each step: one small heap scatters by about the tolerance
    a = [heap(0.5, 0.1, seed=s).angle_deg for s in (3, 4)]
    b = [heap(0.5, 0.1, DT / 2, seed=s).angle_deg for s in (3, 4)]
    assert abs(sum(a) / 2 - sum(b) / 2) <= R.DT_TOL, (a, b)
