"""Case 6: Lacey mixing in the stirred-column page's reduced column, pitched (45 deg) and
flat (0 deg) blades (see peclet.validation.mixer). One revolution each here; the docs
page runs three."""

import numpy as np
import pytest

from peclet.validation import mixer as M
from peclet.validation._common import side_by_side

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

#: every run this module reads, (pitch, dt), the longest first
RUNS = [(45.0, M.DT / 2), (45.0, M.DT), (0.0, M.DT)]
_cache = {}


def run(pitch, dt=M.DT):
    """One revolution of one of RUNS; the first call makes them all, side by side."""
    if not _cache:
        made = side_by_side(M.mix, [dict(pitch_deg=p, revolutions=1.0, dt=h) for p, h in RUNS])
        _cache.update(zip(RUNS, made))
    return _cache[(pitch, dt)]


#: the settled bed's indices before stirring, at most: the lower half is the tracer, so
#: the axial slices are nearly pure (an index <= 0, the variance inflated by ddof = 1) and
#: the page's (r, y) bins, which cut the interface, read a little more
START_AXIAL, START_LACEY = 0.0, 0.17


@pytest.mark.parametrize("pitch", [45.0, 0.0])
def test_lacey_index_starts_segregated_and_stays_bounded(pitch):
    """Measured at the start over six fills (seeds 7-12; the test's is 7): the axial index
    -0.014 to -0.011 (pitched) and -0.066 to -0.060 (flat), the page's 0.104 to 0.133
    (pitched, mean 0.122, standard deviation 0.011) and 0.060 to 0.076 (flat). START_LACEY
    is the pitched mean + 4.4 standard deviations; the axial bound is the segregated
    bed's (a positive index is mixing before the blades turned), 8.6 of the pitched
    fills' standard deviations above the largest. Bounded: an index of random mixing is
    1 up to its sampling noise."""
    r = run(pitch)
    assert r.lacey_axial[0] <= START_AXIAL and r.lacey[0] <= START_LACEY, (r.lacey_axial[0], r.lacey[0])
    assert np.all(r.lacey <= 1.05) and np.all(r.lacey_axial <= 1.05)
    assert r.grains_per_bin >= 20


def test_pitched_blade_mixes_along_the_axis_and_flat_blade_less():
    """Measured over six fills (seeds 7-12) after one revolution: the pitched blade's axial
    index beat the flat one's by 0.132 (seed 7, the test's), 0.178, 0.198, 0.229, 0.177
    and 0.177 (mean 0.182, standard deviation 0.032); M.MIN_AXIAL_GAP (0.1) is the mean
    - 2.6 standard deviations, and one standard deviation below seed 7's."""
    pitched, flat = run(45.0), run(0.0)
    assert pitched.lacey_axial[-1] - flat.lacey_axial[-1] >= M.MIN_AXIAL_GAP, (
        pitched.lacey_axial[-1], flat.lacey_axial[-1])


#: after one revolution the indices at dt and dt/2 agree within these (the page's index,
#: the axial one): the measured scatter's (below); M.DT_TOL is the docs page's, at three
DT_TOL_LACEY, DT_TOL_AXIAL = 0.05, 0.1


def test_mixing_curve_converged_in_dt():
    """Measured over four fills (seeds 7-10; the test's is 7), pitched blade, one
    revolution: the page's index at dt and dt/2 differed by 0.018, 0.012, 0.026 and 0.029
    (mean 0.021, standard deviation 0.008), the axial one by 0.035, 0.005, 0.048 and
    0.041 (mean 0.032, standard deviation 0.019). Each tolerance is its mean + 3.6-3.7
    standard deviations; the fills themselves scatter by 0.013 (page's) and 0.021
    (axial) at one dt, so the two steps differ by about what two fills do."""
    a, b = run(45.0), run(45.0, M.DT / 2)
    assert abs(a.lacey[-1] - b.lacey[-1]) <= DT_TOL_LACEY, (a.lacey[-1], b.lacey[-1])
    assert abs(a.lacey_axial[-1] - b.lacey_axial[-1]) <= DT_TOL_AXIAL, (a.lacey_axial[-1], b.lacey_axial[-1])
