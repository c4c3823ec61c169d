"""Case 7: cohesive grains against the granular Bond number (see peclet.validation.cohesion
for what is published, the set-ups and the bracket). Reduced sizes: slabs 5 d thick of a
few hundred to 1 600 grains; a heap of about 500 grains; a drum of radius 8 d. The docs
page scans the face height and the Bond number further. The runs of each check go side
by side on the cores."""

import pytest

from peclet.validation import cohesion as C
from peclet.validation._common import side_by_side

pytestmark = pytest.mark.slow

BOND = 3.0
# Mohr-Coulomb's h_c with Rumpf's cohesion, at the porosity the slabs are grown to
CRITICAL_HEIGHT = C.mohr_coulomb_height(BOND, porosity=0.45)


@pytest.fixture(scope="module")
def faces():
    low, high = CRITICAL_HEIGHT / C.FACE_BRACKET, CRITICAL_HEIGHT * C.FACE_BRACKET
    wet_high, wet_low, dry_low = side_by_side(C.vertical_face, [
        dict(bond=BOND, height=high, width=0.75 * high, watch_time=15.0),
        dict(bond=BOND, height=low),
        dict(bond=0.0, height=low)])     # the control: the same low block, dry
    return {"wet low": wet_low, "wet high": wet_high, "dry low": dry_low}


def test_a_face_below_the_critical_height_stands(faces):
    face = faces["wet low"]
    assert face.porosity == pytest.approx(0.45, abs=0.01)
    assert face.stands, face


def test_a_face_above_the_critical_height_falls(faces):
    assert faces["wet high"].falls, faces["wet high"]


def test_without_cohesion_the_low_face_falls(faces):
    assert faces["dry low"].falls, faces["dry low"]


def test_the_angle_of_repose_rises_with_the_bond_number():
    dry, wet = side_by_side(C.heap_at, [dict(bond=0.0), dict(bond=BOND)])
    assert wet - dry >= C.MIN_RISE_DEG, (dry, wet)


def test_the_drums_dynamic_angle_rises_with_the_bond_number():
    dry, wet = side_by_side(C.drum_angle_at, [dict(bond=0.0), dict(bond=BOND)])
    assert wet - dry >= C.MIN_RISE_DEG, (dry, wet)
