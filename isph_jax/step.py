"""One ISPH projection step (PHYSICS.md section 5), composed from the physics rooms.

:func:`make_step` takes the static structure (which terms are on, the
neighbour grid and capacities, the CG iteration cap) and returns a pure
function ``step(state, particles, params, dt) -> (state, StepInfo)`` of
arrays only, so that it can be jitted, scanned, vmapped and differentiated.
What a scene does not use (SPS turbulence) is not traced at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp

from . import neighbours, wavemaker
from .neighbours import NeighbourSpec
from .pairs import Pairs, gather, pair_geometry
from .physics.free_surface import (
    free_surface_mask,
    porous_free_surface_ratio,
    porous_surface_ratio,
    support_moment,
    surface_density_ratio,
    unsupported,
)
from .physics.porosity import Local, local_medium
from .physics.resistance import ergun_coefficients, implicit_drag
from .physics.turbulence import sps_divergence, sps_stress_over_density, velocity_gradient
from .physics.viscosity import laminar_viscosity, no_slip_factor
from .physics.walls import MIN_WALL_GAP, no_penetration, wall_gap
from .pressure import (
    bed_rows,
    cut_support_correction,
    dry_walls,
    dummy_pressure,
    laplacian_coefficients,
    pore_pressure_acceleration,
    pore_water_divergence,
    ppe_source,
    pressure_acceleration,
    renormalised_pressure_acceleration,
    renormalised_pressure_gradient,
    solve_pressure,
    summation_density,
    velocity_divergence,
)
from .state import Flag, Params, Particles, State


@dataclass(frozen=True)
class StepConfig:
    """Static structure of a step: changing any field recompiles.

    neighbours: grid and capacities; turbulence: SPS term on; ppe_maxiter:
    CG iteration cap; paddle: the piston wavemaker's motion (``"exact"`` or
    ``"linear"``, see :mod:`isph_jax.wavemaker`), or None for no paddle;
    porous: how the Ergun drag is weighted (``"local"``, ``"indicator"`` or ``"interior"``,
    see :mod:`isph_jax.physics.resistance`), or None for a scene without a
    porous medium (no porosity, no drag compiled in); surface_suction: keep
    the negative pressures the PPE gives rows whose support reaches the free
    surface (False: they are set to zero, see :func:`pressure_solve`).
    """

    neighbours: NeighbourSpec
    turbulence: bool
    ppe_maxiter: int
    paddle: str | None = None
    porous: str | None = None
    surface_suction: bool = False


class StepInfo(NamedTuple):
    """Diagnostics of one step: failure bits, PPE true relative residual, natural next dt.

    neighbours: the ``[n, capacity]`` neighbour list the step used (built at
    the positions the step started from), for measurements after the step.
    """

    flags: jnp.ndarray
    residual: jnp.ndarray
    dt_next: jnp.ndarray
    neighbours: jnp.ndarray


def _max_norm(v, mask):
    return jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum(v * v, axis=-1), 0.0)))


def time_step(max_speed, max_accel, params: Params):
    """``dt = min(C_cfl h / max|u|, C_f sqrt(h / max|a|), C_visc h^2 / nu, dt_max)`` (section 5.7)."""
    h = params.h
    tiny = jnp.finfo(max_speed.dtype).tiny
    dt = jnp.minimum(params.dt_max, params.cfl * h / jnp.maximum(max_speed, tiny))
    dt = jnp.minimum(dt, params.force_factor * jnp.sqrt(h / jnp.maximum(max_accel, tiny)))
    return jnp.minimum(dt, params.viscous_factor * h**2 / jnp.maximum(params.viscosity, tiny))


class PressureSystem(NamedTuple):
    """The PPE of one step, assembled at the intermediate positions r*.

    pairs: pair geometry at r*; coeff ``[n, c]`` Laplacian coefficients;
    source ``[n]``; unknown ``[n]`` bool; surface ``[n]`` bool (fluid with the
    Dirichlet P = 0); extended ``[n, c]`` bool: the pairs whose neighbour enters
    through the hydrostatic extension of the row's pressure (dummies in every row,
    dry walls in fluid rows); offset ``[n, c]`` pressure of an extended neighbour
    relative to the row particle; truncated ``[n]`` bool: the particles whose
    support reaches a free-surface particle (and those on it).
    """

    pairs: Pairs
    coeff: jnp.ndarray
    source: jnp.ndarray
    unknown: jnp.ndarray
    surface: jnp.ndarray
    extended: jnp.ndarray
    offset: jnp.ndarray
    truncated: jnp.ndarray


def paddle_travel(config: StepConfig, t, params: Params):
    """The paddle's displacement X(t) [m] from its rest position."""
    g = -params.gravity[1]
    t = jnp.asarray(t, params.wave_height.dtype)
    return wavemaker.paddle_position(t, params.wave_height, params.still_depth, g, config.paddle)


