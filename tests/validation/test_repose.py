"""Case 3: angle of repose of a lifted-cylinder heap (see peclet.validation.repose for
what is published, the set-up and the bands). Reduced size: a tube of radius 7 d filled
14 d deep (about 2 000 grains); the docs page runs larger heaps and more frictions."""

import math

import numpy as np
import pytest

from peclet.core import geom
from peclet.validation import repose as R
from peclet.validation._common import DT, ITERATIONS, RADIUS, add_wall, new_simulation, set_grains, side_by_side

# the heaps (the published case at reduced size) are the slow tier (`pytest -m "not slow"`
# leaves them out); the grain in a groove, one grain and its closed forms, is not
heap_test = pytest.mark.slow

MANY_SWEEPS = (32, 32)
SLIDING_SEEDS = range(3, 15)
#: every heap this module reads, (mu, mu_r, dt, seed, sweeps), the longest first
HEAPS = [(0.5, 0.1, DT / 2, 3, ITERATIONS), (0.5, 0.1, DT / 2, 4, ITERATIONS),
         (0.5, 0.0, DT, 3, MANY_SWEEPS), (0.5, 0.0, DT, 4, MANY_SWEEPS),
         (0.5, 0.0, DT, 3, ITERATIONS), (0.5, 0.0, DT, 4, ITERATIONS),
         *[(mu, 0.1, DT, s, ITERATIONS) for s in SLIDING_SEEDS for mu in (0.2, 0.5)]]
_cache = {}


def heap(mu, mu_r, dt=DT, seed=3, iterations=ITERATIONS):
    """One of HEAPS; the first call makes them all, side by side on the cores."""
    if not _cache:
        made = side_by_side(R.lifted_cylinder, [dict(friction=mu, rolling=mu_r, dt=dt, seed=seed, iterations=it)
                                                for mu, mu_r, dt, seed, it in HEAPS])
        _cache.update(zip(HEAPS, made))
    return _cache[(mu, mu_r, dt, seed, iterations)]


@heap_test
@pytest.mark.xfail(strict=True, reason=(
    "mu = 0.5, mu_r = 0: measured 16.9 +- 2.5 deg (mean +- sector std, 1 962 grains; over seeds "
    "3-8 17.0 +- 0.6, standard error) vs theta_r = 19.3 deg of Silbert et al. (2001), band "
    "17.3-21.3. Not the solver's friction: 16 and 32 sweeps give 17.8 +- 0.4 and 16.8 +- 0.4 "
    "over the same seeds, dt/2 and dt/4 17.5 and 18.1 (seeds 3, 4), and a grain in a V-groove "
    "follows its closed forms"))
def test_no_rolling_resistance_angle_matches_the_incline_angle_of_repose():
    h = heap(0.5, 0.0)
    lo, hi = R.NO_ROLLING_BAND
    assert lo <= h.angle_deg <= hi, (h.angle_deg, h.angle_std)


@heap_test
def test_no_rolling_resistance_angle_does_not_depend_on_the_sweeps():
    # an under-resolved friction network would let the heap slump further at few sweeps;
    # seeds 3, 4: the mean change from 4 to 32 sweeps must stay within the dt tolerance
    change = [heap(0.5, 0.0, seed=s, iterations=MANY_SWEEPS).angle_deg - heap(0.5, 0.0, seed=s).angle_deg
              for s in (3, 4)]
    assert abs(sum(change) / 2) <= R.DT_TOL, change


def groove_acceleration(mu, tilt_deg, half_angle_deg=30.0, dt=DT, time=1.0):
    """A grain in a V-groove of two flat walls, each normal half_angle from the vertical,
    with gravity tilted along the groove by tilt: its acceleration along the groove."""
    tilt, half = math.radians(tilt_deg), math.radians(half_angle_deg)
    sim = new_simulation(1, (-3.0, -3.0, -3.0), (3.0, 3.0, 30.0), friction=mu, restitution=0.0)
    sim.set_gravity(0.0, -math.cos(tilt), math.sin(tilt))
    for side in (1.0, -1.0):
        b = geom.SceneBuilder()
        plane = b.add_leaf("half_space", [side * math.sin(half), math.cos(half), 0.0, 0.0])
        add_wall(sim, b, plane, invert=False, restitution=0.0, friction=mu)
    set_grains(sim, np.array([[0.0, RADIUS / math.cos(half), 0.0]]))
    steps = int(round(time / dt))
    sim.run(steps, dt)
    return float(np.asarray(sim.get_velocities())[0, 2]) / (steps * dt)


