"""Fitting the permeable runup law ``R = k1 Rs (Kp / h0^2)^k2`` to runup data.

Model
-----
``R`` is the runup on a permeable beach, ``Rs`` the runup on the same slope
when solid, ``Kp`` the permeability [m^2] and ``h0`` the still depth [m];
``k1`` and ``k2`` are dimensionless (:func:`isph_jax.runup.permeable`). Taking
logarithms makes the law linear::

    y = ln(R / Rs) = a + k2 x,    a = ln k1,    x = ln(Kp / h0^2).

Loss
----
The fit minimises the mean squared log residual
``L(a, k2) = mean((y - a - k2 x)^2)``. Log residuals suit the data: runup
errors are multiplicative (a relative error, the same at 1e-10 m^2 as at
1e-4 m^2), ``R`` is positive, and in ``ln`` the law is linear, so ``L`` is a
convex quadratic with a unique minimum (ordinary least squares on ``(x, y)``)
as soon as ``x`` takes two distinct values.

Two fits
--------
- :func:`fit_permeable_law`: L-BFGS (optax) on ``L``, jitted in JAX, with
  ``x`` standardised (centred and scaled) internally so that the Hessian is
  ``2 I``; the optimum is mapped back to ``(ln k1, k2)``.
- :func:`closed_form_fit`: the same least squares by ``numpy.linalg.lstsq``,
  the reference.

Standard errors
---------------
With ``X = [1, x]`` and ``s^2 = RSS / (n - 2)``, the covariance of
``(ln k1, k2)`` is ``s^2 (X^T X)^-1``. The optax fit gets ``X^T X`` from the
Hessian of the loss at the optimum (``H = (2/n) X^T X``, exact here since the
residual is linear in the parameters: Gauss-Newton and Hessian coincide), so
both fits report the same errors. ``k1``'s error follows by the delta method,
``se(k1) = k1 se(ln k1)``. With ``n = 2`` the line passes through both points
and the errors are ``nan``.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from numpy.typing import ArrayLike

DISTINCT_LOG_TOL = 1e-9
"""Values of ``Kp / h0^2`` within this relative difference count as one (rounding is not a distinct value)."""


class LawFit(NamedTuple):
    """Fitted ``R = k1 Rs (Kp / h0^2)^k2``, with standard errors.

    Attributes
    ----------
    k1, k2 : float
        Fitted coefficients.
    k1_se, k2_se : float
        Standard errors (``k1_se = k1 * ln_k1_se``, delta method); ``nan`` for ``n = 2``.
    ln_k1_se : float
        Standard error of ``ln k1``.
    covariance : np.ndarray
        2x2 covariance of ``(ln k1, k2)``.
    rms_log_residual : float
        ``sqrt(mean(residual^2))`` of ``ln(R / Rs)``.
    n : int
        Number of points used.
    method : str
        ``"optax"`` or ``"closed-form"``.
    iterations : int
        Optimiser iterations (0 for the closed form).
    """

    k1: float
    k2: float
    k1_se: float
    k2_se: float
    ln_k1_se: float
    covariance: np.ndarray
    rms_log_residual: float
    n: int
    method: str
    iterations: int

    def predict(self, kp: ArrayLike, rs: ArrayLike, h0: ArrayLike) -> np.ndarray:
        """Runup ``R = k1 Rs (Kp / h0^2)^k2`` (numpy, broadcasting)."""
        kp, rs, h0 = (np.asarray(v, dtype=np.float64) for v in (kp, rs, h0))
        return self.k1 * rs * (kp / h0**2) ** self.k2

    def as_dict(self) -> dict:
        """JSON-serialisable copy: covariance as a nested list, non-finite floats as ``None``."""
        out = self._asdict()
        out["covariance"] = [[_json_float(c) for c in row] for row in self.covariance.tolist()]
        return {key: _json_float(value) if isinstance(value, float) else value for key, value in out.items()}


def _json_float(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _positive_array(name: str, value: ArrayLike) -> np.ndarray:
    """``value`` as float64, 0-D or 1-D, every entry finite and > 0 (ValueError naming ``name`` else)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number or 1-D array of them, got {value!r}") from exc
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or 1-D array, got shape {arr.shape}")
    bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0.0)))
    if bad.size:
        i = int(bad[0])
        where = f" at index {i}" if arr.ndim else ""
        raise ValueError(f"{name} must be finite and > 0, got {float(arr.reshape(-1)[i])!r}{where}")
    return arr


