"""Laminar viscosity: exact for quadratic fields on a lattice; Morris no-slip factor at walls."""

import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax as isph
from isph_jax import Kind
from isph_jax.kernels import SUPPORT, lattice_laplacian_factor
from isph_jax.neighbours import allocate, update
from isph_jax.pairs import pair_geometry
from isph_jax.physics.viscosity import laminar_viscosity, no_slip_factor
from isph_jax.simulate import prepare

from .helpers import square_lattice


def test_viscous_term_of_a_parabolic_profile():
    # u = (z^2, 0): nu lap u = (2 nu, 0); the SPH sum gives 2 nu times the lattice factor.
    dp, nu = 0.01, 1e-3
    h = 1.2 * dp
    pos = square_lattice(20, dp)
    spec = allocate(pos, SUPPORT * h, ((0, 0.2), (0, 0.2)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    u = jnp.stack([jnp.asarray(pos[:, 1] ** 2), jnp.zeros(len(pos))], axis=1)
    acc = np.asarray(laminar_viscosity(pairs, u, jnp.full(len(pos), 1000.0), 1000.0 * dp**2, nu, h))
    interior = np.all((pos > 0.03) & (pos < 0.17), axis=1)
    np.testing.assert_allclose(acc[interior, 0], 2 * nu * lattice_laplacian_factor(1 / 1.2, "square"), rtol=1e-10)


def test_no_slip_factor_extrapolates_to_the_wall_surface():
    # Fluid particle 0.3 dp above the bottom surface z = 0, wall particles 0.5 and 1.5 dp below it.
    dp = 0.01
    pos = np.array([[0.0, 0.3 * dp], [0.0, -0.5 * dp], [0.0, -1.5 * dp]])
    spec = allocate(pos, 0.03, ((-0.05, 0.05), (-0.05, 0.05)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, 0.012, None)
    boundary = jnp.array([False, True, True])
    normal = jnp.array([[0.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    depth = jnp.array([0.0, 0.5 * dp, 1.5 * dp])
    beta = np.asarray(no_slip_factor(pairs, boundary, normal, depth))
    row = {int(j): b for j, b in zip(np.asarray(idx)[0], beta[0], strict=True)}
    assert row[0] == 1.0
    assert row[1] == pytest.approx(1.5)  # 1 + 0.5/0.3 = 2.67, capped at 1.5
    assert row[2] == pytest.approx(1.5)
    far = np.asarray(no_slip_factor(pairs._replace(dx=pairs.dx * 4), boundary, normal, depth))
    # Four times the separation: d_i = 4 (0.8 dp) - 0.5 dp = 2.7 dp, below the cap.
    assert {int(j): b for j, b in zip(np.asarray(idx)[0], far[0], strict=True)}[1] == pytest.approx(1 + 0.5 / 2.7)


def test_tank_walls_know_their_surface():
    sim = prepare(isph.load_scene("still-water", dp=0.02))
    kind = np.asarray(sim.particles.kind)
    pos = sim.layout.position
    n = np.asarray(sim.particles.wall_normal)
    d = np.asarray(sim.particles.wall_depth)
    L = sim.scene.geometry.tank_length
    bottom = (kind != Kind.FLUID) & (pos[:, 1] < 0) & (pos[:, 0] > 0) & (pos[:, 0] < L)
    np.testing.assert_allclose(n[bottom], [[0.0, 1.0]] * bottom.sum(), atol=1e-12)
    np.testing.assert_allclose(d[bottom], -pos[bottom, 1])
    left = (kind != Kind.FLUID) & (pos[:, 0] < 0) & (pos[:, 1] > 0)
    np.testing.assert_allclose(n[left], [[1.0, 0.0]] * left.sum(), atol=1e-12)
    assert np.all(d[kind == Kind.FLUID] == 0) and np.all(d[kind != Kind.FLUID] > 0)
