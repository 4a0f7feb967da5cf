"""Porosity-aware free-surface detection (Tsurudome et al., [T14-T17]), PHYSICS.md section 6."""

from __future__ import annotations

import jax.numpy as jnp

from ..kernels import wendland_c2
from ..pairs import Pairs, gather, moment_matrix


def surface_density_ratio(pairs: Pairs, dp, lattice_sum) -> jnp.ndarray:
    """``rho_fs_i / rho_ref_i`` ``[n]`` for a scene without porous media.

    ``rho_fs_i = sum_j rho_j (dp/sqrt(Nw_j))^2 W_ij`` over fluid and boundary
    particles, ``rho_ref_i`` the same sum over a full virtual lattice of spacing
    ``dp/sqrt(Nw_i)`` with particle i's density. With Nw = 1 everywhere both
    densities cancel and the ratio is ``dp^2 sum_j W_ij / lattice_sum``, where
    ``lattice_sum = dp^2 sum_lattice W`` (see ``kernels.lattice_kernel_sum``):
    exactly 1 for a particle with a full, undisturbed support.
    """
    return dp**2 * jnp.sum(pairs.w, axis=1) / lattice_sum


def porous_surface_ratio(pairs: Pairs, volume, lattice_sum) -> jnp.ndarray:
    """``rho_fs_i / rho_ref_i`` ``[n]`` in a scene with a porous medium: ``sum_j V_j W_ij / lattice_sum_i``.

    ``V_j = (dp / sqrt(Nw_j))^2`` is particle j's apparent volume ``m / rho_j``
    and ``lattice_sum_i`` the virtual-lattice sum at particle i's spacing, so
    this is ``rho_fs / rho_ref`` of PHYSICS.md section 6 with each ``rho_j``
    taken as the water density of the pore water (``rho_ref_i = rho_w
    lattice_sum_i``): 1 for a full, undisturbed support in clear water and
    inside a saturated medium alike, where the classical ``sum m W / rho_w``
    reads Nw and flags the whole medium. Weighting each neighbour by its own
    volume also keeps the ratio at 1 across the medium's surface, where the
    spacing changes by ``1/sqrt(Nw)`` within one kernel support; it is the
    same Shepard sum whose gradient the pressure force of a porous scene
    contains (:func:`~isph_jax.pressure.pore_pressure_acceleration`).
    """
    return jnp.sum(gather(volume, pairs.idx) * pairs.w, axis=1) / lattice_sum


def local_spacing_surface_ratio(pairs: Pairs, volume, h, porosity, local_porosity, lattice_sum) -> jnp.ndarray:
    """Section 6's ``rho_fs_i / rho_ref_i`` ``[n]`` with the kernel at each particle's own lattice: ``sum_j V_j W(r_ij, h_i) / lattice_sum``.

    ``h_i = h sqrt(Nw / Nw_i) = h_over_dp dp / sqrt(Nw_i)`` [m] is the smoothing
    length the scene's rule of section 1 gives the lattice of spacing
    ``dp / sqrt(Nw_i)`` that particle i sits on (``h`` the scene's, ``porosity``
    Nw the medium's, ``local_porosity`` ``[n]`` Nw_i: h inside the medium,
    ``sqrt(Nw) h`` in clear water); ``lattice_sum``: ``s^2 sum W``
    over that lattice at ``s / h = 1 / h_over_dp``, the same for every Nw.
    ``volume`` ``[n]``: V_j as in :func:`porous_surface_ratio`, which this equals
    deep in the medium. A porous scene needs this because its h (section 1)
    is ``1 / sqrt(Nw)`` = 1.43 times wider than its clear water's lattice asks
    for: at h = 1.71 dp the support of the second row of a flat surface misses
    5.4 % of its lattice sum (0.4 % at 1.2 dp), so with theta anywhere in the
    range [0.95, 1) that row sits within a few per cent of the threshold and
    its flags switch on and off together as the rows breathe (measured in
    still water 0.3 m deep at dp = 0.01 m, h = 1.71 dp: the whole second row
    flagged at 0.02 s, none from 0.03 s, 24 of its 56 particles at 0.08 s:
    each switch a jump of the Dirichlet boundary by a row; RMS speed 0.0056 m/s
    at 0.1 s, 0.0005 m/s with this test, which flags the top row only). With the kernel
    at the particle's own lattice the threshold means what it means in a
    scene without a medium, inside the medium and out. ``h_i <= h``, so the
    scene's neighbour lists hold every pair. The narrow kernel also sees the
    small gaps where the medium's lattice meets the clear water's (at t = 0 in
    the porous still-water tank 24 particles within 2 dp of the block's faces,
    down to 0.07 m above the bed, read 0.84 - 0.97, where the scene's h gives
    0.973 or more), so the step flags a particle only where both ratios are below theta
    (:func:`porous_free_surface_ratio`).
    """
    local_h = h * jnp.sqrt(porosity / local_porosity)
    valid = pairs.idx < pairs.idx.shape[0]
    w = jnp.where(valid, wendland_c2(pairs.r2, local_h[:, None]), 0.0)
    return jnp.sum(gather(volume, pairs.idx) * w, axis=1) / lattice_sum


