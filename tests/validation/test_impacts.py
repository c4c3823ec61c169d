"""Case 1: single-sphere impacts against the rigid-body impulse solution (see
peclet.validation.impacts for the laws, sources and tolerances)."""

import math

import pytest

from peclet.validation import impacts as I
from peclet.validation._common import DT

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

DTS = [DT, DT / 2]


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_normal_restitution_on_a_wall(e, dt):
    r = I.normal_wall(e, dt)
    assert r["error"] <= I.TOL_VELOCITY, r


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_normal_restitution_between_grains(e, dt):
    r = I.normal_pair(e, dt)
    assert r["error"] <= I.TOL_VELOCITY, r


@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_normal_restitution_on_an_approaching_wall(e):
    # the floor rises at 0.5 to meet a grain falling at 1: transform and velocity both driven
    r = I.normal_wall(e, DT, wall_speed=0.5)
    assert r["error"] <= I.TOL_VELOCITY, r


def _check_oblique(r):
    assert r["velocity_error"] <= I.TOL_VELOCITY, (r["measured"], r["law"])
    assert r["spin_error"] <= I.TOL_SPIN, (r["measured"], r["law"])
    assert r["angle_error_deg"] <= I.TOL_ANGLE_DEG, (r["measured"], r["law"])


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("angle", [10, 30, 45, 60, 70, 80])
def test_oblique_impact_with_tangential_restitution(angle, dt):
    # e = 0.5, mu = 0.3, beta = 0.3: sticking below 50.5 degrees, sliding above
    _check_oblique(I.oblique_wall(angle, 0.5, 0.3, beta=0.3, dt=dt))


def test_regime_change_at_the_critical_angle():
    e, mu, beta = 0.5, 0.3, 0.3
    crit = I.critical_angle_deg(e, mu, beta)   # 50.46 degrees
    below = I.oblique_wall(crit - 1.0, e, mu, beta=beta)
    above = I.oblique_wall(crit + 1.0, e, mu, beta=beta)
    assert below["law"].regime == "sticking" and above["law"].regime == "sliding"
    _check_oblique(below)
    _check_oblique(above)
    # the measured tangential ratio: constant (1 - (2/7)(1 + beta)) below, larger above
    stick_ratio = 1.0 - (2.0 / 7.0) * (1.0 + beta)
    th = math.radians(crit - 1.0)
    assert abs(below["measured"]["vt_out"] / math.sin(th) - stick_ratio) <= I.TOL_VELOCITY / math.sin(th)
    th = math.radians(crit + 1.0)
    assert above["measured"]["vt_out"] / math.sin(th) > stick_ratio + 0.002


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("angle", [10, 30, 45, 55, 60, 70, 80])
def test_oblique_impact_without_tangential_restitution(angle, dt):
    # beta = 0, the default and the bulk cases' setting: sticking below 57.6 degrees
    _check_oblique(I.oblique_wall(angle, 0.5, 0.3, beta=0.0, dt=dt))


@pytest.mark.parametrize("angle", [30, 70])
def test_oblique_impact_on_a_sliding_floor(angle):
    # the same laws in the frame of a floor sliding at 0.7 under the grain
    _check_oblique(I.oblique_wall(angle, 0.5, 0.3, beta=0.3, floor_speed=0.7))


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("mu", [0.1, 0.3, 0.6])
def test_slide_to_roll_five_sevenths(mu, dt):
    r = I.slide_to_roll(mu, v0=1.0, dt=dt)
    assert r["speed_error"] <= I.TOL_VELOCITY, r
    assert r["time_error"] <= I.TOL_SLIP_TIME, r
    assert abs(r["height"] - 0.5) < 1e-3, r        # it stays on the floor


@pytest.mark.parametrize("dt", DTS)
def test_slide_to_roll_on_a_moving_floor(dt):
    # a grain at rest on a floor sliding at U = 1 ends at (2/7) U
    r = I.slide_to_roll(0.3, v0=0.0, dt=dt, floor_speed=1.0)
    assert abs(r["v_law"] - 2.0 / 7.0) < 1e-12
    assert r["speed_error"] <= I.TOL_VELOCITY, r
    assert r["time_error"] <= I.TOL_SLIP_TIME, r
