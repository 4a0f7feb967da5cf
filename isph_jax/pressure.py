"""The pressure Poisson equation of the projection step (PHYSICS.md section 5).

    lap(P)/rho |_i = gamma (div u*)_i / dt + (1 - gamma) (rho0_i - rho*_i) / (rho0_i dt^2)      [T4]

with the SPH Laplacian (Shao & Lo 2003)

    lap(P)/rho |_i = sum_j b_ij (P_j - P_i),
    b_ij = -m_j 8 / (rho_i + rho_j)^2 (r_ij . grad_i W_ij) / (r_ij^2 + eta^2)  >= 0.

Unknowns are fluid particles off the free surface and wall particles with
water standing above them. Free-surface particles carry the Dirichlet value
P = 0. Dry wall particles (:func:`dry_walls`) enter fluid rows like the dummies
below, through the hydrostatic extension, and are a Dirichlet P = 0 in wall
rows. Dummy particles: PHYSICS.md gives them the
pressure of their nearest wall particle. Tying a dummy to a wall unknown inside the operator
couples fluid rows to wall unknowns without the transposed coupling, and CG
needs a symmetric matrix. Two symmetric alternatives were tried: the wall
pressure of the previous step (one step lagged) and the hydrostatic extension
used here, in which a dummy neighbour j enters row i with
``P_j = P_i + rho_w g . (r_j - r_i)``. The extension is exact for the
hydrostatic field and moves every dummy term to the right-hand side; the same
values are used in the corrector, so the corrector applies the gradient of
the pressure the solve computed. For output, dummies are given their wall
particle's pressure plus the hydrostatic difference (:func:`dummy_pressure`).

Restricted to the unknowns the negative Laplacian ``A x = diag_i x_i - sum_j
b_ij x_j`` is symmetric positive definite (b symmetric for equal masses, the
Dirichlet/known neighbours keep it definite); non-unknown rows are the
identity. The system is solved matrix-free by ``jax.scipy.sparse.linalg.cg``
with a Jacobi preconditioner and the previous pressure as the initial guess,
and the true relative residual ``||b - A P|| / ||b||`` is computed afterwards.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .pairs import Pairs, gather, moment_matrix, weighted_neighbour_sum

# A wall whose normal is within 45 degrees of the vertical carries the water's weight (a bed,
# a beach face); see :func:`bed_rows`.
BED_COSINE = 0.7071067811865476


def bed_rows(wall, normal, gravity) -> jnp.ndarray:
    """Wall particles of beds and beach faces, ``[n]`` bool: normal within 45 degrees of ``-g``.

    These are the rows in which :func:`velocity_divergence` counts only the
    wall-normal part of the relative velocity (:func:`impermeable_part`).
    Without gravity, or with a body force along the walls (the periodic
    channels), no wall is a bed.
    """
    g_norm = jnp.sqrt(jnp.sum(gravity * gravity))
    up = -gravity / jnp.where(g_norm > 0, g_norm, 1.0)
    return wall & (jnp.sum(normal * up, axis=-1) > BED_COSINE)


def impermeable_part(v_ij, rows, normal) -> jnp.ndarray:
    """``v_ij`` ``[n, c, 2]`` with only its part along ``normal_i`` in the ``rows`` ``[n]`` bool.

    For a wall particle i, what the wall imposes on the continuity equation is
    that water does not pass through it: water sliding along the wall does
    not compress the wall particle's support. On a lattice of wall particles
    the sum ``sum_j V_j grad_i W_ij`` has a tangential ripple of the lattice's
    period, and the tangential part of ``u_ij`` turned it into a divergence
    that changed sign as each water particle passed over a wall particle; the
    wall pressure answering it (held at P >= 0 beside the free surface) braked
    the water sliding over the bed. Measured on a sheet of water 2.6 spacings
    thick sliding at 2.5 m/s over a flat bed (dp = 0.01 m, SPS off, nu =
    1e-6 m^2/s): it kept 33 % of its momentum after 0.6 s with the full
    relative velocity and 99.8 % with the normal part in the bed rows (a
    frictionless bed keeps all of it). Taking the tangential part
    out in the fluid rows instead changed nothing (32 %).

    Only the rows of beds (:func:`bed_rows`): at the vertical walls of the
    still-water tank (dp = 0.01 m, h = 1.2 dp) the same change let the
    staggered column of the hexagonal lattice next to the wall drift along
    it (largest speed 0.0003 -> 0.087 m/s at 1 s), while with the bed rows
    alone every still-water check is as before (0.0003 m/s). At a bed the
    tangential direction is horizontal and the still water's pressure does
    not vary along it.
    """
    n = normal[:, None, :]
    return jnp.where(rows[:, None, None], jnp.sum(v_ij * n, axis=-1, keepdims=True) * n, v_ij)


def solid_pairs_removed(v_ij, pairs: Pairs, solid) -> jnp.ndarray:
    """``v_ij`` ``[n, c, 2]`` with the pairs of two ``solid`` ``[n]`` bool particles set to zero.

    No water lies between two boundary particles, so their relative motion
    compresses nothing. Within one rigid body it is zero anyway; between the
    paddle and the bed it slides, and counted in the rows of the bed particles
    under the paddle it lowered their pressure as the paddle passed over them.
    """
    both = solid[:, None] & gather(solid, pairs.idx)
    return jnp.where(both[..., None], 0.0, v_ij)


def velocity_divergence(pairs: Pairs, velocity, density, mass, slip_rows=None, normal=None, solid=None) -> jnp.ndarray:
    """``(div u)_i = -(1/rho_i) sum_j m_j u_ij . grad_i W_ij`` ``[n]`` [1/s].

    With ``slip_rows`` ``[n]`` bool and ``normal`` ``[n, 2]``, only the part of
    ``u_ij`` along ``normal_i`` counts in those rows (:func:`impermeable_part`);
    with ``solid`` ``[n]`` bool, pairs of two solid particles count nothing
    (:func:`solid_pairs_removed`).
    """
    u_ij = velocity[:, None, :] - gather(velocity, pairs.idx)
    if solid is not None:
        u_ij = solid_pairs_removed(u_ij, pairs, solid)
    if slip_rows is not None:
        u_ij = impermeable_part(u_ij, slip_rows, normal)
    return -mass / density * jnp.sum(jnp.sum(u_ij * pairs.grad_w, axis=-1), axis=1)


def pore_water_divergence(
    pairs: Pairs, velocity, volume, porosity, slip_rows=None, normal=None, solid=None
) -> jnp.ndarray:
    """``div(Nw u)_i / Nw_i = -(1/Nw_i) sum_j V_j (Nw_i u_i - Nw_j u_j) . grad_i W_ij`` ``[n]`` [1/s].

    The incompressibility of the pore water with intrinsic velocities u: the Darcy
    flux ``Nw u`` is what is divergence-free, so water crossing the medium's
    surface speeds up by 1/Nw instead of being held at the clear-water speed.
    Where Nw is uniform it is ``-sum_j V_j u_ij . grad_i W_ij``. ``slip_rows``
    ``normal`` and ``solid`` as in :func:`velocity_divergence`.
    """
    flux = porosity[:, None] * velocity
    f_ij = flux[:, None, :] - gather(flux, pairs.idx)
    if solid is not None:
        f_ij = solid_pairs_removed(f_ij, pairs, solid)
    if slip_rows is not None:
        f_ij = impermeable_part(f_ij, slip_rows, normal)
    return -jnp.sum(gather(volume, pairs.idx) * jnp.sum(f_ij * pairs.grad_w, axis=-1), axis=1) / porosity


def summation_density(pairs: Pairs, mass, lattice_sum) -> jnp.ndarray:
    """``rho*_i = sum_j m_j W_ij / lattice_sum`` ``[n]`` [kg/m^3].

    Normalised by the discrete lattice sum (1.018 at h = 1.2 dp) so that an
    undisturbed lattice has exactly rho_w: the density-invariant part of the
    source divides the density error by dt^2, and an unnormalised 1.8 % bias
    would act as a large spurious source.
    """
    return mass * jnp.sum(pairs.w, axis=1) / lattice_sum


def ppe_source(divergence, rho_star, rho0, dt, gamma, truncated) -> jnp.ndarray:
    """Hybrid source term [T4] ``[n]`` [1/s^2].

    ``gamma div/dt + (1 - gamma) (rho0 - rho*) / (rho0 dt^2)``, where for the
    ``truncated`` particles (``[n]`` bool: those whose support reaches a
    free-surface particle) only compression counts, ``min(rho0 - rho*, 0)``.
    Their summation density is low because the support is cut by the surface,
    not because the water expanded; correcting that deficit gives them a large
    negative pressure (about -1.4 kPa for a 3 % deficit at dt = 2.5e-4 s), the
    symmetric gradient then pulls particles together and flings them off the
    surface (observed in still water: 2 m/s ejections after 0.4 s). Deeper
    down a deficit is a real expansion and is corrected in full: clamping it
    everywhere lets the water swell until interior particles cross theta.
    """
    deficit = jnp.where(truncated, jnp.minimum(rho0 - rho_star, 0.0), rho0 - rho_star)
    return gamma * divergence / dt + (1.0 - gamma) * deficit / (rho0 * dt**2)


def laplacian_coefficients(pairs: Pairs, density, mass, h, water_density=None, porosity=None) -> jnp.ndarray:
    """``b_ij >= 0`` ``[n, c]`` of the SPH pressure Laplacian (module docstring).

    With ``water_density`` and ``porosity`` (Nw_i; a porous medium, both given)
    the operator is that of ``div(Nw grad P) / rho_w``: ``b_ij = -m_j 4 /
    (rho_w (rho_i + rho_j)) H_ij (r_ij . grad_i W_ij) / (r_ij^2 + eta^2)``, the
    apparent densities only weighting the volumes and ``H_ij = 2 Nw_i Nw_j /
    (Nw_i + Nw_j)`` the harmonic mean of Nw (Cleary & Monaghan's form for a
    variable coefficient). It matches the corrector's ``-grad P / rho_w`` (the
    pore water is what the pressure accelerates) and :func:`pore_water_divergence`,
    is still symmetric, and equals the form above wherever ``rho = rho_w``.
    """
    rho_j = gather(density, pairs.idx)
    eta2 = (0.1 * h) ** 2
    geometric = pairs.f * pairs.r2 / (pairs.r2 + eta2)
    if water_density is None:
        return -mass * 8.0 / (density[:, None] + rho_j) ** 2 * geometric
    # div(Nw grad P) / rho_w: the pair's coefficient takes the harmonic mean of Nw.
    nw_j = gather(porosity, pairs.idx)
    harmonic = 2.0 * porosity[:, None] * nw_j / (porosity[:, None] + nw_j)
    return -mass * 4.0 / (water_density * (density[:, None] + rho_j)) * harmonic * geometric


class PressureSolve(NamedTuple):
    """Result of one PPE solve: pressure ``[n]`` (dummies filled) and the true relative residual."""

    pressure: jnp.ndarray
    residual: jnp.ndarray


def solve_pressure(
    pairs: Pairs,
    coeff,
    source,
    unknown,
    extended,
    offset,
    initial_pressure,
    tol,
    maxiter: int,
) -> PressureSolve:
    """Solve ``lap(P)/rho = source`` for the ``unknown`` particles.

    coeff ``[n, c]`` from :func:`laplacian_coefficients`; source ``[n]``;
    unknown ``[n]`` bool (fluid off the free surface and wet walls);
    extended ``[n, c]`` bool: the pairs whose neighbour j enters row i through
    the extension of P_i (dummies; dry walls in fluid rows); offset ``[n, c]``:
    the pressure of such a neighbour relative to row particle i, ``P_j - P_i``
    (the hydrostatic extension ``rho_w g . (r_j - r_i)``, zero otherwise), which moves
    the extended terms of the Laplacian to the right-hand side; initial_pressure
    ``[n]``. Returns P on the unknowns and zero elsewhere, and the true
    relative residual.
    """
    idx = pairs.idx
    coupling = jnp.where(extended, 0.0, coeff)  # extended neighbours are not in the operator
    diag = jnp.sum(coupling, axis=1)
    diag = jnp.where(unknown & (diag > 0), diag, 1.0)
    mask = unknown.astype(coeff.dtype)
    coupling_t, idx_t = coupling.T, idx.T

    def operator(x):
        coupled = weighted_neighbour_sum(coupling_t, x * mask, idx_t)
        return jnp.where(unknown, diag * x - coupled, x)

    rhs = jnp.where(unknown, -source + jnp.sum(coeff * offset, axis=1), 0.0)
    # Without any Dirichlet particle (a closed or periodic box full of water) the
    # operator is singular with the constants as null space; CG then converges
    # for the consistent part of the right-hand side, so its mean is removed
    # (the pressure level is arbitrary there).
    dirichlet = (idx < unknown.shape[0]) & ~gather(unknown, idx) & ~extended
    closed = ~jnp.any(unknown[:, None] & dirichlet)
    n_unknown = jnp.maximum(jnp.sum(mask), 1.0)
    rhs = jnp.where(closed & unknown, rhs - jnp.sum(rhs * mask) / n_unknown, rhs)
    # Warm start from the previous pressure without letting it into the derivative
    # (see :func:`_cg`); CG stops at ``||rhs - A x|| <= tol ||rhs||``, the true
    # relative residual the scene asks for, however good the start.
    warm = jax.lax.stop_gradient(jnp.where(unknown, initial_pressure, 0.0))
    x = _cg(operator, rhs, warm, tol, maxiter, diag)
    norm_b = jnp.linalg.norm(rhs)
    r = jnp.linalg.norm(rhs - operator(x))
    # The level of a closed box's pressure is free: it is set so that the smallest
    # pressure is zero. The symmetric (sum) gradient forms are only stable for
    # pressures that are not negative (tensile instability): measured in the porous
    # channel at Kp = 1.21e-4 m^2, a zero-mean pressure clumped the particles next
    # to the walls within 0.08 s (pressure swings of 20 kPa).
    lowest = jnp.min(jnp.where(unknown, x, jnp.inf))
    x = jnp.where(closed, x - lowest, x)
    residual = jnp.where(norm_b > 0, r / jnp.where(norm_b > 0, norm_b, 1.0), r)
    return PressureSolve(jnp.where(unknown, x, 0.0), residual)


def _cg(operator, b, guess, tol, maxiter: int, diag):
    """``A^-1 b`` by Jacobi-preconditioned CG to ``||b - A x|| <= tol ||b||``.

    CG starts from ``guess`` where that is a better start than zero
    (``||b - A guess|| < ||b||``), else from zero. The solve is wrapped in
    ``jax.lax.custom_linear_solve``, so derivatives are solves of the same
    operator for the tangent / cotangent right-hand sides; these see the same
    choice, which rejects the (primal) guess for them unless it happens to be a
    better start there too, so a right-hand side that is exactly zero (d/d nu
    at rest) starts from zero and returns exactly zero instead of the 0/0 of a
    first CG step from a non-zero start (jax's own cg reuses its primal x0 for
    the derivative solves). Each right-hand side is scaled to unit max-norm
    first, so that a tiny (co)tangent does not underflow inside CG in float32
    (jax issue 40254).

    The tolerance is relative to ``||b||``, not to the residual of the start:
    a warm start that already removes most of the residual leaves CG fewer
    iterations, instead of asking ``tol`` of what is left.
    """

    def solve(matvec, rhs):
        scale = jnp.max(jnp.abs(rhs))
        safe = jnp.where(scale > 0, scale, 1.0)
        rhs, start = rhs / safe, guess / safe
        better = jnp.linalg.norm(rhs - matvec(start)) < jnp.linalg.norm(rhs)
        start = jnp.where(better, start, 0.0)
        y, _ = jax.scipy.sparse.linalg.cg(matvec, rhs, x0=start, tol=tol, maxiter=maxiter, M=lambda r: r / diag)
        return jnp.where(scale > 0, y * safe, 0.0)

    return jax.lax.custom_linear_solve(operator, b, solve, symmetric=True)


def dry_walls(pairs: Pairs, fluid, wall, gravity, dp) -> jnp.ndarray:
    """Wall particles with no water standing above them, ``[n]`` bool.

    A wall particle is wet when a fluid neighbour in its support stands more
    than dp/2 above it (along -g); without gravity, when it has any fluid
    neighbour. A dry wall is not a PPE unknown. Like a dummy, it enters the
    row of fluid particle i with the hydrostatic extension ``P_i + rho_w g .
    (r_j - r_i)``, so a surface particle beside a wall sees the continuation
    of its own water column there; in the row of a wet wall it is a Dirichlet
    P = 0 (see step.pressure_system).

    As unknowns, the wall particles level with and above the water line (any
    with water in their support) solved to 50 - 75 Pa beside surface particles
    at P = 0 and pushed the corner particles off the wall (still-water tank,
    dp = 0.01 m, 1 s: largest speed 0.020 m/s, RMS 0.0014 m/s; with the dry
    walls 0.0022 and 0.00024 m/s). Extended in the wall rows as well, dry
    walls left the wet walls under the tip of a swash anchored only by fluid
    at the edge of their support: on the mild slope (H/h0 = 0.28, dp = 0.01 m)
    such walls solved to 0.1 - 1.9 MPa and threw a particle that came near
    them out of the domain at 17 m/s (t = 4.86 s); with Dirichlet wall rows the
    largest wall pressure over the same 0.3 s stayed below 2.7 kPa.
    """
    g_norm = jnp.sqrt(jnp.sum(gravity * gravity))
    down = gravity / jnp.where(g_norm > 0, g_norm, 1.0)
    height = jnp.sum(pairs.dx * down, axis=-1)  # (r_j - r_i) . up
    threshold = jnp.where(g_norm > 0, 0.5 * dp, -jnp.inf)
    wet = jnp.any(gather(fluid, pairs.idx) & (pairs.w > 0) & (height > threshold), axis=1)
    return wall & ~wet


def dummy_pressure(pressure, mirror, dummy, positions, density, gravity) -> jnp.ndarray:
    """Dummies take their wall particle's pressure plus ``rho_w g . (r_d - r_w)`` (hydrostatic part)."""
    offset = positions - positions[mirror]
    p_dummy = pressure[mirror] + density * jnp.sum(offset * gravity, axis=-1)
    return jnp.where(dummy, p_dummy, pressure)