def _validated_points(arrays: dict[str, ArrayLike]) -> list[np.ndarray]:
    """Checked float64 arrays by name, broadcast to the length of ``kp``.

    ``kp`` and ``r`` must be 1-D; any other entry (``rs``, ``h0``) may also be a scalar.
    """
    checked = {name: _positive_array(name, value) for name, value in arrays.items()}
    for name in ("kp", "r"):
        if checked[name].ndim != 1:
            raise ValueError(
                f"{name} must be a 1-D array (one entry per point), got the scalar {float(checked[name])!r}"
            )
    n = checked["kp"].size
    for name, arr in checked.items():
        if arr.ndim == 1 and arr.size != n:
            raise ValueError(
                f"{name} has {arr.size} entries but kp has {n}; "
                "kp, r (and rs, h0 unless scalars) must have equal length"
            )
    if n < 2:
        raise ValueError(f"kp must have at least 2 points, got {n}")
    return [np.broadcast_to(arr, (n,)) for arr in checked.values()]


def _log_data(kp: ArrayLike, r: ArrayLike, rs: ArrayLike, h0: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``x = ln(Kp / h0^2)`` and ``y = ln(R / Rs)``."""
    kp, r, rs, h0 = _validated_points({"kp": kp, "r": r, "rs": rs, "h0": h0})
    x = np.log(kp / h0**2)
    if np.ptp(x) <= DISTINCT_LOG_TOL:
        raise ValueError(
            f"kp / h0**2 must take at least two distinct values (k2 is not identifiable otherwise), "
            f"got only {float(np.exp(x[0]))!r} (to a relative {DISTINCT_LOG_TOL:g})"
        )
    return x, np.log(r / rs)


def _law_fit(theta: np.ndarray, covariance: np.ndarray, rss: float, n: int, method: str, iterations: int) -> LawFit:
    """:class:`LawFit` from ``theta = (ln k1, k2)`` and its covariance."""
    ln_k1_se, k2_se = np.sqrt(np.diag(covariance))
    k1 = float(np.exp(theta[0]))
    return LawFit(
        k1=k1,
        k2=float(theta[1]),
        k1_se=float(k1 * ln_k1_se),
        k2_se=float(k2_se),
        ln_k1_se=float(ln_k1_se),
        covariance=covariance,
        rms_log_residual=float(np.sqrt(rss / n)),
        n=n,
        method=method,
        iterations=iterations,
    )


def _residual_variance(rss: float, n: int) -> float:
    """``s^2 = RSS / (n - 2)``; ``nan`` for ``n = 2`` (exact fit, no degrees of freedom left)."""
    return rss / (n - 2) if n > 2 else np.nan


def closed_form_fit(kp: ArrayLike, r: ArrayLike, rs: ArrayLike, h0: ArrayLike) -> LawFit:
    """Ordinary least squares of ``ln(R/Rs)`` on ``ln(Kp/h0^2)`` by ``numpy.linalg.lstsq``.

    Parameters
    ----------
    kp, r : array_like, shape (n,)
        Permeability [m^2] and permeable-beach runup [m], finite and > 0.
    rs, h0 : array_like, scalar or shape (n,)
        Solid-slope runup [m] and still depth [m], finite and > 0.

    Returns
    -------
    LawFit
        With covariance ``s^2 (X^T X)^-1``, ``s^2 = RSS / (n - 2)`` (``nan`` for ``n = 2``).

    Raises
    ------
    ValueError
        On unequal lengths, fewer than 2 points, non-finite or non-positive
        values, or fewer than two distinct ``Kp / h0^2`` (to :data:`DISTINCT_LOG_TOL`).
    """
    x, y = _log_data(kp, r, rs, h0)
    design = np.column_stack([np.ones_like(x), x])
    theta = np.linalg.lstsq(design, y, rcond=None)[0]
    rss = float(np.sum((y - design @ theta) ** 2))
    covariance = _residual_variance(rss, x.size) * np.linalg.inv(design.T @ design)
    return _law_fit(theta, covariance, rss, x.size, "closed-form", 0)


def _standardised_loss(beta: jax.Array, z: jax.Array, y: jax.Array) -> jax.Array:
    """Mean squared residual of ``y = beta[0] + beta[1] z``."""
    return jnp.mean((y - beta[0] - beta[1] * z) ** 2)


@jax.jit
def _lbfgs_minimise(
    z: jax.Array, y: jax.Array, steps: jax.Array, learning_rate: jax.Array, tol: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """L-BFGS from ``beta = 0`` until ``|grad| < tol`` or ``steps`` iterations.

    Returns the optimum, the loss there, its gradient norm and the iteration count.
    """

    def loss(beta: jax.Array) -> jax.Array:
        return _standardised_loss(beta, z, y)

    solver = optax.lbfgs(learning_rate=learning_rate)
    value_and_grad = optax.value_and_grad_from_state(loss)

    def step(carry: tuple) -> tuple:
        beta, state, _, _, count = carry
        value, grad = value_and_grad(beta, state=state)
        updates, state = solver.update(grad, state, beta, value=value, grad=grad, value_fn=loss)
        beta = optax.apply_updates(beta, updates)
        value, grad = optax.tree_utils.tree_get(state, "value"), optax.tree_utils.tree_get(state, "grad")
        return beta, state, value, optax.tree_utils.tree_norm(grad), count + 1

    def not_done(carry: tuple) -> jax.Array:
        _, _, _, grad_norm, count = carry
        return (grad_norm >= tol) & (count < steps)

    beta0 = jnp.zeros(2, dtype=y.dtype)
    inf = jnp.asarray(jnp.inf, dtype=y.dtype)
    init = (beta0, solver.init(beta0), inf, inf, jnp.asarray(0))
    beta, _, value, grad_norm, count = jax.lax.while_loop(not_done, step, init)
    return beta, value, grad_norm, count


def fit_permeable_law(
    kp: ArrayLike,
    r: ArrayLike,
    rs: ArrayLike,
    h0: ArrayLike,
    *,
    steps: int = 100,
    learning_rate: float = 1.0,
    tol: float = 1e-10,
) -> LawFit:
    """Fit ``k1, k2`` by L-BFGS (optax) on the mean squared log residual.

    ``x = ln(Kp/h0^2)`` is standardised to ``z = (x - mean) / std`` and the
    loss minimised over ``beta`` in ``y = beta0 + beta1 z``, then mapped back
    to ``(ln k1, k2)``; the covariance comes from ``jax.hessian`` of the loss
    at the optimum, scaled by ``s^2 = RSS / (n - 2)`` as in :func:`closed_form_fit`.

    Parameters
    ----------
    kp, r : array_like, shape (n,)
        Permeability [m^2] and permeable-beach runup [m], finite and > 0.
    rs, h0 : array_like, scalar or shape (n,)
        Solid-slope runup [m] and still depth [m], finite and > 0.
    steps : int
        Most L-BFGS iterations, >= 1.
    learning_rate : float
        Scale of the L-BFGS direction before the zoom line search, > 0.
    tol : float
        Stop once the gradient norm (in standardised coordinates) is below this, > 0.

    Returns
    -------
    LawFit
        ``method="optax"``; a ``RuntimeWarning`` is issued if ``tol`` was not reached in ``steps``.

    Raises
    ------
    ValueError
        On invalid data (as :func:`closed_form_fit`) or non-positive ``steps``, ``learning_rate``, ``tol``.
    """
    for name, value in {"steps": steps, "learning_rate": learning_rate, "tol": tol}.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    if int(steps) != steps:
        raise ValueError(f"steps must be an integer, got {steps!r}")
    x, y = _log_data(kp, r, rs, h0)
    n = x.size
    x_mean, x_scale = x.mean(), x.std()
    z = jnp.asarray((x - x_mean) / x_scale)
    y_j = jnp.asarray(y)
    beta, value, grad_norm, count = _lbfgs_minimise(z, y_j, int(steps), float(learning_rate), float(tol))
    if not float(grad_norm) < tol:
        warnings.warn(
            f"fit_permeable_law: gradient norm {float(grad_norm):.3g} still >= tol={tol:g} after {int(count)} steps",
            RuntimeWarning,
            stacklevel=2,
        )
    hessian = np.asarray(jax.hessian(_standardised_loss)(beta, z, y_j))
    rss = float(value) * n
    covariance_std = _residual_variance(rss, n) * (2.0 / n) * np.linalg.inv(hessian)
    # ln k1 = beta0 - beta1 mean / std, k2 = beta1 / std
    jacobian = np.array([[1.0, -x_mean / x_scale], [0.0, 1.0 / x_scale]])
    theta = jacobian @ np.asarray(beta)
    return _law_fit(theta, jacobian @ covariance_std @ jacobian.T, rss, n, "optax", int(count))


def local_exponents(kp: ArrayLike, r: ArrayLike) -> np.ndarray:
    """Secant exponents ``d ln R / d ln Kp`` between consecutive points sorted by ``kp``.

    Parameters
    ----------
    kp, r : array_like, shape (n,)
        Permeability and runup, finite and > 0, ``kp`` distinct, n >= 2.

    Returns
    -------
    np.ndarray, shape (n - 1,)
        ``(ln R[i+1] - ln R[i]) / (ln Kp[i+1] - ln Kp[i])`` in increasing ``kp``; each equals
        ``k2`` where ``Rs`` and ``h0`` are the same for both points and the law holds.
    """
    kp, r = _validated_points({"kp": kp, "r": r})
    order = np.argsort(kp)
    ln_kp, ln_r = np.log(kp[order]), np.log(r[order])
    repeated = np.flatnonzero(np.diff(ln_kp) == 0.0)
    if repeated.size:
        raise ValueError(
            f"kp must have distinct values for local exponents, got {float(kp[order][repeated[0]])!r} twice"
        )
    return np.diff(ln_r) / np.diff(ln_kp)


class PermeabilityFit(NamedTuple):
    """Result of :func:`invert_permeability`.

    permeability: the fitted Kp [m^2]; runup: its simulated runup [m];
    observed: the target [m]; iterations: simulations run; history:
    ``(Kp, R, dR/dlnKp)`` of each; converged: ``|ln R - ln observed| <= rtol``
    was reached; bracket: ``(Kp_lo, Kp_hi)`` between which the runup crosses the
    target, or None if never bracketed.
    """

    permeability: float
    runup: float
    observed: float
    iterations: int
    history: list[tuple[float, float, float]]
    converged: bool
    bracket: tuple[float, float] | None


def log_residual_root(
    runup_and_slope,
    target: float,
    x0: float,
    lo: float,
    hi: float,
    rtol: float,
    xtol: float,
    max_iterations: int,
    max_step: float,
):
    """Safeguarded Newton for ``ln R(x) = ln target`` in ``x = ln Kp`` (host loop; Numerical Recipes' rtsafe).

    ``runup_and_slope(x) -> (R, dR/dx)``. Newton steps on the log residual,
    at most ``max_step`` long and inside ``[lo, hi]``, doubled for each
    further step that stays on the same side, until the target is
    bracketed; then a Newton step only where it stays inside the bracket and
    at least halves it, a bisection otherwise. A simulated runup is only
    piecewise smooth in Kp (threshold events, see :mod:`isph_jax.differentiable`),
    so the derivative of the piece can disagree with the slope over a wider
    step: the bracket keeps the search converging regardless. Stops at
    ``|ln R - ln target| <= rtol`` or a bracket narrower than ``xtol``. Returns
    ``(x, R, history, converged, bracket)``.
    """
    history: list[tuple[float, float, float]] = []
    below = above = None  # (x, residual) with residual < 0 and > 0
    x = x0
    for _ in range(max_iterations):
        r, slope = runup_and_slope(x)
        if not r > 0:
            raise ValueError(
                f"the simulated runup at Kp = {np.exp(x):.3g} m^2 is {r:.3g} m: a log residual needs R > 0"
            )
        history.append((float(np.exp(x)), r, slope))
        f = np.log(r) - target
        if abs(f) <= rtol:
            break
        if f < 0:
            below = (x, f)
        else:
            above = (x, f)
        k = slope / r  # d ln R / d ln Kp
        newton = x - f / k if k != 0 else None
        if below is not None and above is not None:
            a, b = sorted((below[0], above[0]))
            if b - a <= xtol:
                break
            inside = newton is not None and a < newton < b and abs(newton - x) < 0.5 * (b - a)
            x = newton if inside else 0.5 * (a + b)
        else:
            if newton is None:
                break
            # Still on one side: each further Newton step on the same side is doubled
            # (an over-steep derivative of the piece would otherwise crawl).
            same_side = 0
            for _, r_k, _ in reversed(history):
                if (np.log(r_k) - target > 0) != (f > 0):
                    break
                same_side += 1
            length = np.clip((newton - x) * 2.0 ** (same_side - 1), -max_step, max_step)
            step = float(np.clip(x + length, lo, hi))
            if step == x:  # pinned at a bound of the permeability range
                break
            x = step
    kp, r, _ = min(history, key=lambda h: abs(np.log(h[1]) - target))
    bracket = None
    if below is not None and above is not None:
        bracket = tuple(sorted((float(np.exp(below[0])), float(np.exp(above[0])))))
    return float(np.log(kp)), r, history, abs(np.log(r) - target) <= rtol, bracket


def invert_permeability(
    run,
    controls,
    observed_runup: float,
    *,
    log_permeability0: float | None = None,
    rtol: float = 1e-3,
    xtol: float = 1e-3,
    max_iterations: int = 16,
    max_step: float = 2.0,
    smooth: bool = False,
) -> PermeabilityFit:
    """The permeability whose simulated runup is ``observed_runup``, by derivatives through the simulator.

    ``run``: a :class:`~isph_jax.differentiable.FixedRun` of a porous scene;
    ``controls``: its :class:`~isph_jax.differentiable.Controls` (the other
    parameters stay fixed). Each iteration is one forward-mode pass
    (:func:`~isph_jax.differentiable.local_exponent`) giving ``R`` and
    ``d ln R / d ln Kp``, and a step of :func:`log_residual_root` (Newton on
    the log residual, safeguarded by bisection once the target is bracketed),
    kept inside the permeabilities a scene accepts. ``smooth``: match the
    smooth runup instead. Every run is checked
    (:func:`~isph_jax.differentiable.check`).
    """
    from .differentiable import check, local_exponent
    from .scene.schema import PERMEABILITY_RANGE

    if not (np.isfinite(observed_runup) and observed_runup > 0):
        raise ValueError(f"observed_runup must be finite and > 0 m, got {observed_runup!r}")
    if controls.log_permeability is None:
        raise ValueError(f"{run.scene.name} has no porous medium: there is no permeability to fit")
    lo, hi = float(np.log(PERMEABILITY_RANGE.lo)), float(np.log(PERMEABILITY_RANGE.hi))
    x0 = float(controls.log_permeability if log_permeability0 is None else log_permeability0)
    if not lo <= x0 <= hi:
        raise ValueError(f"log_permeability0 = {x0:g} is outside [{lo:.4g}, {hi:.4g}] (Kp {PERMEABILITY_RANGE} m^2)")

    def runup_and_slope(x):
        r, k2, out = local_exponent(run, controls._replace(log_permeability=jnp.asarray(x)), smooth)
        check(run, out)
        return float(r), float(k2 * r)

    x, r, history, converged, bracket = log_residual_root(
        runup_and_slope, float(np.log(observed_runup)), x0, lo, hi, rtol, xtol, max_iterations, max_step
    )
    return PermeabilityFit(float(np.exp(x)), r, float(observed_runup), len(history), history, converged, bracket)
