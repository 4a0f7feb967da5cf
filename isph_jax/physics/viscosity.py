"""Laminar viscosity (Morris et al. 1997; Shao & Lo 2003), PHYSICS.md section 4."""

from __future__ import annotations

import jax.numpy as jnp

from ..pairs import Pairs, gather
from .walls import surface_distance


def laminar_viscosity(pairs: Pairs, velocity, density, mass, nu, h, wall_factor=None) -> jnp.ndarray:
    """``(nu lap u)_i`` ``[n, 2]`` [m/s^2].

        (nu lap u)_i = sum_j m_j 4 nu (r_ij . grad_i W_ij) / ((rho_i + rho_j)(r_ij^2 + eta^2)) u_ij,

    with eta = 0.1 h; ``density`` ``[n]`` is the apparent density of each
    particle. ``wall_factor`` ``[n, c]`` multiplies ``u_ij`` for boundary
    neighbours (see :func:`no_slip_factor`).
    """
    rho_j = gather(density, pairs.idx)
    u_ij = velocity[:, None, :] - gather(velocity, pairs.idx)
    if wall_factor is not None:
        u_ij = wall_factor[..., None] * u_ij
    eta2 = (0.1 * h) ** 2
    coeff = mass * 4.0 * nu * pairs.f * pairs.r2 / ((density[:, None] + rho_j) * (pairs.r2 + eta2))
    return jnp.sum(coeff[..., None] * u_ij, axis=1)


def no_slip_factor(pairs: Pairs, boundary, wall_normal, wall_depth, beta_max=1.5) -> jnp.ndarray:
    """Morris, Fox & Zhu (1997) no-slip factor ``beta_ij`` ``[n, c]`` for boundary neighbours j.

    A boundary particle j at depth d_j behind the solid surface carries, for
    fluid particle i at distance d_i in front of it, the extrapolated velocity
    ``u_j = u_wall - (d_j / d_i)(u_i - u_wall)``, so that the velocity vanishes
    on the surface itself and not at the boundary particles (which sit dp/2 and
    more behind it): ``u_ij = beta_ij (u_i - u_wall)``,
    ``beta_ij = min(beta_max, 1 + d_j / d_i)``. 1 for fluid neighbours.
    """
    d_j = gather(wall_depth, pairs.idx)
    d_i = surface_distance(pairs, wall_normal, wall_depth)
    beta = jnp.where(d_i > 0, jnp.minimum(beta_max, 1.0 + d_j / jnp.where(d_i > 0, d_i, 1.0)), beta_max)
    return jnp.where(gather(boundary, pairs.idx), beta, 1.0)