def pressure_acceleration(
    pairs: Pairs, pressure, density, mass, extended=None, offset=None, planes=None, boundary=None
) -> jnp.ndarray:
    """``-(grad P / rho)_i = -sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij`` ``[n, 2]``.

    With ``extended`` ``[n, c]`` and ``offset`` ``[n, c]``, an extended neighbour j
    (a dummy or a dry wall) enters row i with ``P_j = P_i + offset_ij``, the same extension the
    PPE used (see :func:`solve_pressure`), so that the corrector applies the
    gradient of the pressure the solve computed.

    With ``planes`` ``[n, c, 2, 2]`` (each neighbour's wall planes, zero for
    fluid; see :func:`off_plane_part`) the part ``2 P_i/rho_i^2 m_j grad W_ij``
    of a boundary neighbour keeps only its components normal to the wall.
    Summed over a wall lattice that part is ``2 P_i/rho_i^2`` times the gradient
    of the wall's kernel sum, normal to a continuous plane wall but with a
    tangential ripple of the lattice's period, which holds the water to the
    wall particles like an egg crate, with a force proportional to the
    pressure: in a standing wave (2 m tank, h0 = 0.21 m, dp = 0.02 m, from the
    linear potential flow) the bottom row decelerated at 0.42 m/s^2 against
    0.01 m/s^2 higher up, the bed row of a 1 m tank moved backwards at T/8,
    and 37 % of the wave's energy was gone after 0.3 s (T = 2.84 s). The
    still-water balance is unchanged: at rest the ripple sums to zero.
    """
    p_over = pressure / density**2
    p_over_j = gather(p_over, pairs.idx)
    if extended is not None:
        rho_j = jnp.where(extended, gather(density, pairs.idx), 1.0)
        p_over_j = jnp.where(extended, (pressure[:, None] + offset) / rho_j**2, p_over_j)
    s = p_over[:, None] + p_over_j
    terms = s[..., None] * pairs.grad_w
    if planes is not None:
        terms = terms - 2.0 * p_over[:, None, None] * off_plane_part(pairs.grad_w, planes, boundary)
    return -mass * jnp.sum(terms, axis=1)


