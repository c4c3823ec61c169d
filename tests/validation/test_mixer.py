"""Case 6: Lacey mixing in the stirred-column page's reduced column, pitched (45 deg) and
flat (0 deg) blades (see peclet.validation.mixer). One revolution each here; the docs
page runs three."""

import numpy as np
import pytest

from peclet.validation import mixer as M

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

_cache = {}


def run(pitch, dt=M.DT):
    key = (pitch, dt)
    if key not in _cache:
        _cache[key] = M.mix(pitch, 1.0, dt=dt)
    return _cache[key]


@pytest.mark.parametrize("pitch", [45.0, 0.0])
def test_lacey_index_starts_segregated_and_stays_bounded(pitch):
    r = run(pitch)
    assert r.lacey_axial[0] < 0.1 and r.lacey[0] < 0.2, (r.lacey_axial[0], r.lacey[0])
    assert np.all(r.lacey <= 1.05) and np.all(r.lacey_axial <= 1.05)
    assert r.grains_per_bin >= 20


def test_pitched_blade_mixes_along_the_axis_and_flat_blade_less():
    pitched, flat = run(45.0), run(0.0)
    assert pitched.lacey_axial[-1] - flat.lacey_axial[-1] >= M.MIN_AXIAL_GAP, (
        pitched.lacey_axial[-1], flat.lacey_axial[-1])


def test_mixing_curve_converged_in_dt():
    a, b = run(45.0), run(45.0, M.DT / 2)
    assert abs(a.lacey[-1] - b.lacey[-1]) <= M.DT_TOL, (a.lacey[-1], b.lacey[-1])
    assert abs(a.lacey_axial[-1] - b.lacey_axial[-1]) <= M.DT_TOL, (a.lacey_axial[-1], b.lacey_axial[-1])