def paddle_motion(config: StepConfig, t, particles: Particles, params: Params):
    """Positions ``[n, 2]``, velocities ``[n, 2]`` and accelerations ``[n, 2]`` of the paddle particles at ``t``,
    and the paddle's travel X(t) [m].

    Zero velocity and acceleration (and the rest position) for every other particle.
    """
    g = -params.gravity[1]
    H, h0 = params.wave_height, params.still_depth
    t = jnp.asarray(t, H.dtype)
    ex = jnp.array([1.0, 0.0], H.dtype)
    on = particles.paddle[:, None]
    x = paddle_travel(config, t, params)
    v = wavemaker.paddle_velocity(t, H, h0, g, config.paddle)
    a = wavemaker.paddle_acceleration(t, H, h0, g, config.paddle)
    r = particles.rest_position + jnp.where(on, x * ex, 0.0)
    return r, jnp.where(on, v * ex, 0.0), jnp.where(on, a * ex, 0.0), x


def paddle_planes(planes, cover, x) -> jnp.ndarray:
    """The boundary particles' wall planes ``[n, 2, 2]`` with the paddle's face advanced by ``x`` [m].

    A fixed particle under the bed that the advancing face has passed
    (``cover < x``, see :attr:`~isph_jax.state.Particles.paddle_cover`) lies in
    the block behind the corner between the paddle and the bed, behind both
    walls, and takes the paddle's normal +x as its second plane, as the block
    behind a tank's corner has both (see :func:`~isph_jax.pressure.off_plane_part`).
    With the bed's plane alone the water in the moving corner felt the
    paddle's quarter plane (above the bed) as if its kernel-gradient sum were
    normal to the face, which it is not: a force along the face proportional
    to the pressure.
    """
    face = jnp.array([1.0, 0.0], planes.dtype)
    return planes.at[:, 1].set(jnp.where((cover < x)[:, None], face, planes[:, 1]))


def predictor(config: StepConfig, r, u, idx, local: Local, particles: Particles, params: Params, t, dt):
    """Step 2: ``u* = u + dt (g + nu lap u + div(tau)/rho)``, then the implicit drag; ``r* = r + dt u*`` for fluid.

    Fixed walls stay; paddle particles move to their position and velocity at
    ``t + dt``, so that the wall velocity enters the divergence of the PPE at
    r* and the corrector (section 7). Returns ``(u_star, r_star, acc,
    body_accel, planes)`` with ``acc`` the predictor acceleration without the drag
    (for the time step), ``body_accel`` ``[n, 2]`` the acceleration of the
    boundary particles at t + dt and ``planes`` their wall planes there
    (:func:`paddle_planes`).
    """
    fluid, mass, h = particles.fluid, params.mass, params.h
    pairs = pair_geometry(r, idx, h, config.neighbours.periodic_length)
    rho = local.density
    beta = no_slip_factor(pairs, ~fluid, particles.wall_normal, particles.wall_depth)
    visc = laminar_viscosity(pairs, u, rho, mass, params.viscosity, h, beta)
    acc = params.gravity + visc / local.laplacian_factor[:, None]
    if config.turbulence:
        grad_u = velocity_gradient(pairs, u, mass / rho) / local.gradient_factor[:, None, None]
        tau = sps_stress_over_density(grad_u, params.smagorinsky, params.dp)
        acc = acc + sps_divergence(pairs, tau, rho, mass) / local.gradient_factor[:, None]
    acc = jnp.where(fluid[:, None], acc, 0.0)
    u_star = u + dt * acc
    if config.porous is not None:
        alpha, beta_q = ergun_coefficients(
            local.porosity, params.porosity, params.permeability, params.viscosity, config.porous
        )
        u_star = implicit_drag(u_star, dt, alpha, beta_q)
    u_star = jnp.where(fluid[:, None], u_star, u)
    r_star = jnp.where(fluid[:, None], r + dt * u_star, r)
    body_accel, planes = jnp.zeros_like(r), particles.wall_planes
    if config.paddle is not None:
        r_b, u_b, body_accel, travel = paddle_motion(config, t + dt, particles, params)
        moving = particles.paddle[:, None]
        r_star = jnp.where(moving, r_b, r_star)
        u_star = jnp.where(moving, u_b, u_star)
        planes = paddle_planes(planes, particles.paddle_cover, travel)
    return u_star, r_star, acc, body_accel, planes