def off_plane_part(grad_w, planes, boundary) -> jnp.ndarray:
    """``K_j grad_i W_ij - sum_k (grad_i W_ij . n_jk) n_jk`` ``[n, c, 2]``, K_j the number of planes of neighbour j.

    planes ``[n, c, 2, 2]``: the :func:`~isph_jax.scene.build.wall_planes` of
    each neighbour (zero for fluid neighbours and padding, which makes the
    result zero there); boundary ``[n, c]`` bool: which neighbours are wall or
    dummy particles (None: every row as if its boundary neighbours all had
    planes). Behind one plane wall this is the part of the kernel gradient
    along the wall. In the block behind a corner of the water the
    solid is the union of two half planes, each of whose kernel-gradient sums is
    normal to its wall; ``sum_k (g . n_k) n_k - (K - 1) g`` counts such a
    particle in both and takes the overlap off once (for a right-angled corner
    the block then drops out), and this function returns what is taken away.

    Nothing is taken away in a row that sees a boundary particle without
    planes (those near the ends of a slope, where the scene lattice and the
    lattice turned along the slope meet, see ``wall_planes``): there the
    boundary is not one lattice of plane walls, its sum along each wall is
    not zero in the continuum, and what balances it is the fluid's own sum
    (all of a particle's kernel gradients sum to the gradient of its kernel
    sum, which the PPE keeps level); taking it away leaves a force
    proportional to the pressure (measured on the steep slope's toe: see
    ``wall_planes``).
    """
    along = jnp.einsum("nca,ncka->nck", grad_w, planes)
    projected = jnp.einsum("nck,ncka->nca", along, planes)
    count = jnp.sum(jnp.any(planes != 0, axis=-1), axis=-1)
    part = count.astype(grad_w.dtype)[..., None] * grad_w - projected
    if boundary is None:
        return part
    plane_rows = ~jnp.any(boundary & (count == 0), axis=1)
    return jnp.where(plane_rows[:, None, None], part, 0.0)


