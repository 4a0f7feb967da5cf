"""The first sloshing mode of linear potential theory (isph_jax.sloshing) and the sloshing-tank scene."""

import numpy as np
import pytest

import isph_jax as isph
from isph_jax import Kind, SceneError, sloshing
from isph_jax.simulate import prepare

L, H0, G = 1.2, 0.21, 9.81


def test_mode_is_a_potential_flow_that_meets_the_walls():
    # Incompressible and irrotational (central differences, step 1e-5 m: truncation ~1e-10 of k^2),
    # no flow through the side walls and the bed, and vertical speed cos(k x) at the still surface.
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(0.05, L - 0.05, 50), rng.uniform(0.02, H0 - 0.02, 50)])
    e = 1e-5

    def d(axis, component):
        step = np.zeros(2)
        step[axis] = e
        return (
            sloshing.mode_shape(p + step, L, H0)[:, component] - sloshing.mode_shape(p - step, L, H0)[:, component]
        ) / (2 * e)

    scale = sloshing.wavenumber(L)
    assert np.abs(d(0, 0) + d(1, 1)).max() < 1e-8 * scale
    assert np.abs(d(1, 0) - d(0, 1)).max() < 1e-8 * scale
    z = rng.uniform(0, H0, 20)
    x = rng.uniform(0, L, 20)
    assert np.abs(sloshing.mode_shape(np.column_stack([np.zeros(20), z]), L, H0)[:, 0]).max() < 1e-12
    assert np.abs(sloshing.mode_shape(np.column_stack([np.full(20, L), z]), L, H0)[:, 0]).max() < 1e-12
    assert np.abs(sloshing.mode_shape(np.column_stack([x, np.zeros(20)]), L, H0)[:, 1]).max() < 1e-12
    top = sloshing.mode_shape(np.column_stack([x, np.full(20, H0)]), L, H0)[:, 1]
    np.testing.assert_allclose(top, np.cos(np.pi * x / L), atol=1e-12)


def test_frequency_meets_the_free_surface_condition_and_the_long_wave_limit():
    # phi ~ cos(k x) cosh(k z) cos(omega t): phi_tt + g phi_z = 0 at z = h0 gives omega^2 cosh = g k sinh.
    k, omega = sloshing.wavenumber(L), sloshing.frequency(L, H0, G)
    assert omega**2 * np.cosh(k * H0) == pytest.approx(G * k * np.sinh(k * H0), rel=1e-12)
    # Long tank (k h0 = 0.0066): the shallow-water speed sqrt(g h0), to (k h0)^2 / 6 = 7e-6.
    assert sloshing.frequency(100.0, H0, G) / sloshing.wavenumber(100.0) == pytest.approx(np.sqrt(G * H0), rel=1e-5)


def test_modal_velocity_and_first_zero():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, L, 200), rng.uniform(0, H0, 200)])
    u = 0.7 * sloshing.mode_shape(p, L, H0)
    assert sloshing.modal_velocity(p, u, L, H0) == pytest.approx(0.7, rel=1e-12)
    t = np.linspace(0.0, 1.0, 11)
    # cos(2 t) is zero at pi / 4 = 0.7854; linear interpolation between 0.7 and 0.8 errs by < 3e-4.
    assert sloshing.first_zero(t, np.cos(2 * t)) == pytest.approx(np.pi / 4, abs=3e-4)
    assert sloshing.first_zero(t, 1 + t) is None
    # Every sign change, in order: cos(2 t) on [0, 3] at the same spacing is zero at pi / 4 and 3 pi / 4.
    t = np.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(sloshing.zeros(t, np.cos(2 * t)), [np.pi / 4, 3 * np.pi / 4], atol=3e-4)
    # A sample exactly at the zero is one crossing, at its own time; touching zero, or starting or
    # ending on it, is none.
    np.testing.assert_array_equal(sloshing.zeros([0.0, 1.0, 2.0], [1.0, 0.0, -1.0]), [1.0])
    np.testing.assert_array_equal(sloshing.zeros([0.0, 1.0, 2.0, 3.0], [-1.0, 0.0, 0.0, 1.0]), [1.0])
    assert len(sloshing.zeros([0.0, 1.0, 2.0], [1.0, 0.0, 1.0])) == 0
    assert len(sloshing.zeros([0.0, 1.0, 2.0], [0.0, -1.0, -2.0])) == 0


def test_sloshing_tank_starts_with_the_mode():
    scene = isph.load_scene("sloshing-tank")
    sim = prepare(scene)
    fluid = np.asarray(sim.particles.kind) == Kind.FLUID
    p, u = np.asarray(sim.state.position)[fluid], np.asarray(sim.state.velocity)[fluid]
    built = sim.layout.built
    # The built tank holds a whole number of lattice columns, and its water the still depth exactly.
    assert fluid.sum() * scene.numerics.dp**2 == pytest.approx(built["tank_length"] * built["water_depth"], rel=1e-9)
    omega = sloshing.frequency(built["tank_length"], built["water_depth"], G)
    assert sloshing.modal_velocity(p, u, built["tank_length"], built["water_depth"]) == pytest.approx(
        scene.geometry.amplitude * omega, rel=1e-12
    )
    assert np.all(np.asarray(sim.state.velocity)[~fluid] == 0)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            {"amplitude": 0.03},
            "geometry.amplitude = 0.03 is above 0.1 * geometry.water_depth = 0.021 (geometry.water_depth = 0.21)",
        ),
        ({"amplitude": -0.001}, "geometry.amplitude = -0.001"),
        ({"water_depth": 0.39, "amplitude": 0.02}, "geometry.water_depth + geometry.amplitude = 0.41 is above"),
    ],
)
def test_sloshing_tank_errors_name_the_field(overrides, message):
    with pytest.raises(SceneError) as error:
        isph.load_scene("sloshing-tank", **overrides)
    assert message in str(error.value)


def test_a_small_amplitude_is_not_a_span():
    # Lengths of the geometry must be at least 2 dp across; the amplitude is not one.
    assert isph.load_scene("sloshing-tank", amplitude=0.001).geometry.amplitude == 0.001
