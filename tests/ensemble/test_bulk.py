"""peclet.validation.bulk: the bulk tests as run functions.

Their physics is the validation cases' (tests/validation checks those against the published
laws at their sizes); here each function is checked at its own reduced default size against
an independent value: the discharge rate against Beverloo's law with its published
constants, the poured bed's solid fraction against the random loose and close packing
of spheres (the frictionless limit is a recorded deviation, ISSUES.md), the drum's regime and angle against Mellmann's classification, the heap
against the published angles of monodisperse spheres. The parameter handling is checked
without running anything.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from peclet import validation
from peclet.validation import bulk
from peclet.validation import hopper as H


def test_the_bulk_tests_are_reexported_from_peclet_validation():
    assert validation.repose_angle is bulk.repose_angle and validation.bulk_density is bulk.bulk_density
    assert set(bulk.RUNS) == {"repose_angle", "discharge_rate", "drum_angle", "bulk_density"}


@pytest.mark.parametrize("params, message", [
    ({"mu": 0.5, "mu_R": 0.1}, r"unknown parameter\(s\) \['mu_R'\]"),
    ({"mu": -0.1}, "mu must be a finite number >= 0"),
    ({"radius": 0.0}, "radius must be a finite number > 0"),
    ({"mu": float("nan")}, "mu must be"),
    ({"seed": 1.5}, "seed must be a whole number"),
    ({"mu": True}, "mu must be"),
])
def test_bad_parameters_are_refused_before_any_run(params, message):
    with pytest.raises(ValueError, match=message):
        bulk.bulk_density(params)


def test_unit_conversions_match_a_hand_computation():
    # 2 mm glass beads: m = 2500 pi (2e-3)^3 / 6 = 1.0472e-5 kg, t = sqrt(2e-3 / 9.81) = 14.28 ms
    assert bulk.physical_rate(1.0, 2e-3, 2500.0) == pytest.approx(1.0472e-5 / 0.014278, rel=1e-3)
    assert bulk.physical_density(6.0 / math.pi * 0.6, 2500.0) == pytest.approx(1500.0)


@pytest.mark.slow
def test_discharge_rate_lies_in_beverloos_published_envelope():
    r = bulk.discharge_rate({"mu": 0.5, "orifice": 7.0, "silo_radius": 7.0, "seed": 4})
    # W = C rho_b sqrt(g) (D0 - k d)^2.5 with C in 0.5-0.7 and k in 1.0-2.0 (hopper.C_BAND, K_BAND)
    lo = H.beverloo_rate(7.0, r["bulk_density"], C=H.C_BAND[0], k=H.K_BAND[1])
    hi = H.beverloo_rate(7.0, r["bulk_density"], C=H.C_BAND[1], k=H.K_BAND[0])
    assert lo <= r["rate"] <= hi, (lo, r["rate"], hi)
    assert r["rate_err"] < 0.1 * r["rate"]


def _solid_fractions(mu):
    return [bulk.bulk_density({"mu": mu, "radius": 6.0, "bed_height": 10.0, "seed": s})["solid_fraction"]
            for s in (1, 2, 3)]


@pytest.mark.slow
def test_poured_frictional_spheres_pack_at_random_loose_packing():
    # random loose packing of frictional spheres: 0.555 (Onoda & Liniger, PRL 64 (1990) 2727);
    # jammed packings at mu = 1: 0.56-0.57 (Silbert, Soft Matter 6 (2010) 2918); the band
    # allows the three seeds' scatter (about 0.01) around that
    phi = float(np.mean(_solid_fractions(1.0)))
    assert 0.54 <= phi <= 0.60, phi


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "poured nearly frictionless spheres (mu = 0.05) should approach random close packing, "
    "0.64 (Scott & Kilgour, J. Phys. D 2 (1969) 863; Silbert 2010: phi_J -> 0.64 as mu -> 0); "
    "measured 0.578 +- 0.005 over three seeds (radius 6 d, bed 10 d, radii +-10 %), against a "
    "band 0.61-0.65: the bed settles, by the settle criterion, looser than that"))
def test_poured_nearly_frictionless_spheres_approach_random_close_packing():
    phi = float(np.mean(_solid_fractions(0.05)))
    assert 0.61 <= phi <= 0.65, phi


@pytest.mark.slow
def test_drum_at_a_rolling_froude_number_rolls_at_a_plausible_angle():
    r = bulk.drum_angle({"froude": 0.01, "seed": 3})
    # Mellmann (2001): Fr = 1e-2 is rolling to cascading; a dynamic angle between the static
    # angles of monodisperse spheres without rolling resistance (about 20 deg) and 40 deg
    assert r["regime"] == "rolling"
    assert 20.0 <= r["angle_deg"] <= 40.0, r


@pytest.mark.slow
def test_repose_angle_of_spheres_without_rolling_resistance_is_low():
    r = bulk.repose_angle({"mu": 0.5, "mu_r": 0.0, "tube_radius": 6.0, "fill_height": 12.0, "seed": 5})
    # theta_r = 19.3 deg for mu = 0.5 spheres without rolling resistance (Silbert et al.,
    # Phys. Rev. E 64 (2001) 051302), widened by this small heap's scatter (about 2 deg per
    # heap) and the case's known low reading (ISSUES.md: 16.9 deg at mu 0.5); a heap that
    # stood as a column or flowed flat would be far outside
    assert 12.0 <= r["angle_deg"] <= 27.0, r
    assert r["heap_radius"] > 6.0            # it spread beyond the tube