def pore_pressure_acceleration(
    pairs: Pairs, pressure, density, mass, water_density, extended, offset, planes=None, boundary=None
):
    """``-(grad P)_i / rho_w = -(1/rho_w) sum_j V_j (P_i + P_j) grad_i W_ij`` ``[n, 2]``, ``V_j = m_j / rho_j``.

    The pressure gradient of a porous scene (see step.corrector): the pore
    water is accelerated by ``-grad P / rho_w``, and the volumes are the
    apparent ones, ``dp^2 / Nw_j``. Where every density is rho_w it is the
    symmetric form of :func:`pressure_acceleration` term by term. Written as
    ``P_i sum_j V_j grad W_ij + sum_j V_j P_j grad W_ij``, the first sum is the
    gradient of the Shepard sum ``sum_j V_j W_ij``, which is ~0 wherever the
    particles' spacing matches their apparent porosity, in the medium, in clear
    water and across the medium's surface alike. The form ``sum_j m_j (P_i /
    rho_i^2 + P_j / rho_j^2) grad W_ij`` instead balances ``(P / rho^2) grad
    rho`` of the particle distribution against the same term of the prescribed
    density: two large terms across the surface of the medium that cancel
    only as long as the distribution matches the porosity exactly (measured:
    the porous still-water tank blew up to 20 m/s within 10 steps).
    Dummies and dry walls enter with ``P_j = P_i + offset_ij`` as in :func:`pressure_acceleration`.
    """
    idx = pairs.idx
    p_j = jnp.where(extended, pressure[:, None] + offset, gather(pressure, idx))
    valid = idx < pressure.shape[0]
    volume = jnp.where(valid, mass / jnp.where(valid, gather(density, idx), 1.0), 0.0)
    terms = (volume * (pressure[:, None] + p_j) / water_density)[..., None] * pairs.grad_w
    if planes is not None:
        terms = terms - 2.0 * (volume * pressure[:, None] / water_density)[..., None] * off_plane_part(
            pairs.grad_w, planes, boundary
        )
    return -jnp.sum(terms, axis=1)


