"""Apparent porosity and density of porous media [T5-T9], PHYSICS.md section 3.

Porous particles mark where the medium is, on a lattice of spacing
``s_p = dp / sqrt(Nw)``. Particle i sees the porous-medium density
``rho_p_i = sum_j m_p W_ij`` over porous particles j, and

    Nw_i = 1 - (1 - Nw) rho_p_i / rho_p,   clipped to [Nw, 1],

``rho_p`` the same sum deep inside the medium. The ratio ``f_i = rho_p_i /
rho_p`` (the *fill*: 0 in clear water, 1 deep in the medium) depends only on
where i is, never on time, because porous particles never move. It is
therefore computed once, exactly, at the nodes of a fine grid (spacing
``dp / 4``; :func:`fill_grid`, host side) and interpolated bilinearly at the
particle positions every step (:func:`fill_at`): the porous particles take no
part in the neighbour lists and cost nothing per step. The interpolation error
is below 5e-3 of the fill at worst and 1e-3 RMS (tests/test_porous.py
compares it with the direct sum), 2.4e-3 at worst in porosity at Nw = 0.49. ``Nw`` itself stays a traced parameter, so runs are differentiable in it.

Lattice factors. A particle in the medium has neighbours at spacing
``dp / sqrt(Nw_i)``, so ``h`` spans a different number of spacings than in
clear water (``kappa = h sqrt(Nw_i) / dp``: 1.2 deep in the medium, 1.71 in
clear water at Nw = 0.49). The discrete kernel sum, gradient and Laplacian
factors that normalise SPH sums on the undisturbed lattice (see
:mod:`isph_jax.kernels`) depend on kappa; they are tabulated once per scene
over the range of kappa it can see and interpolated per particle
(:func:`lattice_factors`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels import SUPPORT, wendland_c2

GRID_SPACING_DP = 0.25
"""Spacing of the fill grid in particle spacings dp."""

TABLE_POINTS = 65
"""Points of the lattice-factor tables over kappa."""


class Medium(NamedTuple):
    """Static data of the porous medium of a scene (device arrays).

    origin ``[2]`` [m] and spacing [m] of the fill grid, fill ``[gx, gz]``
    (0 outside the grid's outer ring); kappa ``[m]`` increasing, and the
    lattice kernel sum, gradient and Laplacian factors at each kappa ``[m]``.
    """

    origin: jnp.ndarray
    spacing: jnp.ndarray
    fill: jnp.ndarray
    kappa: jnp.ndarray
    lattice_sum: jnp.ndarray
    gradient_factor: jnp.ndarray
    laplacian_factor: jnp.ndarray


class Local(NamedTuple):
    """Per-particle medium quantities of one step ``[n]``.

    porosity Nw_i; density: apparent density ``Nw_i rho_w`` [kg/m^3];
    lattice_sum, gradient_factor, laplacian_factor: the lattice normalisations
    at the particle's local spacing (scalars broadcast when there is no medium).
    """

    porosity: jnp.ndarray
    density: jnp.ndarray
    lattice_sum: jnp.ndarray
    gradient_factor: jnp.ndarray
    laplacian_factor: jnp.ndarray


def kozeny_carman(grain_diameter, porosity):
    """Intrinsic permeability ``Kp = D^2 Nw^3 / (150 (1 - Nw)^2)`` [m^2] (section 4)."""
    return grain_diameter**2 * porosity**3 / (150.0 * (1.0 - porosity) ** 2)


def fill_at(medium: Medium, position, xp=jnp) -> jnp.ndarray:
    """Bilinear interpolation of the fill at ``position`` ``[n, 2]``; 0 off the grid.

    ``xp=numpy`` (with the medium's arrays in numpy) evaluates it on the host;
    so do ``xp`` of :func:`apparent_porosity` and :func:`lattice_factors`.
    """
    g = (position - medium.origin) / medium.spacing
    nx, nz = medium.fill.shape
    i0 = xp.floor(g).astype(xp.int32)
    t = g - i0
    # The grid's outer ring is zero (it extends 2h beyond the last porous particle),
    # so clamping the cell index reads zero for any point off the grid.
    ix = xp.clip(i0[:, 0], 0, nx - 2)
    iz = xp.clip(i0[:, 1], 0, nz - 2)
    off = xp.any((i0 < 0) | (i0 > xp.array([nx - 2, nz - 2])), axis=1)
    tx, tz = t[:, 0], t[:, 1]
    f = medium.fill
    value = (
        (1 - tx) * (1 - tz) * f[ix, iz]
        + tx * (1 - tz) * f[ix + 1, iz]
        + (1 - tx) * tz * f[ix, iz + 1]
        + tx * tz * f[ix + 1, iz + 1]
    )
    return xp.where(off, 0.0, value)


def apparent_porosity(fill, porosity, xp=jnp) -> jnp.ndarray:
    """``Nw_i = 1 - (1 - Nw) f_i`` clipped to ``[Nw, 1]`` (section 3)."""
    return xp.clip(1.0 - (1.0 - porosity) * fill, porosity, 1.0)


def lattice_factors(medium: Medium, local_porosity, h, dp, xp=jnp):
    """``(lattice_sum, gradient_factor, laplacian_factor)`` ``[n]`` at ``kappa = h sqrt(Nw_i) / dp``."""
    kappa = h * xp.sqrt(local_porosity) / dp

    def at(table):
        return xp.interp(kappa, medium.kappa, table)

    return at(medium.lattice_sum), at(medium.gradient_factor), at(medium.laplacian_factor)


def local_medium(
    medium: Medium | None, position, params, periodic: tuple[float, float] | None = None, fluid=None
) -> Local:
    """Porosity, apparent density and lattice normalisations of every particle at ``position``.

    ``periodic = (x0, L)``: x is periodic with period L from x0 (positions are
    wrapped into the period before the fill is read). ``fluid`` ``[n]`` bool:
    the other particles (the solid boundary, which always sits on the
    clear-water lattice, see ``scene.build.porous_container``) count as clear, Nw = 1.
    """
    n = position.shape[0]
    ones = jnp.ones(n, position.dtype)
    if medium is None:
        return Local(
            ones,
            params.density * ones,
            params.lattice_sum * ones,
            params.gradient_factor * ones,
            params.laplacian_factor * ones,
        )
    if periodic is not None:
        x0, length = periodic
        position = position.at[:, 0].set(x0 + jnp.mod(position[:, 0] - x0, length))
    nw = apparent_porosity(fill_at(medium, position), params.porosity)
    if fluid is not None:
        nw = jnp.where(fluid, nw, 1.0)
    lsum, grad, lap = lattice_factors(medium, nw, params.h, params.dp)
    return Local(nw, params.density * nw, lsum, grad, lap)


CLOSEST_DP = 0.8
"""Closest approach of two particles the initial relaxation allows, in dp."""

RELAX_ITERATIONS = 300
"""Iterations of the initial relaxation at lattice seams (:func:`relax_interfaces`)."""


def relax_interfaces(
    position,
    movable,
    interior,
    medium: Medium,
    params,
    spec,
    fluid,
    pressure,
    iterations: int = RELAX_ITERATIONS,
):
    """Initial positions ``[n, 2]`` with the lattice mismatch at the medium's surface relaxed away.

    Clear water and the medium sit on two lattices (spacing dp and dp/sqrt(Nw))
    that cannot continue each other along an arbitrary boundary. As built, the
    particles beside it see a kernel sum up to 25 % short of what their
    porosity asks for, and the pore-pressure force of the hydrostatic field
    (:func:`~isph_jax.pressure.pore_pressure_acceleration`) does not balance
    gravity there: its term ``P_i sum_j V_j grad W_ij`` is large wherever the
    arrangement does not match the apparent volumes (measured on the porous
    still-water tank at dp = 0.01 m: 20.7 m/s^2 RMS over the fluid deeper than
    3h, 120 m/s^2 at worst, at the foot of the block). The same holds where
    the lattice turned along a solid slope meets the scene lattice (kernel
    sums up to 25 % too high as built; ``medium`` None: clear water only).

    Before the run, the ``movable`` particles (``[n]`` bool: fluid near the
    regions' outlines and the slopes' seams) are moved by Adam steps of 0.02 dp to minimise, over
    the ``interior`` particles (``[n]`` bool: fluid whose support lies inside
    the water),

        sum_i |a_i - e_i|^2 / g^2 + 100 sum_i (ratio_i - 1)^2 + sum_pairs (1 - d / (0.8 dp))_+^2,

    ``a_i`` the pore-pressure acceleration of the initial pressure field
    (``pressure`` ``[n]``, hydrostatic, moved with the particles) and ``e_i``
    the renormalised gradient of the same values, exact for a linear field
    (:func:`~isph_jax.pressure.renormalised_pressure_acceleration`; ``-g`` for
    still water); boundary neighbours take the dummies' extension ``P_j = P_i +
    rho_w g . (r_j - r_i)``. ``ratio`` is the
    volume-weighted free-surface ratio
    (:func:`~isph_jax.physics.free_surface.porous_surface_ratio`), which the
    PPE's density term drives to 1 (the weight 100 makes a 1 % misfit cost as
    much as an imbalance of 0.1 g); the last term keeps pairs at least
    :data:`CLOSEST_DP` dp apart. The run therefore starts close to the
    discrete equilibrium of the momentum equation it integrates, and the
    conservative pore-pressure form can be used at every interior particle.
    Measured on the porous still-water tank at dp = 0.01 m (300
    iterations), over the fluid deeper than 3h, before the gaps were filled
    (:func:`interface_gaps`, which now runs first): the RMS imbalance falls from
    20.7 to 1.9 m/s^2 (largest 120 -> 11), while the ratio spreads more than
    when it alone is minimised ([0.90, 1.00] against [0.979, 1.030]) and the
    closest pair comes to 0.47 dp; with the gaps filled the ratio of the
    particles deeper than 2h ends in [0.973, 1.000]; a ten times larger ratio weight (with a
    hundred times larger pair weight) gave the same motion over 0.6 s. Wall
    particles never move; the neighbour lists are rebuilt every 25 iterations.
    """
    import optax

    from .. import neighbours
    from ..pairs import gather, pair_geometry
    from ..pressure import pore_pressure_acceleration, renormalised_pressure_acceleration
    from .free_surface import porous_surface_ratio

    movable = jnp.asarray(movable)[:, None]
    interior = jnp.asarray(interior)
    fluid = jnp.asarray(fluid)
    start = jnp.asarray(position)
    pressure = jnp.asarray(pressure, start.dtype)
    periodic = None if spec.periodic_length is None else (spec.origin[0], spec.periodic_length)
    g2 = jnp.sum(params.gravity**2)

    def energy(r, idx):
        local = local_medium(medium, r, params, periodic, fluid)
        pairs = pair_geometry(r, idx, params.h, spec.periodic_length)
        ratio = porous_surface_ratio(pairs, params.mass / local.density, local.lattice_sum)
        # The initial (hydrostatic) field moves with the particles: P_i + rho_w g . (r_i - r0_i);
        # a boundary neighbour takes the extension the step gives a dummy, P_i + rho_w g . (r_j - r_i).
        p = pressure + params.density * jnp.sum((r - start) * params.gravity, axis=-1)
        offset = -params.density * jnp.sum(pairs.dx * params.gravity, axis=-1)
        args = (pairs, p, local.density, params.mass)
        boundary = gather(~fluid, idx)
        a = pore_pressure_acceleration(*args, params.density, boundary, offset) / local.gradient_factor[:, None]
        exact, ok = renormalised_pressure_acceleration(*args, boundary, offset, params.density)
        imbalance = jnp.where(ok, jnp.sum((a - exact) ** 2, axis=-1), 0.0) / g2
        other = (idx < r.shape[0]) & (idx != jnp.arange(r.shape[0])[:, None])
        d2 = jnp.where(other, pairs.r2, 1.0)
        close = jnp.clip(1.0 - jnp.sqrt(d2) / (CLOSEST_DP * params.dp), 0.0, None)
        misfit = jnp.where(interior, imbalance + 100.0 * (ratio - 1.0) ** 2, 0.0)
        return jnp.sum(misfit) + jnp.sum(jnp.where(other, close**2, 0.0))

    opt = optax.adam(0.02 * params.dp)

    @jax.jit
    def iterate(r, state, idx):
        g = jnp.where(movable, jax.grad(energy)(r, idx), 0.0)
        update, state = opt.update(g, state)
        return r + update, state

    updates: dict = {}

    def listed(r, spec):
        if spec not in updates:
            updates[spec] = jax.jit(lambda x: neighbours.update(x, spec))
        return updates[spec](r)

    r = start
    state = opt.init(r)
    for it in range(iterations):
        if it % 25 == 0:
            idx, overflow, _ = listed(r, spec)
            while bool(overflow):
                spec = neighbours.grow(spec)
                idx, overflow, _ = listed(r, spec)
        r, state = iterate(r, state, idx)
    return r


# ---------------------------------------------------------------------------
# Host side: computed once per scene (numpy).


def kernel_sums(points: np.ndarray, sources: np.ndarray, h: float, weights: np.ndarray | None = None) -> np.ndarray:
    """``sum_j w_j W(|points_i - sources_j|)`` ``[len(points)]``, exactly (host, chunked); ``w_j = 1`` by default."""
    from scipy.spatial import cKDTree

    tree = cKDTree(sources)
    out = np.zeros(len(points))
    chunk = 400_000
    for start in range(0, len(points), chunk):
        part = points[start : start + chunk]
        pairs = cKDTree(part).sparse_distance_matrix(tree, SUPPORT * h, output_type="coo_matrix")
        w = wendland_c2(pairs.data**2, h, np)
        if weights is not None:
            w = w * weights[pairs.col]
        out[start : start + chunk] = np.bincount(pairs.row, weights=w, minlength=len(part))
    return out


GAP_CLEARANCE_DP = 0.5
"""Water is added at porous interfaces only where no particle is closer than this many dp."""


def enclosed(points: np.ndarray, occupied, radius: float, spacing: float, directions: int = 16) -> np.ndarray:
    """``[len(points)]`` bool: points whose whole circle of ``radius`` is occupied (host).

    ``occupied``: a ``cKDTree`` of the particles that count (water and solid);
    a point is enclosed when each of ``directions`` points on the circle has
    one of them within ``spacing``. A free surface (water line, a column's
    face, dry medium) within ``radius`` leaves part of the circle empty.
    """
    angle = np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False)
    ring = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    probe = (np.asarray(points)[:, None, :] + ring[None]).reshape(-1, 2)
    distance = occupied.query(probe, distance_upper_bound=spacing)[0]
    return np.all(np.isfinite(distance).reshape(len(points), directions), axis=1)


def interface_gaps(position, fluid, movable, medium: Medium, params, spacing: float) -> np.ndarray:
    """Points ``[m, 2]`` at which to add water so that the fluid beside the medium's surface is full (host).

    Clear water and the medium sit on two lattices (spacing dp and
    dp/sqrt(Nw)) that cannot continue each other, and the clear-lattice
    particles that come too close to the porous ones are dropped
    (``scene.build.OVERLAP_DP``): the ``movable`` particles (``[n]`` bool,
    fluid within 3h of the medium's outline and more than 2h below the water
    line, see ``scene.build.relax_masks``) then see a volume fraction
    ``ratio_i = sum_j V_j W_ij / lattice_sum_i`` below 1, the more so the
    nearer the face (down to 0.75 as built). The free-surface test flags
    particles below ``theta`` deep in the water, and the PPE's density term
    squeezes the band until it is full, lowering the water line. The missing
    volume is ``sum_i V_i (1 - ratio_i)`` over the movable particles (the
    kernel weights of a particle sum to about 1 over its neighbours); it is
    filled one particle at a time, each at the emptiest point (least
    ``ratio``) of a grid of dp/4 among the movable particles that has no
    particle within :data:`GAP_CLEARANCE_DP` dp, until less than half a
    particle's volume is missing. Only points and particles whose whole
    support is water or solid count (:func:`enclosed`, ``spacing`` the coarser
    of the two lattices): a free face near the medium, such as the
    reservoir's face before the dam of the porous dam break, is not a gap.
    Measured on the porous still-water tank at dp = 0.01 m: 18 particles
    added; after the relaxation none of the 1301 particles deeper than 2h is
    below theta = 0.97 (195 of 1283 without them).
    """
    from scipy.spatial import cKDTree

    h, dp = float(params.h), float(params.dp)
    mass, rho = float(params.mass), float(params.density)
    pos = np.asarray(position, np.float64)
    fluid, movable = np.asarray(fluid, bool), np.asarray(movable, bool)
    if not movable.any():
        return np.zeros((0, 2))

    def medium_at(points, is_fluid):
        loc = local_medium(medium, jnp.asarray(points), params, None, jnp.asarray(is_fluid))
        return np.asarray(loc.porosity, np.float64), np.asarray(loc.lattice_sum, np.float64)

    tree = cKDTree(pos)
    volume = mass / (rho * medium_at(pos, fluid)[0])

    def ratio(points, lattice_sum):
        return kernel_sums(points, pos, h, volume) / lattice_sum

    support = SUPPORT * h
    movable = movable & fluid
    movable[movable] = enclosed(pos[movable], tree, support, spacing)
    if not movable.any():
        return np.zeros((0, 2))
    band = pos[movable]
    _, band_sum = medium_at(band, np.ones(len(band), bool))
    missing = float(np.sum(volume[movable] * (1.0 - ratio(band, band_sum))))
    step = 0.25 * dp
    lo, hi = band.min(axis=0), band.max(axis=0)
    grid = np.stack(np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step)), -1).reshape(-1, 2)
    near_band = cKDTree(band).query(grid)[0] <= dp
    grid = grid[near_band & (tree.query(grid)[0] >= GAP_CLEARANCE_DP * dp)]
    grid = grid[enclosed(grid, tree, support, spacing)]
    if not len(grid):
        return np.zeros((0, 2))
    grid_nw, grid_sum = medium_at(grid, np.ones(len(grid), bool))
    held = ratio(grid, grid_sum)
    free = np.ones(len(grid), bool)
    grid_tree = cKDTree(grid)
    added = []
    while free.any():
        k = int(np.argmin(np.where(free, held, np.inf)))
        v = mass / (rho * grid_nw[k])
        if missing < 0.5 * v or held[k] >= 1.0:
            break
        added.append(grid[k])
        missing -= v
        near = np.asarray(grid_tree.query_ball_point(grid[k], support), int)
        held[near] += v * kernel_sums(grid[near], grid[k : k + 1], h) / grid_sum[near]
        free[np.asarray(grid_tree.query_ball_point(grid[k], GAP_CLEARANCE_DP * dp), int)] = False
    return np.array(added).reshape(-1, 2)


def fill_grid(markers: np.ndarray, h: float, dp: float, interior_sum: float):
    """``(origin [2], spacing, fill [gx, gz])`` of the porous particles ``markers`` ``[m, 2]``.

    The grid (spacing :data:`GRID_SPACING_DP` dp) covers the markers plus
    ``2h`` and one spare node on every side, so its outer ring is exactly zero.
    ``fill = rho_p_i / rho_p`` is the exact kernel sum over the markers
    divided by ``interior_sum``, the same sum at a site deep inside a uniformly
    filled region of the markers' lattice.
    """
    spacing = GRID_SPACING_DP * dp
    lo = markers.min(axis=0) - SUPPORT * h - spacing
    hi = markers.max(axis=0) + SUPPORT * h + spacing
    shape = tuple(math.ceil((b - a) / spacing) + 1 for a, b in zip(lo, hi, strict=True))
    X, Z = np.meshgrid(lo[0] + spacing * np.arange(shape[0]), lo[1] + spacing * np.arange(shape[1]), indexing="ij")
    nodes = np.stack([X.ravel(), Z.ravel()], axis=1)
    return lo, spacing, (kernel_sums(nodes, markers, h) / interior_sum).reshape(shape)


def factor_tables(kappa_lo: float, kappa_hi: float, arrangement: str, correction: bool):
    """``(kappa, lattice_sum, gradient_factor, laplacian_factor)`` tables over ``[kappa_lo, kappa_hi]``."""
    from ..kernels import lattice_gradient_factor, lattice_kernel_sum, lattice_laplacian_factor

    kappa = np.linspace(kappa_lo, kappa_hi, TABLE_POINTS)
    lsum = np.array([lattice_kernel_sum(1.0 / k, arrangement) for k in kappa])
    if correction:
        grad = np.array([lattice_gradient_factor(1.0 / k, arrangement) for k in kappa])
        lap = np.array([lattice_laplacian_factor(1.0 / k, arrangement) for k in kappa])
    else:
        grad = lap = np.ones_like(kappa)
    return kappa, lsum, grad, lap


class HostMedium:
    """The medium's porosity for measurements on frames (gauges, profiles): numpy in and out.

    The same fill and lattice tables as :func:`local_medium`, for a medium of
    porosity ``porosity`` at smoothing length ``h`` and spacing ``dp``.
    """

    def __init__(self, medium: Medium, porosity: float, h: float, dp: float):
        # numpy throughout: frames differ in shape, and jax would compile each one anew.
        self.medium = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float64), medium)
        self.nw, self.h, self.dp = float(porosity), float(h), float(dp)

    def porosity(self, points) -> np.ndarray:
        fill = fill_at(self.medium, np.asarray(points, np.float64), np)
        return apparent_porosity(fill, self.nw, np)

    def lattice_sum(self, local_porosity) -> np.ndarray:
        nw = np.asarray(local_porosity, np.float64)
        return lattice_factors(self.medium, nw, self.h, self.dp, np)[0]
