"""Case 7: cohesive grains against the granular Bond number (see peclet.validation.cohesion
for what is published, the set-ups and the bracket). Reduced sizes: slabs 5 d thick of a
few hundred to 1 600 grains; a heap of about 500 grains; a drum of radius 8 d. The docs
page scans the face height and the Bond number further."""

import pytest

from peclet.validation import cohesion as C

BOND = 3.0


@pytest.fixture(scope="module")
def critical_height():
    # Mohr-Coulomb's h_c with Rumpf's cohesion, at the porosity the slabs are grown to
    return C.mohr_coulomb_height(BOND, porosity=0.45)


def test_a_face_below_the_critical_height_stands(critical_height):
    face = C.vertical_face(BOND, critical_height / C.FACE_BRACKET)
    assert face.porosity == pytest.approx(0.45, abs=0.01)
    assert face.stands, face


def test_a_face_above_the_critical_height_falls(critical_height):
    height = critical_height * C.FACE_BRACKET
    face = C.vertical_face(BOND, height, width=0.75 * height, watch_time=15.0)
    assert face.falls, face


def test_without_cohesion_the_low_face_falls(critical_height):
    # the control: the same low block, dry, does not hold a vertical face
    face = C.vertical_face(0.0, critical_height / C.FACE_BRACKET)
    assert face.falls, face


def _heap(bond):
    from peclet.validation import repose
    heap = repose.lifted_cylinder(0.5, 0.1, tube_radius=5.0, fill_height=8.0, floor_half_width=12.0,
                                  cohesion=C.bridge_for_bond_number(bond) if bond else None)
    return C.heap_angle(heap.positions, floor_top=1.0)   # the rough floor's top: its grains' tops


def test_the_angle_of_repose_rises_with_the_bond_number():
    dry, wet = _heap(0.0), _heap(BOND)
    assert wet - dry >= C.MIN_RISE_DEG, (dry, wet)


def _dynamic_angle(bond):
    from peclet.validation import drum
    d = drum.Drum(radius=8.0, length=4.0, cohesion=C.bridge_for_bond_number(bond) if bond else None)
    return drum.sweep((1e-2,), drum=d, min_time=20.0)[0].angle_deg


def test_the_drums_dynamic_angle_rises_with_the_bond_number():
    dry, wet = _dynamic_angle(0.0), _dynamic_angle(BOND)
    assert wet - dry >= C.MIN_RISE_DEG, (dry, wet)