def renormalised_pressure_gradient(pairs: Pairs, pressure, density, mass, extended, offset):
    """``B_i^-1 sum_j V_j (P_j - P_i) grad_i W_ij`` ``[n, 2]`` [Pa/m], exact for linear P on any support.

    ``V_j = m_j / rho_j``; ``B_i = sum_j V_j grad_i W_ij (x) (r_j - r_i)``
    (kernel-gradient renormalisation; Bonet & Lok 1999). Dummies and dry walls
    enter with ``P_j = P_i + offset_ij``. Returns ``(gradient, ok)``; ``ok``
    ``[n]`` is false where ``B`` is near singular (neighbours that no longer
    span the plane: a droplet), and the gradient there is not to be used.
    """
    idx = pairs.idx
    valid = idx < pressure.shape[0]
    p_j = jnp.where(extended, pressure[:, None] + offset, gather(pressure, idx))
    volume = jnp.where(valid, mass / jnp.where(valid, gather(density, idx), 1.0), 0.0)
    b = moment_matrix(pairs, volume)
    g = jnp.einsum("nc,nca->na", volume * (p_j - pressure[:, None]), pairs.grad_w)
    det = b[:, 0, 0] * b[:, 1, 1] - b[:, 0, 1] * b[:, 1, 0]
    # A full support has det = c^2 ~ 0.93 and a half plane ~ 0.25: below 0.05 the
    # particle's neighbours no longer span the plane.
    ok = det > 0.05
    safe = jnp.where(ok, det, 1.0)
    grad = (
        jnp.stack([b[:, 1, 1] * g[:, 0] - b[:, 0, 1] * g[:, 1], -b[:, 1, 0] * g[:, 0] + b[:, 0, 0] * g[:, 1]], axis=-1)
        / safe[:, None]
    )
    return grad, ok


