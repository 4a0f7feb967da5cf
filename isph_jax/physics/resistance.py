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

Both act on water *outside* the medium. ``Nw_i`` comes from the kernel-smoothed
fill of the porous particles, so it is below 1 up to 2h (3.4 dp at Nw = 0.49)
above the beach face, where the drag is physically absent: it is the friction
of the flow through the pores. A runup tongue one or two particle rows thick
lies in that layer; at Kp = 1.21e-10 even the indicator's weight 0.004 at 2 dp
above the face gives alpha ~ 30 1/s, and 0.2 at 0.5 dp gives ~2000 1/s, so the
tongue is frozen on the face and the runup falls *below* the solid one, by the
most on the least permeable beach.

``"interior"`` applies the drag only where the particle centre is inside the
medium. The centre is inside where the smoothed indicator ``s = (1 - Nw_i) /
(1 - Nw)`` exceeds 1/2 (the fill of a continuous half-space at its surface),
and the weight is the C1 smoothstep ``w = t^2 (3 - 2 t)``, ``t = (s - 1/2) / (1 -
1/2)`` clipped to [0, 1]: exactly zero at ``s <= 1/2``. On the lattice the fill
on the geometric face is lower, 0.35 - 0.44 on the steep beach at dp = 0.03 m
(1/2 at 0.1 - 0.45 dp below it, at the top porous particles' row) and 0.33 on
the still-water block's side (1/2 at 0.4 dp inside), so every centre outside
the face has no drag. ``w`` is 1 at ``s = 1``, and continuous with
a continuous slope in s, so a particle crossing the face sees no jump in the
drag. Deep in the medium the fill ripples between 0.98 and 1 between lattice
sites; there ``w >= 0.995``, so the terminal velocity of a uniform medium is
unchanged to 0.5 %. The weight only scales ``alpha`` and ``beta`` (both stay
>= 0), so the implicit update keeps its unconditional stability.

Measured with the conservative pore-pressure form at every interior particle
(steep permeable beach, H/h0 = 0.163, dp = 0.03 m, profile start near the toe,
1.4 s; the solid slope gives R/h0 = 0.299 at the same setting), R/h0 at
Kp = 1.21e-10 / 3.02e-7 / 1.21e-4 m^2: ``"interior"`` 0.337 / 0.255 / 0.196
(R/Rs 1.13 / 0.85 / 0.66, falling with Kp as in the study); ``"indicator"``
0.151 / 0.206 / 0.195 (the tongue braked, most on the least permeable beach);
``"local"`` -0.034 at 1.21e-10. With the pore-water continuity in the PPE
(:func:`~isph_jax.pressure.pore_water_divergence`) and full paddle runs at
dp = 0.02 m, ``"interior"`` gives R/Rs = 1.05, 1.00, 0.96, 0.99, 0.86, 0.80 at
Kp = 1.21e-10, 1.21e-9, 3.02e-7, 1.21e-6, 3.02e-5, 1.21e-4. It is the default:
the only weighting that leaves water outside the medium free of the pore friction.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

FORCHHEIMER = 1.75 / math.sqrt(150.0)
"""Coefficient of the quadratic Ergun term, 1.75 / sqrt(150)."""

SCALINGS = ("local", "indicator", "interior")

INTERIOR_START = 0.5
"""Smoothed indicator at which the ``"interior"`` drag starts: the fill of a continuous half-space at its surface."""


def interior_weight(indicator) -> jnp.ndarray:
    """C1 smoothstep of the indicator ``s`` from ``INTERIOR_START`` (0) to 1 (1), module docstring."""
    t = jnp.clip((indicator - INTERIOR_START) / (1.0 - INTERIOR_START), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def ergun_coefficients(local_porosity, porosity, permeability, viscosity, scaling: str):
    """``(alpha [1/s], beta [1/m])`` ``[n]`` of the drag; zero in clear water (Nw_i = 1)."""
    alpha = viscosity / (permeability * local_porosity)
    beta = FORCHHEIMER / (jnp.sqrt(permeability) * local_porosity**2)
    if scaling == "local":
        weight = (local_porosity < 1.0).astype(alpha.dtype)
    elif scaling == "indicator":
        weight = (1.0 - local_porosity) / (1.0 - porosity)
    elif scaling == "interior":
        weight = interior_weight((1.0 - local_porosity) / (1.0 - porosity))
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
