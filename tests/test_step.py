"""The step is a pure function of arrays: it can be jitted, vmapped and differentiated (forward mode)."""

import jax
import jax.numpy as jnp
import numpy as np

import isph_jax as isph
from isph_jax.simulate import prepare
from isph_jax.step import make_step


def _small():
    sim = prepare(isph.load_scene("dam-break", dp=0.0146))
    step = make_step(sim.config)
    return sim, step


def _kinetic_energy_after(step, sim, params, n=5, dt=2.5e-4):
    st = sim.state
    for _ in range(n):
        st, _ = step(st, sim.particles, params, jnp.asarray(dt))
    fluid = sim.particles.fluid
    return 0.5 * params.mass * jnp.sum(jnp.where(fluid[:, None], st.velocity**2, 0.0))


def test_vmap_over_a_parameter_matches_separate_calls():
    sim, step = _small()
    thetas = jnp.array([0.95, 0.98])

    def final_position(theta):
        params = sim.params._replace(theta=theta)
        st, _ = step(sim.state, sim.particles, params, jnp.asarray(2.5e-4))
        return st.position

    batched = jax.jit(jax.vmap(final_position))(thetas)
    for k, theta in enumerate(thetas):
        np.testing.assert_allclose(batched[k], jax.jit(final_position)(theta), rtol=0, atol=1e-12)


def test_forward_derivative_matches_central_difference():
    # d(kinetic energy after 5 steps) / d(viscosity): jvp against a central finite difference.
    sim, step = _small()
    nu0 = sim.params.viscosity

    def energy(nu):
        return _kinetic_energy_after(step, sim, sim.params._replace(viscosity=nu))

    f = jax.jit(energy)
    _, tangent = jax.jit(lambda nu: jax.jvp(energy, (nu,), (jnp.ones_like(nu),)))(nu0)
    eps = 1e-3 * nu0
    fd = (f(nu0 + eps) - f(nu0 - eps)) / (2 * eps)
    assert np.isfinite(float(tangent)) and float(tangent) != 0.0
    # Central differences with eps = 1e-3 nu: truncation O(eps^2) ~ 1e-6 relative; each CG solve is
    # converged to 1e-6, which bounds both sides' noise. Measured agreement: 2.6e-6; bar: 1e-4.
    np.testing.assert_allclose(float(tangent), float(fd), rtol=1e-4)


def test_dry_walls_continue_fluid_rows_and_anchor_wall_rows():
    """Dam-break column at rest: which neighbours enter a PPE row through the hydrostatic extension.

    Dummies do in every row; a dry wall (the floor ahead of the column, the wall above the water) does in
    a fluid row and is a Dirichlet P = 0 in a wall row. The Dirichlet wall rows keep every connected
    block of unknowns tied to a known value: a block tied only through extended neighbours is a pure
    Neumann problem, and on the mild slope (dp = 0.01 m) the wet walls under a swash tip, tied only by
    fluid at the edge of their support, solved to MPa and threw a particle out of the domain.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from isph_jax.neighbours import update
    from isph_jax.physics.porosity import local_medium
    from isph_jax.pressure import dry_walls
    from isph_jax.step import pressure_system

    sim, _ = _small()
    p, params, st = sim.particles, sim.params, sim.state
    idx, _, _ = update(st.position, sim.config.neighbours)
    local = local_medium(None, st.position, params, None, p.fluid)
    dt = jnp.asarray(2.5e-4)
    u_star = jnp.where(p.fluid[:, None], dt * params.gravity, 0.0)
    zero = jnp.zeros_like(st.position)
    system = pressure_system(sim.config, st.position, u_star, idx, local, p, params, dt, zero, st.pressure)
    n = len(p.kind)
    fluid, wall, dummy = (np.asarray(a) for a in (p.fluid, p.wall, p.dummy))
    dry = np.asarray(dry_walls(system.pairs, p.fluid, p.wall, params.gravity, params.dp))
    assert dry.any() and (wall & ~dry).any()
    idx, ext = np.asarray(idx), np.asarray(system.extended)
    valid = idx < n
    j = np.where(valid, idx, 0)
    expected = valid & (dummy[j] | (dry[j] & fluid[:, None]))
    np.testing.assert_array_equal(ext, expected)
    assert (valid & dry[j] & wall[:, None] & ~ext).any()  # wall rows with a Dirichlet dry neighbour exist
    unknown = np.asarray(system.unknown)
    np.testing.assert_array_equal(unknown, ~dummy & ~dry & ~np.asarray(system.surface))
    # No block of unknowns without a Dirichlet coupling.
    rows = np.broadcast_to(np.arange(n)[:, None], idx.shape)
    coupled = valid & (np.asarray(system.coeff) != 0) & ~ext
    both = coupled & unknown[:, None] & unknown[j]
    _, label = connected_components(coo_matrix((np.ones(both.sum()), (rows[both], j[both])), shape=(n, n)))
    anchor = coupled & unknown[:, None] & ~unknown[j]
    assert set(label[unknown]) <= set(label[rows[anchor]])


def test_suction_beside_the_free_surface_is_set_to_zero_and_nothing_else_changes():
    """The top of a water column moving apart (div u* > 0 under the surface) solves to suction there.

    By default (``numerics.surface_suction = false``) the rows whose support reaches a free-surface
    particle keep max(P, 0) of the linear solve; every other row keeps the solve's pressure exactly.
    """
    import dataclasses

    from isph_jax.neighbours import update
    from isph_jax.physics.porosity import local_medium
    from isph_jax.step import pressure_solve, pressure_system

    sim, _ = _small()
    p, params, st = sim.particles, sim.params, sim.state
    assert not sim.config.surface_suction
    idx, _, _ = update(st.position, sim.config.neighbours)
    local = local_medium(None, st.position, params, None, p.fluid)
    dt = jnp.asarray(2.5e-4)
    z = st.position[:, 1]
    top = jnp.max(jnp.where(p.fluid, z, -jnp.inf))
    # The top 0.02 m stretch upwards at 20 1/s (u_z = 0 below, growing to 0.4 m/s at the top).
    u_z = 20.0 * jnp.maximum(z - (top - 0.02), 0.0)
    u_star = jnp.where(p.fluid[:, None], jnp.stack([jnp.zeros_like(z), u_z], axis=1) + dt * params.gravity, 0.0)
    zero = jnp.zeros_like(st.position)
    system = pressure_system(sim.config, st.position, u_star, idx, local, p, params, dt, zero, st.pressure)
    solve = {
        keep: pressure_solve(
            dataclasses.replace(sim.config, surface_suction=keep), system, st.pressure, st.position, p, params, zero
        )
        for keep in (True, False)
    }
    kept, clamped = (np.asarray(solve[k][0]) for k in (True, False))
    truncated, dummy = np.asarray(system.truncated), np.asarray(p.dummy)
    rows = truncated & ~dummy
    assert (kept[rows] < -10.0).sum() >= 5  # tens of Pa of suction under the stretching surface
    np.testing.assert_array_equal(clamped[rows], np.maximum(kept[rows], 0.0))
    np.testing.assert_array_equal(clamped[~truncated & ~dummy], kept[~truncated & ~dummy])
    assert float(solve[True][1]) == float(solve[False][1])  # the residual is the linear solve's