@pytest.mark.parametrize("mu, tilt_deg", [(0.5, 20.0), (0.1, 15.0), (0.1, 22.0), (0.05, 20.0)])
def test_a_grain_in_a_groove_rolls_or_slides_as_the_closed_form(mu, tilt_deg):
    # Two frictional contacts on one grain, solved together at the default sweeps. Rigid
    # body, contacts at +-a from the vertical, I = 2/5 m r^2 (g = 1): the grain rolls on
    # both with acceleration sin(t) / (1 + 2 / (5 cos^2 a)) while tan(t) <= mu (5 cos^2 a +
    # 2) / (2 cos a), and beyond it slides with sin(t) - mu cos(t) / cos(a).
    a, t = math.radians(30.0), math.radians(tilt_deg)
    if math.tan(t) <= mu * (5.0 * math.cos(a) ** 2 + 2.0) / (2.0 * math.cos(a)):
        expected = math.sin(t) / (1.0 + 2.0 / (5.0 * math.cos(a) ** 2))
    else:
        expected = math.sin(t) - mu * math.cos(t) / math.cos(a)
    assert groove_acceleration(mu, tilt_deg) == pytest.approx(expected, rel=1e-3)


@heap_test
def test_angle_rises_with_rolling_resistance():
    a0, a1 = heap(0.5, 0.0).angle_deg, heap(0.5, 0.1).angle_deg
    assert a1 - a0 >= R.MIN_RISE_ROLLING, (a0, a1)


#: the smallest mean rise from mu = 0.2 to 0.5 (mu_r = 0.1) over SLIDING_SEEDS: twice the
#: standard error of that mean as measured (see the test)
MIN_RISE_SLIDING = 0.85


@heap_test
def test_angle_rises_with_sliding_friction():
    """With rolling resistance (mu_r = 0.1), so that sliding friction is what holds the
    slope, the angle rises from mu = 0.2 to 0.5: the mean rise over twelve fills (seeds
    3-14) must reach MIN_RISE_SLIDING and two standard errors of its own.

    One heap's rise is about the size of its scatter: the twelve fills rose by 1.30,
    0.52, 1.70, 2.20, 2.72, -0.29, 4.46, 0.64, -0.14, 0.59, 3.18 and 0.06 degrees
    (mu = 0.2: 19.2 +- 1.5 deg over the fills, mu = 0.5: 20.6 +- 0.8), standard
    deviation 1.5, so a single heap (the test's seed 3 alone, as before, asserting only
    a_high > a_low) passed or failed by its packing: two of the twelve fall. Their mean
    is 1.41 with a standard error of 0.43 (3.3 standard errors); the first six alone
    gave 1.36 and 0.45. MIN_RISE_SLIDING is twice that standard error.
    """
    rises = [heap(0.5, 0.1, seed=s).angle_deg - heap(0.2, 0.1, seed=s).angle_deg for s in SLIDING_SEEDS]
    mean = float(np.mean(rises))
    standard_error = float(np.std(rises, ddof=1)) / np.sqrt(len(rises))
    assert mean >= MIN_RISE_SLIDING, rises
    assert mean >= 2.0 * standard_error, rises  # a rise, not scatter


@heap_test
def test_angle_converged_in_dt():
    # two heaps (two seeds) at each step: one small heap scatters by about the tolerance
    a = [heap(0.5, 0.1, seed=s).angle_deg for s in (3, 4)]
    b = [heap(0.5, 0.1, DT / 2, seed=s).angle_deg for s in (3, 4)]
    assert abs(sum(a) / 2 - sum(b) / 2) <= R.DT_TOL, (a, b)
