"""PPE operator: symmetric positive definite; CG agrees with a dense solve; residual is the true one."""

import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax
from isph_jax.kernels import SUPPORT
from isph_jax.neighbours import allocate, update
from isph_jax.pairs import gather, pair_geometry, weighted_neighbour_sum
from isph_jax.pressure import (
    cut_support_correction,
    dry_walls,
    laplacian_coefficients,
    pressure_acceleration,
    renormalised_pressure_gradient,
    solve_pressure,
    velocity_divergence,
)

from .helpers import square_lattice


def _setup(seed=0):
    rng = np.random.default_rng(seed)
    dp = 0.01
    h = 1.2 * dp
    pos = square_lattice(14, dp) + rng.uniform(-0.1, 0.1, (196, 2)) * dp
    n = len(pos)
    spec = allocate(pos, SUPPORT * h, ((-0.02, 0.16), (-0.02, 0.16)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    rho = jnp.full(n, 1000.0)
    coeff = laplacian_coefficients(pairs, rho, 1000.0 * dp**2, h)
    unknown = jnp.asarray(pos[:, 1] < 0.12)  # top rows are Dirichlet (free surface)
    dummy = jnp.zeros(n, bool)
    return pos, pairs, coeff, unknown, dummy, rng


def _dense(pairs, coeff, unknown):
    """Dense matrix of the negative Laplacian restricted to the unknowns, assembled independently."""
    idx = np.asarray(pairs.idx)
    c = np.asarray(coeff)
    u = np.asarray(unknown)
    n = len(u)
    A = np.zeros((n, n))
    for i in range(n):
        for k, j in enumerate(idx[i]):
            if j < n and j != i:
                A[i, i] += c[i, k]
                if u[j]:
                    A[i, j] -= c[i, k]
    keep = np.flatnonzero(u)
    return A[np.ix_(keep, keep)], keep


def test_negative_laplacian_is_symmetric_positive_definite():
    _pos, pairs, coeff, unknown, _, _ = _setup()
    A, _ = _dense(pairs, coeff, unknown)
    np.testing.assert_allclose(A, A.T, rtol=1e-12, atol=1e-12 * np.abs(A).max())
    assert np.linalg.eigvalsh(A).min() > 0


def test_cg_solution_matches_dense_solve_and_reports_true_residual(validation):
    pos, pairs, coeff, unknown, dummy, rng = _setup(1)
    n = len(pos)
    source = jnp.asarray(rng.normal(size=n) * 1e3)
    offset = jnp.zeros_like(coeff)
    sol = solve_pressure(pairs, coeff, source, unknown, gather(dummy, pairs.idx), offset, jnp.zeros(n), 1e-10, 2000)
    A, keep = _dense(pairs, coeff, unknown)
    p_dense = np.linalg.solve(A, -np.asarray(source)[keep])
    gap = np.abs(np.asarray(sol.pressure)[keep] - p_dense).max() / np.abs(p_dense).max()
    validation(
        "core-ppe-cg",
        "PPE: matrix-free CG with Jacobi preconditioner",
        "",
        "dense assembly and numpy.linalg.solve",
        f"CG = dense solve to {gap:.0e} of max |P|; true residual {float(sol.residual):.0e}",
        gap < 1e-7,
        "1e-7",
    )
    np.testing.assert_allclose(np.asarray(sol.pressure)[keep], p_dense, rtol=1e-7, atol=1e-7 * np.abs(p_dense).max())
    assert float(sol.residual) < 1e-9
    assert np.all(np.asarray(sol.pressure)[~np.asarray(unknown)] == 0.0)
    # An iteration cap far too small is reported honestly as a large residual.
    capped = solve_pressure(pairs, coeff, source, unknown, gather(dummy, pairs.idx), offset, jnp.zeros(n), 1e-10, 2)
    assert float(capped.residual) > 1e-3


def test_cg_tolerance_is_relative_to_the_right_hand_side_from_a_warm_start():
    """A start already within ``tol`` of the solution (relative to ||b||) is returned as it is; from a worse one
    CG reaches the tolerance. Asking ``tol`` of the start's own residual instead would iterate on."""
    pos, pairs, coeff, unknown, dummy, rng = _setup(2)
    n = len(pos)
    source = jnp.asarray(rng.normal(size=n) * 1e3)
    offset, extended = jnp.zeros_like(coeff), gather(dummy, pairs.idx)
    A, keep = _dense(pairs, coeff, unknown)
    exact = np.zeros(n)
    exact[keep] = np.linalg.solve(A, -np.asarray(source)[keep])
    close = exact * (1.0 + 1e-9 * rng.normal(size=n))
    sol = solve_pressure(pairs, coeff, source, unknown, extended, offset, jnp.asarray(close), 1e-6, 2000)
    assert float(sol.residual) < 1e-6
    np.testing.assert_allclose(np.asarray(sol.pressure), close, rtol=1e-14)  # rounding of the scaling only
    rough = exact * (1.0 + 0.1 * rng.normal(size=n))
    sol = solve_pressure(pairs, coeff, source, unknown, extended, offset, jnp.asarray(rough), 1e-6, 2000)
    assert float(sol.residual) < 1e-6
    assert np.abs(np.asarray(sol.pressure) - exact).max() < 1e-4 * np.abs(exact).max()


def test_slot_by_slot_neighbour_sum_equals_the_gathered_sum():
    rng = np.random.default_rng(3)
    n, c = 50, 7
    idx = rng.integers(0, n + 1, (n, c))  # n is the sentinel
    w, v = rng.normal(size=(n, c)), rng.normal(size=n)
    expected = np.sum(w * np.append(v, 0.0)[idx], axis=1)
    got = weighted_neighbour_sum(jnp.asarray(w.T), jnp.asarray(v), jnp.asarray(idx.T))
    np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-13, atol=1e-13)


def test_projection_removes_divergence_of_a_linear_field_on_a_lattice():
    # u* = (x, 0): div u* = 1 on the lattice interior (times the gradient factor).
    dp = 0.01
    h = 1.2 * dp
    pos = square_lattice(20, dp)
    spec = allocate(pos, SUPPORT * h, ((0, 0.2), (0, 0.2)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    rho = jnp.full(len(pos), 1000.0)
    u = jnp.stack([jnp.asarray(pos[:, 0]), jnp.zeros(len(pos))], axis=1)
    div = np.asarray(velocity_divergence(pairs, u, rho, 1000.0 * dp**2))
    interior = np.all((pos > 0.03) & (pos < 0.17), axis=1)
    from isph_jax.kernels import lattice_gradient_factor

    np.testing.assert_allclose(div[interior], lattice_gradient_factor(1 / 1.2, "square"), rtol=1e-10)
    # The symmetric pressure gradient of P = rho g (H - z) balances gravity to the same factor.
    p = 1000.0 * 9.81 * (0.2 - jnp.asarray(pos[:, 1]))
    acc = np.asarray(pressure_acceleration(pairs, p, rho, 1000.0 * dp**2))
    np.testing.assert_allclose(acc[interior, 1], 9.81 * lattice_gradient_factor(1 / 1.2, "square"), rtol=1e-10)
    np.testing.assert_allclose(acc[interior, 0], 0.0, atol=1e-9)
    assert gather(p, idx).shape == idx.shape


def test_linear_pressure_solves_the_corrected_equation_on_a_cut_support():
    """P = rho g (z_top - z) + 50 x (Pa) on a lattice whose support is cut on every side, at h = 1.714 dp.

    The field is linear, so its Laplacian is zero: with zero source and the exact field as the
    Dirichlet value on the top row, the discrete equation should return it. The SPH Laplacian alone
    does not (its first moment does not vanish where the support is cut); with
    ``cut_support_correction`` (the gradient from ``renormalised_pressure_gradient`` of the same
    field, exact for linear P) in the source, the solve returns the field to the CG tolerance
    (measured: 0.94 of rho g 0.16 off without, 2e-14 with).
    """
    dp = 0.01
    h = 1.2 / np.sqrt(0.49) * dp
    pos = square_lattice(16, dp)
    spec = allocate(pos, SUPPORT * h, ((0, 0.16), (0, 0.16)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    n = len(pos)
    rho, mass = jnp.full(n, 1000.0), 1000.0 * dp**2
    coeff = laplacian_coefficients(pairs, rho, mass, h)
    top = pos[:, 1] > pos[:, 1].max() - 1e-9
    exact = 1000.0 * 9.81 * (pos[:, 1].max() - pos[:, 1]) + 50.0 * pos[:, 0]
    unknown = jnp.asarray(~top)
    none = jnp.zeros_like(coeff, bool)
    offset = jnp.zeros_like(coeff)
    # Dirichlet values other than zero: move the top row's exact values into the source.
    known = jnp.where(jnp.asarray(top), jnp.asarray(exact), 0.0)
    lifted = -jnp.sum(coeff * gather(known, idx) * gather(jnp.asarray(top), idx), axis=1)
    grad, ok = renormalised_pressure_gradient(pairs, jnp.asarray(exact), rho, mass, none, offset)
    assert bool(jnp.all(ok))
    np.testing.assert_allclose(np.asarray(grad), np.broadcast_to([50.0, -9810.0], (n, 2)), rtol=1e-9, atol=1e-6)

    def solved(source):
        sol = solve_pressure(pairs, coeff, source + lifted, unknown, none, offset, jnp.zeros(n), 1e-12, 5000)
        return np.asarray(sol.pressure)[~top]

    scale = 1000.0 * 9.81 * 0.16
    plain = np.abs(solved(jnp.zeros(n)) - exact[~top]).max() / scale
    corrected = np.abs(solved(-cut_support_correction(pairs, coeff, grad)) - exact[~top]).max() / scale
    assert plain > 1e-3  # the uncorrected equation is not solved by the linear field
    assert corrected < 1e-9


def test_dry_walls_are_the_wall_particles_without_water_standing_above_them():
    """A wall column beside water 8 rows deep: rows up to one below the water's top row are wet, the rest dry.

    Checked against the rule evaluated by brute force (a fluid particle within 2h more than dp/2 above
    the wall particle, along -g), for gravity down, along +x (a channel driven along x: the rule follows
    g) and zero (every wall particle with water in its support is wet).
    """
    dp, h = 0.01, 0.012
    pos = square_lattice(14, dp)
    wall = pos[:, 0] < 0.03
    keep = wall | (pos[:, 1] < 0.08)  # water up to the row at z = 0.075, air above
    pos, wall = pos[keep], wall[keep]
    fluid = ~wall
    spec = allocate(pos, SUPPORT * h, ((-0.02, 0.16), (-0.02, 0.16)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    d = pos[None, :, :] - pos[:, None, :]  # r_j - r_i
    near = np.sum(d * d, axis=-1) < (SUPPORT * h) ** 2
    for gravity in ([0.0, -9.81], [9.81, 0.0], [0.0, 0.0]):
        g = np.asarray(gravity)
        up = -g / np.linalg.norm(g) if np.any(g) else np.zeros(2)
        above = d @ up > (0.5 * dp if np.any(g) else -np.inf)
        expected = wall & ~np.any(near & above & fluid[None, :], axis=1)
        got = np.asarray(dry_walls(pairs, jnp.asarray(fluid), jnp.asarray(wall), jnp.asarray(g), dp))
        np.testing.assert_array_equal(got, expected)
    got = np.asarray(dry_walls(pairs, jnp.asarray(fluid), jnp.asarray(wall), jnp.asarray([0.0, -9.81]), dp))
    beside = wall & (pos[:, 0] > 0.02)  # the wall column next to the water
    z = pos[:, 1]
    assert not got[beside & (z < 0.07)].any()  # submerged by at least a row
    assert got[beside & (z > 0.07)].all()  # level with the top row of water, and above it


def _channel_pressure_forces(shifts):
    """Net pressure force [N/m] on the fluid of the periodic channel slid by each of ``shifts`` along x, at
    uniform P, with the plain symmetric sum and with the wall-plane form: ``(old [k, 2], new [k, 2], length)``."""
    import isph_jax as isph
    from isph_jax.simulate import prepare

    sim = prepare(isph.load_scene("poiseuille"))
    fluid = np.asarray(sim.particles.fluid)
    spec, h, mass = sim.config.neighbours, float(sim.params.h), float(sim.params.mass)
    n = len(fluid)
    pressure, rho = jnp.full(n, 1000.0), jnp.full(n, 1000.0)
    old, new = [], []
    for shift in shifts:
        pos = np.asarray(sim.state.position).copy()
        pos[fluid, 0] = (pos[fluid, 0] + shift) % sim.layout.periodic_length
        idx, overflow, _ = update(jnp.asarray(pos), spec)
        assert not overflow
        pairs = pair_geometry(jnp.asarray(pos), idx, h, spec.periodic_length)
        for out, planes in ((old, None), (new, gather(sim.particles.wall_planes, idx))):
            acc = pressure_acceleration(pairs, pressure, rho, mass, planes=planes)
            out.append(mass * np.asarray(acc)[fluid].sum(axis=0))
    return np.array(old), np.array(new), float(sim.layout.built["channel_length"])


def test_uniform_pressure_exerts_no_shear_on_a_plane_wall_sliding_past():
    """A uniform pressure pushes on a plane wall along its normal only, wherever the water stands along it.

    The symmetric gradient ``sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad W`` against a lattice of wall
    particles has a tangential ripple with the lattice's period, ``2 P_i/rho_i^2 m_j grad W`` summed over
    the wall, which holds the water to the wall lattice: in a standing wave (2 m tank, h0 = 0.21 m,
    dp = 0.02 m) the bottom row of water decelerated at 0.4 m/s^2 against 0.01 m/s^2 in the rest of the
    column, and 37 % of the wave's energy was gone in 0.3 s. With the wall-plane form
    (``pressure.off_plane_part``) the net tangential force on the water of the periodic channel is zero
    to rounding at every offset; the normal force is unchanged on average.
    """
    import isph_jax as isph
    from isph_jax.scene.build import fitted_spacing

    scene = isph.load_scene("poiseuille")
    ax = fitted_spacing(scene.numerics.dp, scene.numerics.lattice, scene.geometry.channel_height)[0]
    old, new, length = _channel_pressure_forces([k * ax / 8 for k in range(8)])
    # Scale: the pressure's push on one wall, P * length (both walls cancel in z).
    scale = 1000.0 * length
    assert np.abs(old[:, 0]).max() > 1e-3 * scale  # the ripple the plane form removes is there
    assert np.abs(new[:, 0]).max() < 1e-9 * scale
    assert np.mean(new[:, 1]) == pytest.approx(np.mean(old[:, 1]), abs=1e-9 * scale)


def test_bed_rows_see_water_sliding_over_them_as_no_compression():
    # Still-water tank (flat bed, vertical side walls). Beds are the wall particles whose normal is
    # within 45 degrees of -g: the bed row, not the side walls. A uniform flow along the bed does
    # not compress the bed rows (divergence zero), while a flow into the bed keeps its full
    # divergence there; the side walls' rows are untouched.
    from isph_jax.pressure import bed_rows
    from isph_jax.simulate import prepare

    sim = prepare(isph_jax.load_scene("still-water", dp=0.01, tank_length=0.2))
    p, state = sim.particles, sim.state
    pos = state.position
    idx, _, _ = update(pos, sim.config.neighbours)
    pairs = pair_geometry(pos, idx, sim.params.h, None)
    rho = jnp.full(len(pos), 1000.0)
    beds = bed_rows(p.wall, p.wall_normal, sim.params.gravity)
    normal = np.asarray(p.wall_normal)
    wall = np.asarray(p.wall)
    assert np.all(np.asarray(beds)[wall & (normal[:, 1] > 0.99)])  # every particle of the bed row
    assert not np.any(np.asarray(beds)[wall & (np.abs(normal[:, 0]) > 0.99)])  # no side-wall particle
    mass, fluid = sim.params.mass, np.asarray(p.fluid)
    b = np.asarray(beds)
    # the flat part of the bed with water in the support (the corner particle's normal is tilted)
    flat = b & (normal[:, 1] > 0.99) & np.asarray(jnp.any(gather(p.fluid, idx) & (pairs.w > 0), axis=1))
    assert flat.sum() > 10
    for flow in ((1.0, 0.0), (0.0, -1.0)):
        u = jnp.asarray(np.where(fluid[:, None], flow, 0.0))
        full = np.asarray(velocity_divergence(pairs, u, rho, mass))
        slip = np.asarray(velocity_divergence(pairs, u, rho, mass, beds, p.wall_normal))
        if flow[1] == 0.0:  # along the bed
            np.testing.assert_allclose(slip[flat], 0.0, atol=1e-9)
        else:  # into the bed: compresses its rows, as before
            assert np.all(full[flat] < 0)
            np.testing.assert_allclose(slip[flat], full[flat], rtol=1e-12)
        np.testing.assert_array_equal(slip[~b], full[~b])


def test_a_paddle_sliding_over_the_bed_compresses_no_solid_row():
    # The steep flume's paddle moving at 1 m/s over the fixed bed, the water at rest: pairs of
    # two boundary particles carry no divergence (no water lies between them), so the rows of
    # the fixed particles (bed, corner) see nothing, all their fluid neighbours being at rest,
    # while a fluid row beside the paddle still sees the paddle coming (compression).
    from isph_jax.simulate import prepare

    sim = prepare(isph_jax.load_scene("steep-solid", dp=0.02))
    p, pos = sim.particles, sim.state.position
    idx, _, _ = update(pos, sim.config.neighbours)
    pairs = pair_geometry(pos, idx, sim.params.h, None)
    rho = jnp.full(len(pos), 1000.0)
    paddle = np.asarray(p.paddle)
    u = jnp.asarray(np.where(paddle[:, None], (1.0, 0.0), 0.0))
    solid = p.wall | p.dummy
    full = np.asarray(velocity_divergence(pairs, u, rho, sim.params.mass))
    cut = np.asarray(velocity_divergence(pairs, u, rho, sim.params.mass, solid=solid))
    sees_paddle = np.asarray(jnp.any(gather(p.paddle, idx) & (pairs.w > 0), axis=1))
    fixed_solid = np.asarray(solid) & ~paddle & sees_paddle
    assert fixed_solid.sum() > 5 and np.abs(full[fixed_solid]).max() > 1.0  # what it was
    np.testing.assert_allclose(cut[np.asarray(solid) & ~paddle], 0.0, atol=1e-12)
    fluid = np.asarray(p.fluid) & sees_paddle
    assert fluid.sum() > 5 and np.all(cut[fluid] < 0)
    np.testing.assert_array_equal(cut[fluid], full[fluid])