def pressure_system(
    config: StepConfig,
    r_star,
    u_star,
    idx,
    local: Local,
    particles: Particles,
    params: Params,
    dt,
    body_accel,
    p_prev,
):
    """Steps 3-5 up to the solve: summation density, free surface and the PPE at r*.

    ``body_accel`` ``[n, 2]``: acceleration of each boundary particle (the
    paddle's); a dummy neighbour on an accelerating body takes the pressure
    extension of that body's frame, ``rho_w (g - a_j) . (r_j - r_i)``.
    With a porous medium the density target is the apparent density
    ``rho0_i = Nw_i rho_w``, the divergence is that of the Darcy flux,
    ``div(Nw u*) / Nw_i`` (:func:`~isph_jax.pressure.pore_water_divergence`:
    pore water crossing the medium's surface must speed up by 1/Nw), and the
    operator is the matching ``div(Nw grad P) / rho_w`` (see
    :func:`~isph_jax.pressure.laplacian_coefficients`), the whole equation
    multiplied by ``Nw_i`` so that the operator stays symmetric. The hydrostatic
    field then still balances ``u* = dt g`` where Nw varies along g (a sloping
    beach face, the bed under a medium): ``div(Nw g) = g . grad Nw`` on both sides.

    In the wall rows of beds and beach faces (:func:`~isph_jax.pressure.bed_rows`)
    the divergence counts only the wall-normal part of the relative velocity
    (:func:`~isph_jax.pressure.impermeable_part`): water sliding over a bed
    does not compress it. With a paddle, pairs of two boundary particles count
    nothing (:func:`~isph_jax.pressure.solid_pairs_removed`): the paddle
    sliding over the bed compresses no water.

    In the rows whose support the free surface cuts (``truncated``) the source
    carries the Laplacian's error for the local linear part of the pressure,
    taken from ``p_prev``, the previous step's pressure
    (:func:`~isph_jax.pressure.cut_support_correction`). With a porous medium
    the moment is taken at the particle's own Nw_i rather than with the pairs'
    harmonic means: the moment of those, ``g . grad Nw`` for the hydrostatic
    field, is the medium's part of the equation, not an error.
    """
    fluid, dummy, mass, h = particles.fluid, particles.dummy, params.mass, params.h
    rho = local.density
    pairs = pair_geometry(r_star, idx, h, config.neighbours.periodic_length)
    beds = bed_rows(particles.wall, particles.wall_normal, params.gravity)
    # Only the paddle moves against another boundary body (the bed).
    solid = None if config.paddle is None else particles.wall | dummy
    if config.porous is None:
        rho_star = summation_density(pairs, mass, local.lattice_sum)
        ratio = surface_density_ratio(pairs, params.dp, local.lattice_sum)
        volume = mass / rho
        div = velocity_divergence(pairs, u_star, rho, mass, beds, particles.wall_normal, solid)
    else:
        # Every neighbour weighted by its apparent volume (see porous_surface_ratio):
        # the compression measure rho*/rho0 is the volume fraction the support holds. The
        # free-surface test also looks at each particle's own lattice (porous_free_surface_ratio).
        volume = mass / rho
        fill = porous_surface_ratio(pairs, volume, local.lattice_sum)
        rho_star = rho * fill
        ratio = porous_free_surface_ratio(
            fill, pairs, volume, h, params.porosity, local.porosity, params.surface_lattice_sum
        )
        div = pore_water_divergence(pairs, u_star, volume, local.porosity, beds, particles.wall_normal, solid)
    div = div / local.gradient_factor
    # Wall particles are unknowns while water stands above them (dry_walls). A dry wall
    # continues a fluid row's own pressure hydrostatically, like a dummy; in a wall row it
    # is a Dirichlet P = 0, which anchors the wet walls at the edge of the water.
    dry = dry_walls(pairs, fluid, particles.wall, params.gravity, params.dp)
    extended = gather(dummy, idx) | (gather(dry, idx) & fluid[:, None])
    moment = support_moment(pairs, volume, local.gradient_factor)
    surface = free_surface_mask(ratio, params.theta, moment, params.moment_threshold, fluid)
    surface = surface | unsupported(pairs, surface, fluid)
    # The support of a wall particle always reaches outside the fluid, so its
    # summation density is no measure of compression: walls use the divergence part only.
    gamma = jnp.where(fluid, params.gamma, 1.0)
    truncated = jnp.any(gather(surface & fluid, idx), axis=1) | surface
    source = ppe_source(div, rho_star, rho, dt, gamma, truncated)
    if config.porous is None:
        coeff = laplacian_coefficients(pairs, rho, mass, h) / params.laplacian_factor
    else:
        # Dividing the Laplacian by its lattice factor l_i is multiplying the source by l_i,
        # which keeps the operator symmetric where l_i varies from particle to particle.
        coeff = laplacian_coefficients(pairs, rho, mass, h, params.density, local.porosity)
        source = source * local.laplacian_factor * local.porosity
    # An extended neighbour j enters row i with P_j = P_i + rho_w g . (r_j - r_i).
    g_eff = gather(params.gravity - body_accel, idx)
    offset = jnp.where(extended, params.density * jnp.sum(-pairs.dx * g_eff, axis=-1), 0.0)
    if config.porous is None:
        moment_coeff = coeff
    else:
        uniform = jnp.ones_like(local.porosity)
        moment_coeff = laplacian_coefficients(pairs, rho, mass, h, params.density, uniform) * local.porosity[:, None]
    grad_prev, ok = renormalised_pressure_gradient(pairs, p_prev, rho, mass, extended, offset)
    source = source - jnp.where(truncated & ok, cut_support_correction(pairs, moment_coeff, grad_prev), 0.0)
    return PressureSystem(pairs, coeff, source, ~dummy & ~dry & ~surface, surface, extended, offset, truncated)


