"""Wendland C2 kernel: normalisation, partition of unity, gradient symmetry, lattice factors."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax  # noqa: F401  (enables float64)
from isph_jax.kernels import (
    SUPPORT,
    lattice_gradient_factor,
    lattice_kernel_sum,
    lattice_laplacian_factor,
    lattice_pressure_stiffness,
    lattice_shear_modulus,
    wendland_c2,
    wendland_c2_grad_factor,
)
from isph_jax.neighbours import allocate, update
from isph_jax.pairs import pair_geometry
from isph_jax.pressure import pressure_acceleration
from isph_jax.scene.build import lattice_fill


def test_kernel_integrates_to_one(validation):
    # 2D integral = int_0^{2h} W(r) 2 pi r dr, by Gauss-Legendre with 200 nodes:
    # the integrand is a polynomial of degree 6 in r, so the quadrature is exact to rounding.
    h = 0.37
    x, w = np.polynomial.legendre.leggauss(200)
    r = (x + 1) * h  # maps [-1, 1] to [0, 2h]
    integrand = np.asarray(wendland_c2(jnp.asarray(r**2), h)) * 2 * math.pi * r
    total = np.sum(w * integrand) * h
    validation(
        "core-kernel",
        "Wendland C2 kernel integral",
        "",
        "exact (1)",
        f"|integral - 1| = {abs(total - 1):.0e}",
        abs(total - 1) < 1e-12,
        "1e-12",
    )
    assert total == pytest.approx(1.0, abs=1e-12)


def test_kernel_vanishes_outside_support_and_gradient_matches_derivative():
    h = 0.1
    r = np.linspace(0.0, 2.5 * h, 501)
    W = np.asarray(wendland_c2(jnp.asarray(r**2), h))
    assert np.all(W[r >= SUPPORT * h] == 0.0)
    # dW/dr by central differences against the analytic factor F = (dW/dr)/r.
    dr = 1e-7
    dwdr = (
        np.asarray(wendland_c2(jnp.asarray((r + dr) ** 2), h)) - np.asarray(wendland_c2(jnp.asarray((r - dr) ** 2), h))
    ) / (2 * dr)
    F = np.asarray(wendland_c2_grad_factor(jnp.asarray(r**2), h))
    inside = (r > 1e-3) & (r < 1.99 * h)
    np.testing.assert_allclose(F[inside] * r[inside], dwdr[inside], rtol=1e-6, atol=1e-6 * np.abs(dwdr).max())


def _interior_sums(h_over_dp, arrangement="square"):
    dp = 0.01
    h = h_over_dp * dp
    pos = lattice_fill(0.0, 0.2, 0.0, 0.2, dp, arrangement)
    spec = allocate(pos, SUPPORT * h, ((0, 0.2), (0, 0.2)))
    idx, overflow, _ = update(jnp.asarray(pos), spec)
    assert not overflow
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    centre = np.argmin(np.sum((pos - 0.1) ** 2, axis=1))
    return dp, pos, pairs, centre


@pytest.mark.parametrize("arrangement", ["hexagonal", "square"])
@pytest.mark.parametrize("h_over_dp", [1.2, 1.5])
def test_partition_of_unity_and_zero_gradient_sum_on_lattice(h_over_dp, arrangement):
    dp, _pos, pairs, i = _interior_sums(h_over_dp, arrangement)
    unity = dp**2 * float(jnp.sum(pairs.w[i]))
    # The discrete sum is not exactly 1 (1.018 square, 1.015 hexagonal at h = 1.2 dp):
    # it equals the infinite-lattice value computed independently on the host.
    assert unity == pytest.approx(lattice_kernel_sum(1 / h_over_dp, arrangement), rel=1e-12)
    assert abs(unity - 1.0) < 0.02
    grad_sum = dp**2 * np.asarray(jnp.sum(pairs.grad_w[i], axis=0))
    assert np.abs(grad_sum).max() < 1e-12  # symmetric lattice: exact cancellation


def test_gradient_is_antisymmetric():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 0.2, (300, 2))
    h = 0.012
    spec = allocate(pos, SUPPORT * h, ((0, 0.2), (0, 0.2)))
    idx, _, _ = update(jnp.asarray(pos), spec)
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    g = np.asarray(pairs.grad_w)
    idx = np.asarray(idx)
    for i in range(0, 300, 7):
        for c, j in enumerate(idx[i]):
            if j < 300:
                back = np.flatnonzero(idx[j] == i)[0]
                np.testing.assert_allclose(g[i, c], -g[j, back], atol=1e-9)


@pytest.mark.parametrize("arrangement", ["hexagonal", "square"])
def test_lattice_factors_match_sph_derivatives_of_polynomials(arrangement):
    # The gradient of P = 3x on the lattice equals c * 3 and the Laplacian of x^2 equals l * 2.
    dp, pos, pairs, i = _interior_sums(1.2, arrangement)
    x = jnp.asarray(pos[:, 0])
    vol = dp**2
    from isph_jax.pairs import gather

    grad = vol * jnp.sum((gather(3 * x, pairs.idx) - 3 * x[i])[i][:, None] * pairs.grad_w[i], axis=0)
    assert float(grad[0]) == pytest.approx(3 * lattice_gradient_factor(1 / 1.2, arrangement), rel=1e-10)
    h = 1.2 * dp
    lap = -vol * jnp.sum(
        pairs.f[i] * pairs.r2[i] / (pairs.r2[i] + (0.1 * h) ** 2) * 2 * (gather(x**2, pairs.idx)[i] - x[i] ** 2)
    )
    assert float(lap) == pytest.approx(2 * lattice_laplacian_factor(1 / 1.2, arrangement), rel=1e-10)


def _pressure_force_work(arrangement, mode, h_over_dp=1.2):
    """``sum_i u_i . a_i`` of the SPH pressure force (uniform P) after displacing a periodic lattice by ``u``.

    Positive work means the force pushes further along the displacement: the
    lattice is not a stable equilibrium under that load.
    """
    dp = 0.01
    h = h_over_dp * dp
    from isph_jax.scene.build import lattice_spacing

    ax, az = lattice_spacing(dp, arrangement)
    nx, nz = 24, 24
    L, H = nx * ax, nz * az
    pos = lattice_fill(0.0, L - 1e-9, 0.0, H - 1e-9, dp, arrangement)
    u = mode(pos, ax, az) * 1e-3 * dp
    r = pos + u
    spec = allocate(pos, SUPPORT * h, ((0.0, L), (-0.1, H + 0.1)), periodic_length=L)
    idx, overflow, _ = update(jnp.asarray(r), spec)
    assert not overflow
    pairs = pair_geometry(jnp.asarray(r), idx, h, L)
    n = len(pos)
    a = np.asarray(pressure_acceleration(pairs, jnp.full(n, 1000.0), jnp.ones(n), dp**2))
    # Only rows far from the (non-periodic) top and bottom edges.
    inner = (pos[:, 1] > 3 * h) & (pos[:, 1] < H - 3 * h)
    return float(np.sum(u[inner] * a[inner]))


def test_square_lattice_is_unstable_under_pressure_and_hexagonal_is_not():
    # Independent check of kernels.lattice_pressure_stiffness with the solver's own force:
    # alternate columns displaced vertically (the mode it predicts unstable at h = 1.2 dp).
    def columns(pos, ax, az):
        col = np.round(pos[:, 0] / ax - 0.5).astype(int)
        return np.stack([np.zeros(len(pos)), (-1.0) ** col], axis=1)

    assert lattice_pressure_stiffness(1 / 1.2, "square") < -0.1
    assert _pressure_force_work("square", columns) > 0
    assert lattice_pressure_stiffness(1 / 1.2, "hexagonal") == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(3):
        assert _pressure_force_work("hexagonal", lambda pos, ax, az: rng.standard_normal(pos.shape)) < 0


@pytest.mark.parametrize("h_over_dp", [1.2, 1.4, 1.5])
def test_uniform_pressure_gives_the_lattice_the_predicted_shear_modulus(h_over_dp):
    # Independent check of kernels.lattice_shear_modulus with the solver's own force: a periodic
    # hexagonal lattice under a uniform P, sheared by u_z = e sin(k x) with one wavelength over the
    # period (k h = 0.12 at 64 columns), must accelerate as a solid of shear modulus G:
    # a_z = -(G / rho) k^2 u_z. The long-wave formula drops terms of relative size (k h)^2 / 10, about
    # 0.2 %; the tolerance, 2 % of G / P at h = 1.2 dp, covers that and is ten times smaller than the
    # differences between the three smoothing lengths.
    dp, rho, P = 0.01, 1.0, 1000.0
    h = h_over_dp * dp
    from isph_jax.scene.build import lattice_spacing

    ax, az = lattice_spacing(dp, "hexagonal")
    nx, nz = 64, 16
    L, H = nx * ax, nz * az
    pos = lattice_fill(0.0, L - 1e-9, 0.0, H - 1e-9, dp, "hexagonal")
    k = 2 * np.pi / L
    u = np.stack([np.zeros(len(pos)), 1e-4 * dp * np.sin(k * pos[:, 0])], axis=1)
    r = jnp.asarray(pos + u)
    spec = allocate(pos, SUPPORT * h, ((0.0, L), (-0.1, H + 0.1)), periodic_length=L)
    idx, overflow, _ = update(r, spec)
    assert not overflow
    n = len(pos)
    a = np.asarray(pressure_acceleration(pair_geometry(r, idx, h, L), jnp.full(n, P), jnp.full(n, rho), rho * dp**2))
    inner = (pos[:, 1] > 3 * h) & (pos[:, 1] < H - 3 * h)
    # Least squares over the inner rows: a_z = -s u_z.
    s = -np.sum(a[inner, 1] * u[inner, 1]) / np.sum(u[inner, 1] ** 2)
    expected = P / rho * k**2 * lattice_shear_modulus(1 / h_over_dp)
    assert s == pytest.approx(expected, abs=0.02 * P / rho * k**2 * lattice_shear_modulus(1 / 1.2))