def renormalised_pressure_acceleration(pairs: Pairs, pressure, density, mass, extended, offset, inertia=None):
    """``-(renormalised grad P)_i / rho_i`` ``[n, 2]`` (:func:`renormalised_pressure_gradient`).

    ``inertia`` replaces ``rho_i`` in the division (the water density ``rho_w``
    in a porous medium, see :func:`laplacian_coefficients`). Used for
    free-surface particles (step.corrector): they carry P = 0 and see water on
    one side only, and the symmetric form then supplies only about half of the
    hydrostatic gradient, so surface particles sink until their summation
    density crosses theta and their Dirichlet flag flickers on and off
    (observed in still water). Returns ``(acceleration, ok)``; where not
    ``ok`` the caller keeps the symmetric form.
    """
    grad, ok = renormalised_pressure_gradient(pairs, pressure, density, mass, extended, offset)
    rho = density if inertia is None else inertia
    return -grad / (rho[:, None] if jnp.ndim(rho) else rho), ok


def cut_support_correction(pairs: Pairs, coeff, gradient) -> jnp.ndarray:
    """``(sum_j b_ij r_ij) . G_i`` ``[n]``: the SPH Laplacian's error for a linear field of gradient G_i.

    For ``P`` linear, ``P_j - P_i = -G . r_ij`` (``r_ij = r_i - r_j``), so the
    Laplacian of the module docstring returns ``-(sum_j b_ij r_ij) . G``
    instead of zero. The first moment ``sum_j b_ij r_ij`` vanishes on a full,
    symmetric support (and the dummies complete it at walls), but not where the
    support is cut by the free surface: there the hydrostatic field itself is
    not a solution of the discrete equation. Subtracting this term from the
    source (with G the renormalised gradient of the previous step's pressure,
    exact for linear P on a cut support) makes the equation consistent for
    linear fields while the operator stays the same symmetric matrix.

    Measured on still water (tank 0.2 m x 0.3 m deep, dp = 0.01 m, RMS fluid
    speed at 1 s): 0.13 -> 0.05 mm/s at h = 1.2 dp and 11.9 -> 0.26 mm/s at
    h = 1.714 dp (the clear water of a porous scene) with theta = 0.9, 9.1 ->
    0.08 mm/s at h = 1.4 dp with theta = 0.97. Without it the surface row rose steadily (0.4 mm in
    1 s at 1.2 dp, 1 mm in 0.6 s at 1.714 dp) and the rows below it moved in
    alternation until a standing wave took over: the surface row is a
    Dirichlet row, and the pressure below it settled where the velocity
    divergence of the rising row balanced the Laplacian's error.

    Under the swash of a breaking wave it is what makes the wall pressure
    hydrostatic: without it in the wall rows the 2 - 4 cm of swash on the
    1:20 slope (dp = 0.02 m, H/h0 = 0.28) floated on 0.4 - 7.3 kPa. With it
    the swash sits on the bed, and the breaking waves on that slope ran up a
    third lower (dp = 0.01 m, R/h0 0.271 / 0.348 at H/h0 = 0.188 / 0.28
    against 0.374 / 0.514 without) until the bed rows of the divergence
    (:func:`impermeable_part`) took away the bed's friction (dp = 0.02 m,
    H/h0 = 0.28: 0.291 -> 0.397; 0.462 without the correction); see the
    docs/known-limitations.md.
    """
    moment = jnp.sum(coeff[..., None] * pairs.dx, axis=1)
    return jnp.sum(moment * gradient, axis=-1)