def pressure_solve(
    config: StepConfig, system: PressureSystem, p0, r_star, particles: Particles, params: Params, body_accel
):
    """Step 5: CG solve from ``p0``; dummies then take their wall pressure. Returns ``(p, residual)``.

    Unless ``config.surface_suction``, a negative pressure in a row whose support
    reaches the free surface (``system.truncated``) is set to zero before the
    dummies take theirs; ``residual`` is that of the linear solve. Like the
    density deficit there (:func:`~isph_jax.pressure.ppe_source`), suction
    beside the surface comes from the cut support rather than from the flow,
    and the symmetric gradient turns it into attraction (tensile instability):
    on the 1:20 slope (H/h0 = 0.28, dp = 0.01 m, t = 7.72 s) eight swash
    particles on the wall, clumped to 0.1 - 0.3 dp apart (summation-density
    ratio 1.5 - 2), flickered between the Dirichlet P = 0 and rows solved to
    -28 kPa and then -0.5 MPa as their spread crossed its threshold (the free-surface test in use then), and two
    of them left at 60 - 70 m/s; with the clamp the same 0.04 s from the same
    state stayed below 1.7 m/s. In 2 cm of swash the hydrostatic pressure is
    0.2 kPa, so the clamp holds back no pressure the flow needs.
    """
    dummy = particles.dummy
    solved = solve_pressure(
        system.pairs,
        system.coeff,
        system.source,
        system.unknown,
        system.extended,
        system.offset,
        p0,
        params.ppe_tol,
        config.ppe_maxiter,
    )
    p = solved.pressure
    if not config.surface_suction:
        p = jnp.where(system.truncated, jnp.maximum(p, 0.0), p)
    p = dummy_pressure(p, particles.mirror, dummy, r_star, params.density, params.gravity - body_accel)
    return p, solved.residual


