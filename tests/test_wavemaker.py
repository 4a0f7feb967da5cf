"""Piston paddle motion and the solitary profile (PHYSICS.md section 7) against their defining relations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax  # noqa: F401  (float64)
from isph_jax import wavemaker as wm

G, H0 = 9.81, 0.21
T = jnp.linspace(0.0, 6.0, 6001)


@pytest.mark.parametrize("eps", [0.1, 0.163, 0.3, 0.6])
@pytest.mark.parametrize("motion", wm.MOTIONS)
def test_stroke_and_start_at_rest(eps, motion):
    H = eps * H0
    x = wm.paddle_position(T, H, H0, G, motion)
    v = wm.paddle_velocity(T, H, H0, G, motion)
    s = float(wm.stroke(H, H0))
    # S = 4 sqrt(H (H + h0) / 3), by hand for eps = 0.163: 4 sqrt(0.03423 * 0.24423 / 3) = 0.211155 m
    if eps == 0.163:
        assert s == pytest.approx(0.211155, abs=1e-6)
    assert float(x[0]) == 0.0
    # At rest: 1e-3 of the peak velocity (theta(0) = -3.80: 4 exp(-7.6) = 2e-3 bound).
    assert abs(float(v[0])) < 2e-3 * float(jnp.max(v))
    # Monotone, and the travelled stroke is S less the start offset (5e-4 S, see START_THETA).
    assert bool(jnp.all(jnp.diff(x) >= -1e-15))
    assert float(x[-1]) == pytest.approx(s, rel=2e-3)


@pytest.mark.parametrize("motion", wm.MOTIONS)
def test_velocity_is_the_derivative_of_position(motion):
    H = 0.25 * H0
    dt = 1e-5
    t = jnp.linspace(0.5, 4.0, 200)
    fd = (wm.paddle_position(t + dt, H, H0, G, motion) - wm.paddle_position(t - dt, H, H0, G, motion)) / (2 * dt)
    v = wm.paddle_velocity(t, H, H0, G, motion)
    # Central differences are exact to O(dt^2 X''') ~ 1e-10 m/s here.
    np.testing.assert_allclose(np.asarray(fd), np.asarray(v), atol=1e-8)
    ad = jax.vmap(jax.grad(lambda s: wm.paddle_position(s, H, H0, G, motion)))(t)
    np.testing.assert_allclose(np.asarray(ad), np.asarray(v), atol=1e-12)
    acc_fd = (wm.paddle_velocity(t + dt, H, H0, G, motion) - wm.paddle_velocity(t - dt, H, H0, G, motion)) / (2 * dt)
    np.testing.assert_allclose(np.asarray(wm.paddle_acceleration(t, H, H0, G, motion)), np.asarray(acc_fd), atol=1e-7)


def test_exact_motion_solves_the_implicit_relation(validation):
    """``X = (2 eps / beta) tanh(beta (c t' - X) / 2)`` to rounding, with X shifted to start at 0."""
    H = 0.4 * H0
    eps = H / H0
    beta = np.sqrt(3 * eps / (1 + eps)) / H0
    c = np.sqrt(G * (H + H0))
    t = np.linspace(0.0, 5.0, 101)
    x_shifted = np.asarray(wm.paddle_position(jnp.asarray(t), H, H0, G, "exact"))
    x0 = -(2 * eps / beta) * np.tanh(wm.START_THETA)  # X at t = 0 of the unshifted motion
    x = x_shifted + x0
    ts = t - float(wm.start_delay(H, H0, G))
    gap = np.abs(x - (2 * eps / beta) * np.tanh(beta * (c * ts - x) / 2)).max()
    validation(
        "wave-paddle",
        "piston paddle motion, H/h0 = 0.4",
        "",
        "the implicit Rayleigh relation",
        f"solved to {gap:.0e} m",
        gap < 1e-13,
        "1e-13 m",
    )
    np.testing.assert_allclose(x, (2 * eps / beta) * np.tanh(beta * (c * ts - x) / 2), atol=1e-13)


def test_velocity_is_the_depth_averaged_water_velocity():
    """dX/dt = c eta / (h0 + eta) under the crest: peak c eps / (1 + eps)."""
    H = 0.3 * H0
    v = wm.paddle_velocity(T, H, H0, G, "exact")
    c = np.sqrt(G * (H + H0))
    assert float(jnp.max(v)) == pytest.approx(c * 0.3 / 1.3, rel=1e-6)


def test_linearised_motion_converges_to_exact_for_small_waves():
    """The phase error of the linearisation is beta X / 2 <= eps, so the difference shrinks with eps."""
    diffs = []
    for eps in (0.01, 0.02, 0.05):
        H = eps * H0
        d = jnp.max(jnp.abs(wm.paddle_position(T, H, H0, G, "exact") - wm.paddle_position(T, H, H0, G, "linear")))
        diffs.append(float(d / wm.stroke(H, H0)))
    assert diffs[0] < 5e-3
    assert diffs[0] < diffs[1] < diffs[2]


def test_paddle_motion_is_differentiable_in_wave_height():
    t = jnp.asarray(2.0)

    def x_of(H):
        return wm.paddle_position(t, H, H0, G, "exact")

    H, dH = 0.2 * H0, 1e-7
    fd = (x_of(H + dH) - x_of(H - dH)) / (2 * dH)
    assert float(jax.grad(x_of)(H)) == pytest.approx(float(fd), rel=1e-6)


def test_solitary_profile():
    H, x0 = 0.2 * H0, 1.0
    x = jnp.linspace(-2.0, 4.0, 3001)
    z = jnp.full_like(x, 0.1)
    eta, _u, _w = wm.solitary_profile(x, z, x0, H, H0, G)
    assert float(jnp.max(eta)) == pytest.approx(H, rel=1e-6)
    # k = sqrt(3H / (4 h0^3)): eta(x0 + 1/k) = H sech^2(1) = 0.41998 H
    k = float(wm.wavenumber(H, H0))
    e1 = wm.solitary_profile(jnp.asarray(x0 + 1 / k), 0.0, x0, H, H0, G)[0]
    assert float(e1) == pytest.approx(0.419974 * H, rel=1e-5)
    # 1 % point of the profile.
    ext = wm.profile_extent(H, H0)
    assert float(wm.solitary_profile(jnp.asarray(x0 + ext), 0.0, x0, H, H0, G)[0]) == pytest.approx(0.01 * H, rel=1e-9)

    # The velocity field is divergence-free: du/dx + dw/dz = 0 (w linear in z).
    def div(xz):
        def u_of(p):
            _, uu, ww = wm.solitary_profile(p[0], p[1], x0, H, H0, G)
            return jnp.stack([uu, ww])

        return jnp.trace(jax.jacfwd(u_of)(xz))

    pts = jnp.stack([x[::100], z[::100]], axis=1)
    assert float(jnp.max(jnp.abs(jax.vmap(div)(pts)))) < 1e-12
