"""peclet.calibrate: recovery of known parameters, its uncertainty, and its warnings.

The synthetic problems have closed forms: a smooth response with Gaussian noise of a known
scatter whose targets are the noise-free response at the true parameters. The reported
uncertainty is checked against the linearised posterior computed here from the response's
Jacobian, (J^T T^-2 J)^-1 with T the tolerances (a uniform prior over ranges much wider
than the posterior), not against calibrate's own numbers. The recovery on peclet itself is
in test_calibrate_peclet.py.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import warnings

import numpy as np
import pytest

pytest.importorskip("sklearn")
pd = pytest.importorskip("pandas")

from peclet import calibrate as cal  # noqa: E402

#: the tests that run a calibration (Gaussian-process fits over several rounds) are the slow
#: tier; the refusals of bad input are not
calibration = pytest.mark.slow

TRUE = {"mu": 0.45, "mu_r": 0.08}
RANGES = {"mu": (0.1, 0.9), "mu_r": (0.0, 0.3)}
NOISE = 0.8       # seed-to-seed scatter of a synthetic run
TOL = 0.5         # the targets' tolerance


def response(mu, mu_r):
    """A heap angle and a flow rate that both depend on both parameters, one interaction."""
    return {"angle": 12 + 10 * mu + 45 * mu_r + 8 * mu * mu_r, "rate": 50 - 18 * mu - 25 * mu_r}


def noisy_run(p):
    rng = np.random.default_rng(p["seed"])   # the sweep's seed: the noise is reproducible
    r = response(p["mu"], p["mu_r"])
    return {k: v + rng.normal(0.0, NOISE) for k, v in r.items()} | {"flat": 3.0 + rng.normal(0.0, 0.1)}


def linearised_std(targets=("angle", "rate")):
    mu, mr = TRUE["mu"], TRUE["mu_r"]
    J = {"angle": [10 + 8 * mr, 45 + 8 * mu], "rate": [-18.0, -25.0]}
    A = np.array([J[t] for t in targets]) / TOL
    return np.sqrt(np.diag(np.linalg.inv(A.T @ A)))


def run_calibration(targets, **kw):
    with cf.ThreadPoolExecutor(2) as pool, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", cal.CalibrationWarning)
        res = cal.calibrate(targets, RANGES, noisy_run, executor=pool, progress=False, **kw)
    return res, [str(w.message) for w in caught if issubclass(w.category, cal.CalibrationWarning)]


@pytest.fixture(scope="module")
def two_targets():
    exact = response(**TRUE)
    return run_calibration({"angle": (exact["angle"], TOL), "rate": (exact["rate"], TOL)},
                           n_initial=12, rounds=3, batch=4, seed=0)


@calibration
def test_recovers_the_true_parameters_within_their_uncertainty(two_targets):
    res, warned = two_targets
    std = linearised_std()                          # mu 0.045, mu_r 0.017
    for j, p in enumerate(RANGES):
        # the targets are the noise-free response at the truth, so only the surrogate's
        # error moves the estimate: within one linearised standard deviation
        assert abs(res.params[p] - TRUE[p]) <= std[j], (p, res.params[p], std[j])
        a, b = res.interval[p]
        assert a < TRUE[p] < b
    assert warned == []                             # both targets move with both parameters


@calibration
def test_reported_uncertainty_matches_the_linearised_posterior(two_targets):
    res, _ = two_targets
    std = linearised_std()
    for j, p in enumerate(RANGES):
        # the surrogate's own uncertainty widens the posterior, never much narrows it
        assert 0.6 * std[j] <= res.std[p] <= 2.5 * std[j], (p, res.std[p], std[j])


@calibration
def test_history_and_convergence_record_every_round(two_targets):
    res, _ = two_targets
    h = res.history
    assert list(h["round"].value_counts().sort_index()) == [12, 4, 4, 4]
    assert (h.status == "ok").all()
    # the misfit column is the simulated values' distance from the targets, in tolerances
    exact = response(**TRUE)
    chi2 = ((h.angle - exact["angle"]) / TOL) ** 2 + ((h.rate - exact["rate"]) / TOL) ** 2
    np.testing.assert_allclose(h.misfit, chi2)
    c = res.convergence
    assert list(c["round"]) == [0, 1, 2, 3] and list(c.runs) == [12, 16, 20, 24]
    # refinement runs land near the truth: the best run improves on the initial design
    assert c.best_run_misfit.iloc[-1] < c.best_run_misfit.iloc[0]
    # the noise the surrogates learnt is the runs' scatter (within what 24 samples allow)
    for t in ("angle", "rate"):
        assert 0.4 * NOISE < res.surrogates[t].noise_std < 1.6 * NOISE


@calibration
def test_the_surrogates_predict_the_response(two_targets):
    res, _ = two_targets
    # where the refinement rounds ran (around the truth) the mean response is pinned by the
    # runs there: within three standard errors of their mean, NOISE / sqrt(n), of the closed
    # form (the surrogate's own std there is smaller when it underestimates the noise)
    h = res.history
    n_near = int((np.hypot((h.mu - TRUE["mu"]) / 0.8, (h.mu_r - TRUE["mu_r"]) / 0.3) < 0.1).sum())
    assert n_near >= 8                              # the rounds did refine around the truth
    near = res.predict(TRUE)
    for t, v in response(**TRUE).items():
        assert abs(near[t][0] - v) <= 3 * NOISE / math.sqrt(n_near), (t, near[t][0], v, n_near)
    # over the whole box, from 24 noisy runs half of which sit near the truth: an rms error
    # below two runs' scatter (far from the runs the stated uncertainty is too small: the
    # angle's rms error is about 2.5 of its stated std there, docs/ensemble.md)
    from scipy.stats import qmc
    U = qmc.Sobol(2, seed=5).random(256)
    pts = {p: lo + (hi - lo) * U[:, j] for j, (p, (lo, hi)) in enumerate(RANGES.items())}
    pred = res.predict(pts)
    exact = response(pts["mu"], pts["mu_r"])
    for t in ("angle", "rate"):
        err = pred[t].to_numpy() - exact[t]
        assert np.sqrt(np.mean(err ** 2)) <= 2 * NOISE, t


@calibration
def test_a_target_insensitive_to_a_parameter_is_reported():
    exact = response(**TRUE)
    res, warned = run_calibration({"angle": (exact["angle"], TOL), "rate": (exact["rate"], TOL),
                                   "flat": (3.0, 0.2)}, n_initial=12, rounds=1, batch=4, seed=1)
    # "flat" does not depend on either parameter: its main effects are well below one tolerance
    assert (res.sensitivity.loc["flat"] < 1.0).all()
    assert any("'flat' is insensitive to 'mu'" in w for w in warned)
    assert any("'flat' is insensitive to 'mu_r'" in w for w in warned)
    assert (res.sensitivity.loc[["angle", "rate"]] > 1.0).all().all()


@calibration
def test_one_target_for_two_parameters_is_not_unique():
    # the heap angle alone: every (mu, mu_r) on the line 10 mu + 45 mu_r + ... = const fits
    exact = response(**TRUE)
    res, warned = run_calibration({"angle": (exact["angle"], TOL)}, n_initial=12, rounds=1, batch=4, seed=2)
    assert any("'mu' is not identified" in w for w in warned), warned
    # yet the parameter sets the posterior favours, spread along the valley, reproduce the
    # angle: typically within the tolerance and a run's scatter, nearly all within 3 of those
    s = res.posterior_samples(400, seed=0)
    assert s.mu.max() - s.mu.min() > 0.5 * (RANGES["mu"][1] - RANGES["mu"][0])
    miss = np.abs(response(s.mu.to_numpy(), s.mu_r.to_numpy())["angle"] - exact["angle"])
    assert np.median(miss) <= math.hypot(TOL, NOISE)
    assert np.quantile(miss, 0.9) <= 3 * math.hypot(TOL, NOISE)


@calibration
def test_a_target_out_of_reach_is_reported():
    res, warned = run_calibration({"angle": (80.0, TOL), "rate": (40.0, TOL)}, n_initial=8, rounds=0, seed=3)
    assert any("'angle' = 80 is out of reach" in w for w in warned), warned


@pytest.mark.parametrize("kw, message", [
    (dict(targets={}), "non-empty"),
    (dict(targets={"angle": (20.0, 0.0)}), "tolerance"),
    (dict(ranges={"mu": (0.5, 0.1)}), "low < high"),
    (dict(n_initial=2), "at least 4"),
    (dict(fixed={"mu": 0.3}), "both fixed and calibrated"),
])
def test_bad_calibration_input_is_refused(kw, message):
    args = dict(targets={"angle": (20.0, 0.5)}, ranges=RANGES, run=noisy_run)
    args.update(kw)
    with pytest.raises((TypeError, ValueError), match=message):
        cal.calibrate(**args, executor=cf.ThreadPoolExecutor(1), progress=False)


def test_a_run_without_a_target_is_named():
    with pytest.raises(KeyError, match="no 'height'"):
        cal.calibrate({"height": (1.0, 0.1)}, RANGES, noisy_run, n_initial=4, rounds=0,
                      executor=cf.ThreadPoolExecutor(1), progress=False)