def corrector(
    system: PressureSystem,
    p,
    r,
    u,
    u_star,
    r_star,
    acc,
    local: Local,
    particles: Particles,
    params: Params,
    dt,
    porous: bool = False,
):
    """Steps 6-7: ``u = u* - dt grad P / rho`` at r*, ``r = r + dt (u^n + u^{n+1}) / 2``, next dt.

    A fluid particle closer than :data:`~isph_jax.physics.walls.MIN_WALL_GAP` dp
    to a solid surface loses the part of ``u^{n+1}`` that moves it further in
    (:func:`~isph_jax.physics.walls.no_penetration`).

    The symmetric gradient of section 4 for every fluid particle except those on
    the free surface, which take the renormalised gradient (see
    :func:`~isph_jax.pressure.renormalised_pressure_acceleration`). With a
    porous medium (``porous``) the pressure accelerates the pore water,
    ``-grad P / rho_w`` with the apparent volumes
    (:func:`~isph_jax.pressure.pore_pressure_acceleration`), so that still water
    is hydrostatic, ``P = rho_w g (h0 - z)``, inside the medium as outside
    (PHYSICS.md section 10). That form is conservative (pairwise antisymmetric)
    at every interior particle, the medium's surface included: the
    renormalised gradient there balanced the hydrostatic field exactly but is
    not conservative, and measured on the porous still-water tank it made the
    water beside the block's faces speed up without bound (RMS 0.02 -> 0.4 m/s
    within 0.3 s at dp = 0.02 m; 0.114 m/s after 1 s at dp = 0.01 m). The
    balance it gave is instead built into the initial positions
    (:func:`~isph_jax.physics.porosity.relax_interfaces`).
    """
    fluid = particles.fluid
    rho = local.density
    planes = gather(particles.wall_planes, system.pairs.idx)
    boundary = gather(particles.wall | particles.dummy, system.pairs.idx)
    if porous:
        a_p = pore_pressure_acceleration(
            system.pairs, p, rho, params.mass, params.density, system.extended, system.offset, planes, boundary
        )
    else:
        a_p = pressure_acceleration(system.pairs, p, rho, params.mass, system.extended, system.offset, planes, boundary)
    a_p = a_p / local.gradient_factor[:, None]
    inertia = params.density if porous else None
    a_s, ok = renormalised_pressure_acceleration(
        system.pairs, p, rho, params.mass, system.extended, system.offset, inertia
    )
    a_p = jnp.where((system.surface & ok)[:, None], a_s, a_p)
    u_new = jnp.where(fluid[:, None], u_star + dt * a_p, u_star)
    solid = particles.wall | particles.dummy
    gap, nearest = wall_gap(system.pairs, solid, particles.wall_normal, particles.wall_depth)
    normal, u_wall = gather(particles.wall_normal, nearest), gather(u_star, nearest)
    u_held = no_penetration(u_new, u_wall, gap, normal, MIN_WALL_GAP * params.dp)
    u_new = jnp.where(fluid[:, None], u_held, u_new)
    r_new = jnp.where(fluid[:, None], r + 0.5 * dt * (u + u_new), r_star)
    dt_next = time_step(_max_norm(u_new, fluid), _max_norm(acc, fluid), params)
    return u_new, r_new, dt_next


def make_step(config: StepConfig):
    """Build ``step(state, particles, params, dt)`` for the given static structure."""

    def step(state: State, particles: Particles, params: Params, dt):
        r, u = state.position, state.velocity
        idx, overflow, outside = neighbours.update(r, config.neighbours)
        spec = config.neighbours
        periodic = None if spec.periodic_length is None else (spec.origin[0], spec.periodic_length)
        medium = particles.medium if config.porous is not None else None
        local = local_medium(medium, r, params, periodic, particles.fluid)
        u_star, r_star, acc, body_accel, planes = predictor(config, r, u, idx, local, particles, params, state.time, dt)
        system = pressure_system(config, r_star, u_star, idx, local, particles, params, dt, body_accel, state.pressure)
        p, residual = pressure_solve(config, system, state.pressure, r_star, particles, params, body_accel)
        porous = config.porous is not None
        # The corrector works at r*, the paddle where it is at t + dt.
        at_r_star = particles._replace(wall_planes=planes)
        u_new, r_new, dt_next = corrector(system, p, r, u, u_star, r_star, acc, local, at_r_star, params, dt, porous)
        finite = jnp.all(jnp.isfinite(u_new)) & jnp.all(jnp.isfinite(p)) & jnp.isfinite(residual)
        flags = (
            jnp.where(overflow, int(Flag.NEIGHBOUR_OVERFLOW), 0)
            | jnp.where(finite, 0, int(Flag.NON_FINITE))
            | jnp.where(residual <= params.ppe_max_residual, 0, int(Flag.PPE_NOT_CONVERGED))
            | jnp.where(outside, int(Flag.LEFT_DOMAIN), 0)
            | jnp.where(dt_next >= params.dt_min, 0, int(Flag.DT_COLLAPSED))
        ).astype(jnp.int32)
        new = State(
            position=r_new,
            velocity=u_new,
            pressure=p,
            free_surface=system.surface,
            time=state.time + dt,
            dt=dt_next.astype(state.dt.dtype),
            step=state.step + 1,
        )
        return new, StepInfo(flags, residual, dt_next, idx)

    return step
