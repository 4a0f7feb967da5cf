"""Ergun resistance of a porous medium, integrated implicitly [T10-T13], PHYSICS.md section 4.

Per unit mass of water in the medium (intrinsic velocity u, local porosity Nw_i)

    a_R = -alpha u - beta |u| u,   alpha = nu / (Kp Nw_i),   beta = (1.75 / sqrt(150)) / (sqrt(Kp) Nw_i^2).

At Kp = 1e-10 m^2, alpha ~ 2e4 1/s, far beyond what an explicit update at
dt ~ 1e-4 s survives. The predictor therefore integrates the drag by
backward Euler, velocity *and* speed implicit: with ``v = u + dt a_other``,

    u* = v / (1 + dt alpha + dt beta |u*|),

so ``|u*|`` solves ``dt beta s^2 + (1 + dt alpha) s - |v| = 0``, whose positive
root is taken in the cancellation-free form
``s = 2 |v| / (1 + dt alpha + sqrt((1 + dt alpha)^2 + 4 dt beta |v|))``. The
update only ever shrinks the velocity (unconditionally stable, for any Kp and
dt) and its fixed point is exactly the terminal velocity of ``alpha u + beta
|u| u = a_other``: a steady flow through the medium is not biased by the time step.

Where the drag acts. ``scaling = "local"`` applies it, with the local Nw_i, to
every particle whose support reaches a porous particle (Nw_i < 1). Its
strength then jumps from 0 to about ``nu / Kp`` where the support first
touches the medium, 2h outside the medium's surface. ``"indicator"`` multiplies
both coefficients by the smooth indicator ``(1 - Nw_i) / (1 - Nw)``, 0 in clear
water and 1 inside, so the drag grows continuously through the transition layer.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

FORCHHEIMER = 1.75 / math.sqrt(150.0)
"""Coefficient of the quadratic Ergun term, 1.75 / sqrt(150)."""

SCALINGS = ("local", "indicator")


def ergun_coefficients(local_porosity, porosity, permeability, viscosity, scaling: str):
    """``(alpha [1/s], beta [1/m])`` ``[n]`` of the drag; zero in clear water (Nw_i = 1)."""
    alpha = viscosity / (permeability * local_porosity)
    beta = FORCHHEIMER / (jnp.sqrt(permeability) * local_porosity**2)
    if scaling == "local":
        weight = (local_porosity < 1.0).astype(alpha.dtype)
    elif scaling == "indicator":
        weight = (1.0 - local_porosity) / (1.0 - porosity)
    else:
        raise ValueError(f"scaling = {scaling!r}; allowed: {', '.join(SCALINGS)}")
    return weight * alpha, weight * beta


def implicit_drag(velocity, dt, alpha, beta) -> jnp.ndarray:
    """``u*`` ``[n, 2]`` from ``v = velocity`` (already advanced by the other forces), module docstring."""
    v2 = jnp.sum(velocity * velocity, axis=-1)
    speed = jnp.where(v2 > 0, jnp.sqrt(jnp.where(v2 > 0, v2, 1.0)), 0.0)
    a = 1.0 + dt * alpha
    s = 2.0 * speed / (a + jnp.sqrt(a * a + 4.0 * dt * beta * speed))
    return velocity / (a + dt * beta * s)[:, None]
