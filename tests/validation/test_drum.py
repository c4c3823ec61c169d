"""Case 5: rotating-drum regimes against the Froude number (see peclet.validation.drum
for the published ranges, the set-up and the rules). Reduced size: a drum of radius 12 d,
6 d long with periodic ends (about 1 100 grains); the docs page runs a larger drum and a
finer sweep."""

import numpy as np
import pytest

from peclet.validation import drum as Dr
from peclet.validation._common import DT

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

LOW = (1e-2, 1e-3, 1e-4)   # one drum, each Fr continuing from the previous state
HIGH = (0.3, 3.0)          # a fresh drum, upwards
DRUM = dict(radius=12.0, length=6.0)


# Measured over at least 40 time units: over the default 10 (a third of a turn at
# Fr = 1e-2) the wall slip ranged from 0.017 to 0.071 between starts perturbed by 1e-4 d,
# because the window still held the spin-up; over 40 the two starts that had read 0.071
# read 0.026 and 0.034.
LOW_WINDOW = 40.0


@pytest.fixture(scope="module")
def states():
    out = {s.froude: s for s in Dr.sweep(LOW, min_time=LOW_WINDOW, **DRUM)}
    out.update({s.froude: s for s in Dr.sweep(HIGH, **DRUM)})
    return out


def test_slumping_gives_way_to_rolling(states):
    assert states[1e-4].regime == "slumping", states[1e-4]
    assert states[1e-3].regime == "rolling", states[1e-3]
    assert states[1e-2].regime == "rolling", states[1e-2]


def test_no_centrifuging_below_half_critical(states):
    for fr, s in states.items():
        if fr <= Dr.NO_CENTRIFUGE_BELOW:
            assert s.regime != "centrifuging", s


@pytest.mark.parametrize("fr", [1e-3, 1e-2])
def test_wall_contacts_stick_in_the_rolling_regime(states, fr):
    # mu_w = 1 exceeds the tangent of the bed's angle: the moving wall must hold its contacts
    assert states[fr].wall_slip <= Dr.SLIP_TOL, states[fr].wall_slip


def test_centrifuges_well_above_critical_with_rolling_resistance():
    # spheres without rolling resistance roll along the wall like ball bearings (see the docs
    # page); with mu_r = 0.3 the wall layer is carried round and Fr = 3 must centrifuge
    s = Dr.sweep(HIGH, rolling_friction=0.3, **DRUM)[-1]
    assert s.regime == "centrifuging", s


RISE_SEEDS = range(11, 17)
RISE_WINDOW = 120.0


def test_dynamic_angle_rises_with_froude():
    """The dynamic angle rises across the rolling decade (Fr 1e-3 -> 1e-2): the mean rise
    of six fills (seeds 11-16) over windows of 120 time units must reach MIN_RISE_DEG and
    two standard errors.

    The rise is about the size of one drum's scatter: over windows of 40 units the same
    fills rose by -0.34, 1.43, 1.78, 2.50, 0.16 and 1.28 degrees, so a single drum passed
    or failed by the luck of its trajectory (seed 11 rose on one CPU and fell on another,
    the solver's bits unchanged). Over 120 the Fr = 1e-2 flow is established and the fills
    rise by 1.01, 1.37, 1.30, 3.05, 0.78 and 1.94: mean 1.57, standard error 0.34 (4.7
    standard errors). The fills run side by side in processes of one thread each
    (Dr.angle_rises): the same bits as one after another at any thread count, so the
    same rises and the same standard error, with each core busy on fills of its own.
    """
    rises = Dr.angle_rises(RISE_SEEDS, window=RISE_WINDOW, **DRUM)
    mean = float(np.mean(rises))
    standard_error = float(np.std(rises, ddof=1)) / np.sqrt(len(rises))
    assert mean >= Dr.MIN_RISE_DEG, rises
    assert mean >= 2.0 * standard_error, rises  # a rise, not scatter


def test_dynamic_angle_converged_in_dt(states):
    # the first state of the sweep (Fr = 1e-2, rolling), rerun at dt/2
    half = Dr.sweep((1e-2,), dt=DT / 2, **DRUM)[0]
    assert abs(half.angle_deg - states[1e-2].angle_deg) <= Dr.DT_TOL, (states[1e-2].angle_deg, half.angle_deg)
