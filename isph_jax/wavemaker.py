"""Solitary-wave generation (PHYSICS.md section 7): piston paddle motion and the first-order profile.

Pure functions of time and of the wave (H, h0, g), written in ``jax.numpy``
so that they run inside the jitted step and differentiate in H.

Piston paddle (Rayleigh solitary wave; Katell & Eric 2002). With
``eps = H / h0``, ``beta = sqrt(3 eps / (1 + eps)) / h0``, ``c = sqrt(g (H + h0))``
and the amplitude ``a = 2 eps / beta = S / 2``, the paddle position X solves

    X = a tanh(theta),   theta = beta (c (t - T) - X) / 2,

which moves the paddle monotonically through the stroke ``S = 4 sqrt(H (H + h0) / 3)``.
Its velocity is ``dX/dt = c eta / (h0 + eta)`` with ``eta = H sech^2(theta)``:
the paddle moves with the depth-averaged water velocity under the crest.
The start is shifted so that the paddle is at X = 0 and at rest at t = 0:
``T`` is chosen so that ``theta(0) = -START_THETA`` for the exact motion, where
the velocity is ``4 exp(-2 START_THETA) = 1e-3`` of its peak, and ``X(0)`` is
subtracted (so the travelled stroke is ``S (1 - 5e-4)``).

The linearised motion drops X from the phase, ``X = a tanh(beta c (t - T) / 2)``:
explicit, and within ``0.4 eps`` of the stroke of the exact motion (the phase
error is ``beta X / 2 <= eps``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

START_THETA = 0.5 * math.log(4.0e3)
"""Phase at t = 0: the paddle starts at 1e-3 of its peak velocity (theta = -3.80)."""

NEWTON_ITERATIONS = 8
"""Newton steps for the implicit paddle relation (from the linearised motion;
quadratic convergence reaches rounding in 4 for eps <= 0.8)."""

MOTIONS = ("exact", "linear")


def celerity(H, h0, g):
    """``c = sqrt(g (H + h0))`` [m/s]."""
    return jnp.sqrt(g * (H + h0))


def stroke(H, h0):
    """Total paddle stroke ``S = 4 sqrt(H (H + h0) / 3)`` [m]."""
    return 4.0 * jnp.sqrt(H * (H + h0) / 3.0)


def _beta(H, h0):
    eps = H / h0
    return jnp.sqrt(3.0 * eps / (1.0 + eps)) / h0


def wavenumber(H, h0):
    """``k = sqrt(3 H / (4 h0^3))`` [1/m] of the profile ``eta = H sech^2(k (x - x0))``."""
    return jnp.sqrt(3.0 * H / (4.0 * h0**3))


def start_delay(H, h0, g):
    """``T`` [s]: time from the start until the paddle passes the middle of its stroke."""
    beta, c, a = _beta(H, h0), celerity(H, h0, g), 0.5 * stroke(H, h0)
    return (2.0 * START_THETA / beta + a * math.tanh(START_THETA)) / c


def _phase(t, H, h0, g, motion: str):
    """``theta(t)`` of the unshifted motion (see the module docstring)."""
    beta, c, a = _beta(H, h0), celerity(H, h0, g), 0.5 * stroke(H, h0)
    s = c * (t - start_delay(H, h0, g))
    x = a * jnp.tanh(0.5 * beta * s)
    if motion == "exact":
        for _ in range(NEWTON_ITERATIONS):
            th = 0.5 * beta * (s - x)
            f = x - a * jnp.tanh(th)
            df = 1.0 + 0.5 * a * beta / jnp.cosh(th) ** 2
            x = x - f / df
        return 0.5 * beta * (s - x)
    if motion == "linear":
        return 0.5 * beta * s
    raise ValueError(f"paddle motion {motion!r}: expected one of {', '.join(MOTIONS)}")


def paddle_position(t, H, h0, g, motion: str = "exact"):
    """Paddle displacement X(t) [m] from its rest position, X(0) = 0, X -> S as t -> infinity."""
    a = 0.5 * stroke(H, h0)
    x_start = a * jnp.tanh(_phase(jnp.zeros_like(t), H, h0, g, motion))
    return a * jnp.tanh(_phase(t, H, h0, g, motion)) - x_start


def paddle_velocity(t, H, h0, g, motion: str = "exact"):
    """dX/dt [m/s]: ``c eta / (h0 + eta)`` with ``eta = H sech^2 theta`` (exact), ``a beta c / 2 sech^2`` (linear)."""
    th = _phase(t, H, h0, g, motion)
    c = celerity(H, h0, g)
    sech2 = 1.0 / jnp.cosh(th) ** 2
    if motion == "linear":
        return 0.5 * stroke(H, h0) * 0.5 * _beta(H, h0) * c * sech2
    eta = H * sech2
    return c * eta / (h0 + eta)


def paddle_acceleration(t, H, h0, g, motion: str = "exact"):
    """d^2X/dt^2 [m/s^2] (forward-mode derivative of :func:`paddle_velocity` in t)."""
    return jax.jvp(lambda s: paddle_velocity(s, H, h0, g, motion), (t,), (jnp.ones_like(t),))[1]


def solitary_profile(x, z, x0, H, h0, g):
    """First-order solitary wave with crest at ``x0``: ``(eta [m], u [m/s], w [m/s])`` at points (x, z).

    ``eta = H sech^2(k (x - x0))``, ``u = c eta / (h0 + eta)`` (uniform over
    the depth), and ``w = -z du/dx`` (z above the bed) from continuity, so that
    the initial velocity field is divergence-free.
    """
    k, c = wavenumber(H, h0), celerity(H, h0, g)
    th = k * (x - x0)
    eta = H / jnp.cosh(th) ** 2
    deta = -2.0 * k * eta * jnp.tanh(th)
    u = c * eta / (h0 + eta)
    dudx = c * h0 * deta / (h0 + eta) ** 2
    return eta, u, -z * dudx


def profile_extent(H, h0, fraction: float = 0.01):
    """Distance [m] from the crest at which ``eta`` falls to ``fraction * H``: ``arccosh(fraction^-1/2) / k``."""
    return math.acosh(fraction**-0.5) / wavenumber(H, h0)
