"""Fits of the permeable runup law against known coefficients, numpy/scipy regressions and Monte Carlo."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy import stats

import isph_jax  # noqa: F401  (float64)
from isph_jax import runup
from isph_jax.calibrate import LawFit, closed_form_fit, fit_permeable_law, local_exponents

# The study's sweep: 12 permeabilities from 1.21e-10 to 1.21e-4 m^2, h0 = 0.21 m, Rs = 0.07 m.
KP = 1.21 * np.logspace(-10.0, -4.0, 12)
H0 = 0.21
RS = 0.07
K1, K2 = 1.3, 0.05
SIGMA = 0.02


def law(kp, rs=RS, h0=H0, k1=K1, k2=K2):
    return k1 * rs * (kp / h0**2) ** k2


def noisy_runup(rng: np.random.Generator, kp=KP, sigma=SIGMA) -> np.ndarray:
    """The law with multiplicative log-normal noise."""
    return law(kp) * np.exp(rng.normal(0.0, sigma, kp.shape))


def theoretical_se(kp=KP, h0=H0, sigma=SIGMA) -> np.ndarray:
    """``sigma sqrt(diag((X^T X)^-1))`` for ``(ln k1, k2)``, ``X = [1, ln(Kp/h0^2)]``."""
    design = np.column_stack([np.ones(kp.size), np.log(kp / h0**2)])
    return sigma * np.sqrt(np.diag(np.linalg.inv(design.T @ design)))


@pytest.fixture(scope="module")
def noisy() -> np.ndarray:
    return noisy_runup(np.random.default_rng(0))


@pytest.fixture(scope="module")
def optax_fit(noisy) -> LawFit:
    return fit_permeable_law(KP, noisy, RS, H0)


@pytest.fixture(scope="module")
def closed_fit(noisy) -> LawFit:
    return closed_form_fit(KP, noisy, RS, H0)


def test_optax_recovers_known_coefficients(optax_fit):
    assert optax_fit.method == "optax" and optax_fit.n == 12 and optax_fit.iterations >= 1
    assert abs(optax_fit.k1 - K1) < 3.0 * optax_fit.k1_se
    assert abs(optax_fit.k2 - K2) < 3.0 * optax_fit.k2_se
    assert abs(np.log(optax_fit.k1) - np.log(K1)) < 3.0 * optax_fit.ln_k1_se


def test_standard_errors_match_theory(optax_fit):
    # The reported errors are s sqrt(diag((X^T X)^-1)) with s the residual standard deviation, so both
    # parameters share the ratio s / sigma, which lies in the 99 % interval of sqrt(chi2_10 / 10).
    ratio = np.array([optax_fit.ln_k1_se, optax_fit.k2_se]) / theoretical_se()
    assert ratio[0] == pytest.approx(ratio[1], rel=1e-10)
    dof = 10
    lo, hi = np.sqrt(stats.chi2.ppf([0.005, 0.995], dof) / dof)
    assert lo < ratio[0] < hi
    s = optax_fit.rms_log_residual * np.sqrt(12 / dof)
    assert ratio[0] == pytest.approx(s / SIGMA, rel=1e-10)


def test_closed_form_matches_numpy_and_scipy(noisy, closed_fit):
    x, y = np.log(KP / H0**2), np.log(noisy / RS)
    (slope, intercept), cov = np.polyfit(x, y, 1, cov=True)  # cov scaled by RSS / (n - 2)
    assert closed_fit.k2 == pytest.approx(slope, rel=1e-12)
    assert np.log(closed_fit.k1) == pytest.approx(intercept, rel=1e-12)
    np.testing.assert_allclose(closed_fit.covariance, cov[::-1, ::-1], rtol=1e-10)
    reg = stats.linregress(x, y)
    assert closed_fit.k2_se == pytest.approx(reg.stderr, rel=1e-10)
    assert closed_fit.ln_k1_se == pytest.approx(reg.intercept_stderr, rel=1e-10)
    assert closed_fit.k1_se == pytest.approx(closed_fit.k1 * reg.intercept_stderr, rel=1e-10)
    residual = y - intercept - slope * x
    assert closed_fit.rms_log_residual == pytest.approx(np.sqrt(np.mean(residual**2)), rel=1e-10)


def test_optax_matches_closed_form(optax_fit, closed_fit, validation):
    gap = max(abs(optax_fit.k1 / closed_fit.k1 - 1), abs(optax_fit.k2 / closed_fit.k2 - 1))
    validation(
        "calibrate-optax",
        "optax fit of k1, k2 on synthetic runups from the law (12 points, log-normal noise)",
        "",
        "closed-form least squares",
        f"k1, k2 equal to {gap:.0e} relative; k1 = {optax_fit.k1:.4f} +- {optax_fit.k1_se:.4f} "
        f"(true {K1}), k2 = {optax_fit.k2:.4f} +- {optax_fit.k2_se:.4f} (true {K2})",
        gap < 1e-6,
        "1e-6",
    )
    assert closed_fit.method == "closed-form" and closed_fit.iterations == 0
    assert optax_fit.k1 == pytest.approx(closed_fit.k1, rel=1e-6)
    assert optax_fit.k2 == pytest.approx(closed_fit.k2, rel=1e-6)
    for name in ("k1_se", "k2_se", "ln_k1_se", "rms_log_residual"):
        assert getattr(optax_fit, name) == pytest.approx(getattr(closed_fit, name), rel=1e-4), name
    np.testing.assert_allclose(optax_fit.covariance, closed_fit.covariance, rtol=1e-4)


def test_optax_matches_closed_form_with_per_point_rs_and_h0():
    rng = np.random.default_rng(1)
    h0 = rng.uniform(0.1, 0.3, KP.size)
    rs = rng.uniform(0.05, 0.09, KP.size)
    r = law(KP, rs, h0, k1=0.8, k2=0.1) * np.exp(rng.normal(0.0, 0.05, KP.size))
    fit, ref = fit_permeable_law(KP, r, rs, h0), closed_form_fit(KP, r, rs, h0)
    assert fit.k1 == pytest.approx(ref.k1, rel=1e-6)
    assert fit.k2 == pytest.approx(ref.k2, rel=1e-6)
    assert fit.k2_se == pytest.approx(ref.k2_se, rel=1e-4)


@pytest.mark.parametrize("fit", [fit_permeable_law, closed_form_fit])
def test_noise_free_data_is_recovered_exactly(fit):
    result = fit(KP, law(KP), np.full(KP.size, RS), H0)
    assert result.k1 == pytest.approx(K1, rel=1e-8)
    assert result.k2 == pytest.approx(K2, rel=1e-8)
    assert result.rms_log_residual < 1e-12


@pytest.mark.parametrize("fit", [fit_permeable_law, closed_form_fit])
def test_two_points_fit_exactly_without_standard_errors(fit):
    kp = KP[[0, -1]]
    result = fit(kp, law(kp, k1=0.9, k2=0.2), RS, H0)
    assert result.n == 2
    assert result.k1 == pytest.approx(0.9, rel=1e-10)
    assert result.k2 == pytest.approx(0.2, rel=1e-10)
    assert np.isnan([result.k1_se, result.k2_se, result.ln_k1_se]).all()
    assert np.isnan(result.covariance).all()


def test_monte_carlo_standard_errors():
    rng = np.random.default_rng(2)
    fits = [closed_form_fit(KP, noisy_runup(rng), RS, H0) for _ in range(200)]
    k2 = np.array([f.k2 for f in fits])
    ln_k1 = np.log([f.k1 for f in fits])
    mean_se = np.array([np.mean([f.ln_k1_se for f in fits]), np.mean([f.k2_se for f in fits])])
    spread = np.array([ln_k1.std(ddof=1), k2.std(ddof=1)])
    np.testing.assert_allclose(spread, mean_se, rtol=0.2)
    np.testing.assert_allclose(spread, theoretical_se(), rtol=0.2)
    # unbiased: mean estimate within 4 standard errors of the mean of the truth
    assert abs(k2.mean() - K2) < 4.0 * spread[1] / np.sqrt(k2.size)
    assert abs(ln_k1.mean() - np.log(K1)) < 4.0 * spread[0] / np.sqrt(k2.size)


def test_optax_warns_when_tolerance_not_reached(noisy, closed_fit):
    with pytest.warns(RuntimeWarning, match="gradient norm"):
        result = fit_permeable_law(KP, noisy, RS, H0, steps=2, tol=1e-300)
    assert result.iterations == 2
    assert result.k2 == pytest.approx(closed_fit.k2, rel=1e-6)


def test_predict_matches_runup_permeable(closed_fit):
    kp = np.array([1e-9, 1e-6, 1e-4])
    h0 = np.array([[0.2], [0.3]])
    expected = np.asarray(runup.permeable(0.06, kp, h0, closed_fit.k1, closed_fit.k2))
    np.testing.assert_allclose(closed_fit.predict(kp, 0.06, h0), expected, rtol=1e-12)
    assert closed_fit.predict(kp, 0.06, h0).shape == (2, 3)


def test_as_dict_is_strict_json(closed_fit):
    d = json.loads(json.dumps(closed_fit.as_dict(), allow_nan=False))
    assert d["k2"] == closed_fit.k2 and d["method"] == "closed-form" and d["n"] == 12
    np.testing.assert_array_equal(d["covariance"], closed_fit.covariance)
    two = closed_form_fit(KP[:2], law(KP[:2]), RS, H0).as_dict()
    assert json.loads(json.dumps(two, allow_nan=False))["k2_se"] is None


def test_local_exponents_of_power_law():
    order = np.random.default_rng(3).permutation(KP.size)
    kp = KP[order]
    np.testing.assert_allclose(local_exponents(kp, law(kp)), np.full(KP.size - 1, K2), rtol=1e-12)


def test_local_exponents_by_hand():
    # sorted: (1, 1) -> (10, 2) -> (100, 8): log10(2) = 0.301030, log10(4) = 0.602060
    np.testing.assert_allclose(local_exponents([100.0, 1.0, 10.0], [8.0, 1.0, 2.0]), [0.301030, 0.602060], atol=1e-6)


def test_local_exponents_reject_repeated_kp():
    with pytest.raises(ValueError, match=r"^kp must have distinct values"):
        local_exponents([1e-8, 1e-8, 1e-6], [0.07, 0.08, 0.09])


def _with(array: np.ndarray, index: int, value: float) -> np.ndarray:
    out = np.array(array, dtype=float)
    out[index] = value
    return out


R = law(KP)
INVALID = {
    "length mismatch r": (
        (KP, R[:-1], RS, H0),
        "r has 11 entries but kp has 12; kp, r (and rs, h0 unless scalars) must have equal length",
    ),
    "length mismatch h0": ((KP, R, RS, np.full(5, H0)), "h0 has 5 entries but kp has 12"),
    "non-positive kp": ((_with(KP, 3, 0.0), R, RS, H0), "kp must be finite and > 0, got 0.0 at index 3"),
    "negative rs": ((KP, R, -0.07, H0), "rs must be finite and > 0, got -0.07"),
    "nan r": ((KP, _with(R, 5, np.nan), RS, H0), "r must be finite and > 0, got nan at index 5"),
    "inf h0": ((KP, R, RS, _with(np.full(12, H0), 0, np.inf)), "h0 must be finite and > 0, got inf at index 0"),
    "one distinct kp": ((np.full(12, 1e-6), R, RS, H0), "kp / h0**2 must take at least two distinct values"),
    "one distinct kp/h0^2": (
        (1e-6 * np.linspace(1, 2, 12) ** 2, R, RS, 0.21 * np.linspace(1, 2, 12)),
        "kp / h0**2 must take at least two distinct values",
    ),
    "one point": ((KP[:1], R[:1], RS, H0), "kp must have at least 2 points, got 1"),
    "scalar kp": ((1e-6, 0.07, RS, H0), "kp must be a 1-D array"),
    "2-D r": ((KP, R.reshape(3, 4), RS, H0), "r must be a scalar or 1-D array, got shape (3, 4)"),
    "text h0": ((KP, R, RS, "deep"), "h0 must be a real number or 1-D array of them, got 'deep'"),
}


@pytest.mark.parametrize("fit", [fit_permeable_law, closed_form_fit])
@pytest.mark.parametrize("case", list(INVALID))
def test_invalid_data_names_the_argument(fit, case):
    args, message = INVALID[case]
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        fit(*args)


@pytest.mark.parametrize(
    ("option", "value"), [("steps", 0), ("steps", 2.5), ("learning_rate", -1.0), ("tol", 0.0), ("tol", np.nan)]
)
def test_invalid_options_name_the_option(option, value):
    with pytest.raises(ValueError, match=f"^{option} must be"):
        fit_permeable_law(KP, R, RS, H0, **{option: value})


# ---------------------------------------------------------------------------
# Inverse problem: the permeability of an observed runup


def _noisy_law(slope_factor):
    """R = 0.05 (Kp / 1e-6)^0.1 with steps of 0.2 % every 1/7 in ln Kp; slopes reported ``slope_factor`` too steep.

    The shape of a simulated runup: piecewise smooth in Kp, with the derivative
    of a piece differing from the slope over a wider step.
    """

    def fn(x):
        r = 0.05 * np.exp(0.1 * (x - np.log(1e-6))) * (1 + 0.002 * np.floor(x * 7))
        return float(r), float(slope_factor * 0.1 * r)

    return fn


@pytest.mark.parametrize("slope_factor", [0.3, 1.0, 3.0])
def test_log_residual_root_finds_the_runup_of_a_piecewise_law(slope_factor):
    from isph_jax.calibrate import log_residual_root

    fn = _noisy_law(slope_factor)
    target = 0.063
    x, r, history, converged, _ = log_residual_root(
        fn, np.log(target), np.log(3e-7), np.log(1e-12), np.log(1e-2), 1e-3, 1e-4, 40, 2.0
    )
    assert converged and abs(np.log(r / target)) <= 1e-3
    assert r == fn(x)[0]
    assert len(history) <= 25


def test_log_residual_root_stops_at_the_range_bound():
    from isph_jax.calibrate import log_residual_root

    # The target is above every runup of the range: the search pins at the upper bound and stops.
    x, _, history, converged, bracket = log_residual_root(
        _noisy_law(1.0), np.log(1.0), np.log(1e-6), np.log(1e-12), np.log(1e-2), 1e-3, 1e-4, 40, 2.0
    )
    assert not converged and bracket is None
    assert x == pytest.approx(np.log(1e-2)) and len(history) < 10


@pytest.mark.slow
def test_invert_permeability_through_the_simulator():
    """A Kp that reproduces a runup simulated at Kp = 1e-7 m^2, found from 1e-8 m^2 by forward-mode derivatives.

    The short steep porous flume of tests/test_differentiable.py with the
    wave started from its profile, to 0.4 s. Measured there (runup in m):
    0.0449 / 0.0461 / 0.0415 / 0.0461 / 0.0380 / 0.0337 / 0.0381 / 0.0414 / 0.0373
    at Kp = 1.21e-10 / 1e-9 / 1e-8 / 1e-7 / 3.02e-7 / 1e-6 / 1e-5 / 3e-5 / 1e-4 m^2:
    at this spacing the runup is not monotone in Kp, and the runup of 1e-7 m^2
    is also that of 1e-9 m^2 (to 3e-4 of it), so the permeability itself is not
    identifiable from one runup here. What the inversion must do is find a Kp
    whose simulated runup is the observed one: the test asserts convergence,
    the match, and that an independent run at the returned Kp reproduces it.
    """
    import jax.numpy as jnp

    from isph_jax import differentiable as D
    from isph_jax.calibrate import invert_permeability
    from isph_jax.scene import load_scene

    from .test_differentiable import PROFILE_FLUME

    scene = load_scene(
        "steep-porous-beach", {**PROFILE_FLUME, "numerics.ppe_tol": 1e-8, "numerics.ppe_max_residual": 1e-6}
    )
    run = D.prepare_run(scene, t_end=0.4, dt=1e-3)
    base = D.controls_of(scene)
    observed = float(D.simulate(run, base._replace(log_permeability=jnp.log(1e-7))).runup)
    fit = invert_permeability(run, base, observed, log_permeability0=float(np.log(1e-8)))
    assert fit.converged, fit
    assert abs(np.log(fit.runup / observed)) <= 1e-3
    again = float(D.simulate(run, base._replace(log_permeability=jnp.log(fit.permeability))).runup)
    assert abs(np.log(again / observed)) <= 1e-3