def porous_free_surface_ratio(
    fill, pairs: Pairs, volume, h, porosity, local_porosity, surface_lattice_sum
) -> jnp.ndarray:
    """The ratio a porous scene's step compares with theta ``[n]``: the larger of the two widths' ratios.

    ``fill``: :func:`porous_surface_ratio` at the scene's h (the step's
    compression measure, so it is passed in rather than summed again); the
    other is :func:`local_spacing_surface_ratio` at each particle's own
    lattice: a particle is on the free surface when its support is short at both widths.
    The narrow one tells a flat surface's top row (0.79 - 0.89 at dp = 0.01 m in
    the porous still-water tank) from the second (0.996, where the scene's h
    reads 0.946 - 0.961); the scene's h bridges the gaps where the lattices meet.
    """
    narrow = local_spacing_surface_ratio(pairs, volume, h, porosity, local_porosity, surface_lattice_sum)
    return jnp.maximum(fill, narrow)


def support_moment(pairs: Pairs, volume, gradient_factor) -> jnp.ndarray:
    """Smallest eigenvalue of the support's moment ``M_i = sum_j V_j (r_j - r_i) (x) grad_i W_ij`` ``[n]``, divided by its lattice value.

    ``M_i`` is :func:`~isph_jax.pairs.moment_matrix`, the matrix that a
    renormalised gradient inverts; its trace is the spread ``div r`` of the surface indicator of Lee et al.
    (2008). Its smallest eigenvalue is the fraction of a full support that
    particle i has in its emptiest direction: 1 in full water, exactly 1/2 in
    the top row of a flat free surface (the row itself adds nothing to the
    normal moment, the water below half of it), 0.93 one row down (hexagonal
    lattice, h = 1.2 dp). A neighbour at distance r counts with ``r |dW/dr|``,
    which vanishes as r -> 0, so particles bunched along a direction do
    not fill another: a sheet one particle thick on a bed, with four of its
    particles bunched to 0.35 - 0.45 dp, reads 0.50 (the bed fills the
    lower half, the bunching only the tangential moment), where its density
    ratio is 1.19 - 1.38 and its spread ``div r`` 1.49 - 1.67, both reading
    water. Two particles of full water pushed to 0.3 dp from each other read 0.80 - 0.82.
    ``volume`` ``[n]``: V_j [m^2].
    """
    m = moment_matrix(pairs, gather(volume, pairs.idx))
    mxx, mzz, mxz = m[:, 0, 0], m[:, 1, 1], m[:, 0, 1]
    return ((mxx + mzz) / 2 - jnp.sqrt((mxx - mzz) ** 2 / 4 + mxz**2)) / gradient_factor


def free_surface_mask(ratio, theta, moment, moment_threshold, candidates) -> jnp.ndarray:
    """Particles with ``ratio < theta`` or ``moment < moment_threshold`` among ``candidates`` ``[n]`` bool.

    ``moment`` is :func:`support_moment`. A clump of a few particles in a
    spray or a sheet of swash one particle thick has a summation density
    above theta (two particles 0.3 dp apart count almost twice) and would
    otherwise be solved as interior water with a support empty on one side:
    with no Dirichlet row near, its few PPE coefficients turn the compression
    into a pressure spike. ``moment_threshold = 0`` leaves the density test
    of section 6 alone.
    """
    return candidates & ((ratio < theta) | (moment < moment_threshold))


def unsupported(pairs: Pairs, surface, fluid) -> jnp.ndarray:
    """Fluid particles none of whose neighbours holds them up ``[n]`` bool: every other neighbour is on the
    free surface, or none is fluid.

    A neighbour is another particle within the kernel's support (``W > 0``);
    ``surface`` ``[n]`` the particles flagged so far (fluid only); a boundary
    neighbour or an unflagged fluid neighbour holds a particle up. The centre of a droplet of
    seven particles (one hexagonal ring round it) passes both tests of
    :func:`free_surface_mask`: at h = 1.2 dp its ring and the next, empty shells
    leave a summation-density ratio of 0.974 and a moment of 0.8. As interior
    water inside a ring of Dirichlet P = 0 its PPE row turns the drop's
    expansion into tens of kPa of suction, the flag flickers as the drop
    contracts and expands, and the drop blows up (observed on the 1:20 slope,
    H/h0 = 0.188, dp = 0.02 m: -10 kPa, then -70 kPa, then -1.3e9 Pa within
    35 steps at x = 5.95 m, 2 dp above the bed). Water with at least one
    unflagged neighbour or a wall in reach is left as it is, unless it has no
    fluid neighbour at all: a lone drop on a wall is free surface however
    full of wall particles its support is (on the steep slope, H/h0 = 0.25,
    dp = 0.01 m, such a drop pressed into the beach face's lattice read as
    interior water at t = 3.76 s, solved to 279 kPa and was thrown out of the
    domain at 19 m/s).
    """
    n = surface.shape[0]
    others = (pairs.w > 0) & (pairs.idx != jnp.arange(n)[:, None])
    holds = others & ~gather(surface, pairs.idx)
    water = others & gather(fluid, pairs.idx)
    return fluid & ~(jnp.any(holds, axis=1) & jnp.any(water, axis=1))
