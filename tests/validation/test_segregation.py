"""Case 8: radial segregation of a bidisperse bed in a rotating drum (see
peclet.validation.segregation for what is published and the set-up). One revolution here
(the core forms within it); the docs page turns the drum three times, at dt and dt/2, and
PECLET_LONG_TESTS=1 runs the three revolutions here too."""

import os

import pytest

from peclet.validation import segregation as S

pytestmark = pytest.mark.slow

REVOLUTIONS = 3.0 if os.environ.get("PECLET_LONG_TESTS") == "1" else 1.0


@pytest.fixture(scope="module")
def drum():
    return S.rotating_drum(REVOLUTIONS)


def test_small_grains_gather_in_the_core(drum):
    # mixed at the start (the small grains, which can sit nearer the wall, a little
    # farther out on average), a small core after turning
    assert drum.core_ratio[0] > 0.95, drum.core_ratio
    assert drum.core_ratio[-1] < S.CORE_RATIO, drum.core_ratio


def test_the_two_species_unmix(drum):
    # Lacey's index of the two materials: about 1 mixed at random, lower as they part
    assert drum.lacey[0] > 0.9, drum.lacey
    assert drum.lacey[-1] < drum.lacey[0], drum.lacey
