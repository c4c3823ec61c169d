"""Case 2: silo discharge against the Beverloo law (see peclet.validation.hopper for the
law, the source and the tolerances). Reduced size: a silo of radius 10 d filled 12 d
deep, orifices of 5-12 d; the docs page runs a wider, deeper silo and more orifices."""

import numpy as np
import pytest

from peclet.validation import hopper as H
from peclet.validation._common import DT, RADIUS

# the published cases at reduced size: the slow tier (`pytest -m "not slow"` leaves them out)
pytestmark = pytest.mark.slow

SILO_RADIUS, FILL = 10.0, 12.0
ORIFICES = (5.0, 6.0, 8.0, 10.0, 12.0)
TIMES = dict(t_transient=3.0, t_measure=12.0)


@pytest.fixture(scope="module")
def beverloo_runs():
    return {D0: H.discharge(D0, silo_radius=SILO_RADIUS, fill_height=FILL, **TIMES) for D0 in ORIFICES}


def _fit(runs):
    rho_b = float(np.mean([r.rho_b for r in runs.values()]))
    return H.beverloo_fit(list(runs), [r.rate for r in runs.values()], rho_b)


def test_beverloo_constants(beverloo_runs):
    fit = _fit(beverloo_runs)
    assert H.C_BAND[0] <= fit.C <= H.C_BAND[1], fit
    assert H.K_BAND[0] <= fit.k <= H.K_BAND[1], fit


def test_beverloo_free_exponent(beverloo_runs):
    fit = _fit(beverloo_runs)
    assert abs(fit.exponent - H.EXPONENT) <= H.EXPONENT_TOL, fit


def test_flow_rate_independent_of_fill_height():
    # beds deeper than 1.2 silo diameters (Janssen saturation; Nedderman 1992), in a narrower silo
    rates = [H.discharge(H.FILL_ORIFICE, silo_radius=H.FILL_SILO_RADIUS, fill_height=h, **H.FILL_TIMES).rate
             for h in H.FILL_HEIGHTS]
    assert abs(rates[1] - rates[0]) / (0.5 * (rates[0] + rates[1])) <= H.FILL_TOL, rates


def test_flow_rate_converged_in_dt():
    full, half = (H.discharge(6.0, silo_radius=SILO_RADIUS, fill_height=FILL, dt=dt, **H.DT_TIMES)
                  for dt in (DT, DT / 2))
    assert abs(half.rate - full.rate) / full.rate <= H.DT_TOL, (full.rate, half.rate)


def test_builders_hopper_flows_like_the_exact_silo(beverloo_runs):
    # peclet.builders.hopper joins a tube, a plate with a hole and a bin: grains must pass
    built = H.discharge(6.0, silo_radius=SILO_RADIUS, fill_height=FILL, construction="builder", **TIMES)
    ref = beverloo_runs[6.0]
    assert abs(built.rate - ref.rate) / ref.rate <= H.FILL_TOL, (ref.rate, built.rate)


@pytest.mark.parametrize("overlap, lid", [(0.5, True), (2.0, False)])
def test_joined_voids_read_a_lid_only_in_their_bound(overlap, lid):
    # docs/geometry.md: min() across a thin joint reads as a lid, the bound along the axis
    # dipping below a grain radius; the exact distance there is the orifice's rim, at least
    # its radius away, whatever the overlap
    ys, bound = H.lid_profile(SILO_RADIUS, 6.0, overlap)
    _, exact = H.lid_profile(SILO_RADIUS, 6.0, overlap, exact=True)
    assert (bound.min() < RADIUS) == lid, bound.min()
    floor = np.abs(ys) <= 1.0                          # the plate's faces are 0 and -PLATE
    assert (exact[floor] >= 3.0 - 1e-5).all(), exact[floor].min()


def test_grains_pass_a_false_lid():
    # the inverted union of voids with the thin joint, whose bound closes the orifice
    r = H.discharge(6.0, silo_radius=SILO_RADIUS, fill_height=FILL, construction="void", overlap=0.5,
                    t_transient=0.0, t_measure=3.0)
    assert r.mass_out[-1] > 0.0


def test_void_union_silo_flows_like_the_exact_silo(beverloo_runs):
    r = H.discharge(6.0, silo_radius=SILO_RADIUS, fill_height=FILL, construction="void", overlap=2.0, **TIMES)
    ref = beverloo_runs[6.0]
    assert abs(r.rate - ref.rate) / ref.rate <= H.FILL_TOL, (ref.rate, r.rate)


@pytest.fixture(scope="module")
def conical_builder_run():
    return H.discharge(6.0, silo_radius=8.0, fill_height=FILL, construction="cone", **TIMES)


@pytest.mark.parametrize("extension", [1.0, 3.0])
def test_conical_hopper_as_a_difference_flows_like_the_builders(conical_builder_run, extension):
    # issue 28: difference(outer cone, inner cone extended past its ends); extended 1 d, its
    # bound reads a lid one grain radius from the orifice's plane (while the narrow phase
    # read the bound, seed 1 discharged at 0.20), 3 d clears it. Against peclet.builders.conical_hopper
    # (its inner cone reaching 2.6 d below the orifice). Over seeds 1-5 (D0 = 6 d, silo
    # radius 8 d, 30 degrees) the rates are 37.3 +- 1.0 (1 d), 37.1 +- 0.7 (3 d) and
    # 37.2 +- 1.0 (the builder's): the extension does not matter, as with a drawn surface
    built = conical_builder_run
    naive = H.discharge(6.0, silo_radius=8.0, fill_height=FILL, construction="cone_difference",
                        overlap=extension, **TIMES)
    assert abs(naive.rate - built.rate) / built.rate <= H.FILL_TOL, (built.rate, naive.rate)
