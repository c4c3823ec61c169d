"""Long runs, reduced to seconds (issue 8, part 4); the measured full-length run is
tests/robustness/longrun.py, its numbers in docs/robustness.md.

* 120 impeller revolutions of a small stirred column (87 grains, dt = 0.02, 100 steps a
  turn, blade tip at about the grains' own speed scale) with set_wall_transform absolute:
  after every whole turn the wall SDF at 4000 fixed points equals the authored pose
  within float rounding, the final pose equals the same pose set on a fresh simulation
  bit for bit, the identity restores the authored SDF bit for bit, and no grain centre
  ever leaves the column or enters the impeller.
* memory stays flat: 1000 simulations created, stepped and destroyed, and 1e5 steps of
  a small system, with VmRSS compared before and after.
"""

from __future__ import annotations

import pytest

from longrun import create_destroy, revolutions, step_many
from robust_scenes import RP, sanitized

# Resident-set growth allowed (KiB). Growth of a leak would be per simulation or per
# step: 1000 simulations of ~40 grains leaking even their grain arrays (~5 KiB each)
# would add ~5 MiB, 1e5 steps leaking 64 bytes each would add ~6 MiB.
CREATE_DESTROY_BOUND_KIB = 2048
STEP_BOUND_KIB = 1024


@pytest.fixture(scope="module")
def turns():
    return revolutions(120, steps_per_rev=100, dt=0.02)


@pytest.mark.slow
def test_many_revolutions_leave_no_pose_drift(turns):
    assert turns["theta_error"] < 1e-9  # the user's accumulated angle, not the library
    assert turns["drift"] <= 1e-5, f"wall SDF after whole turns differs by {turns['drift']:.3g}"
    assert turns["same_as_fresh"], "the pose after 12 000 placements differs from one placement"
    assert turns["back_home"], "the identity placement does not restore the authored SDF exactly"


def test_many_revolutions_lose_no_grain(turns):
    assert turns["grains_end"] == turns["grains"] == 87
    assert turns["min_sdf_col"] >= 0.25 * RP, f"a grain centre left the column ({turns['min_sdf_col']:+.3f})"
    assert turns["min_sdf_imp"] >= 0.25 * RP, f"a grain centre entered the impeller ({turns['min_sdf_imp']:+.3f})"


def test_the_grains_are_really_stirred(turns):
    # the test means something only if the blades keep hitting grains for the whole run
    assert turns["median_peak_speed"] > 0.5 * turns["tip_speed"]
    assert turns["max_peak_speed"] < 3.0 * turns["tip_speed"]


@pytest.mark.slow
@pytest.mark.skipif(sanitized(), reason="RSS is meaningless under AddressSanitizer")
def test_creating_and_destroying_simulations_keeps_memory_flat():
    m = create_destroy(1000)
    assert m["growth_kib"] < CREATE_DESTROY_BOUND_KIB, m


@pytest.mark.slow
@pytest.mark.skipif(sanitized(), reason="RSS is meaningless under AddressSanitizer")
def test_stepping_keeps_memory_flat():
    m = step_many(100_000)
    assert m["grains_end"] == 32 and m["inside"]
    assert m["growth_kib"] < STEP_BOUND_KIB, m
