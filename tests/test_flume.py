"""Flume scenes: validation of the wave fields, particle generation along the slope, the moving paddle."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from isph_jax import wavemaker
from isph_jax.kernels import lattice_kernel_sum, wendland_c2
from isph_jax.scene import SceneError, load_scene
from isph_jax.scene.build import build_layout, lattice_spacing
from isph_jax.simulate import make_advance, prepare
from isph_jax.state import Kind


def _error(name, **kw) -> str:
    with pytest.raises(SceneError) as info:
        load_scene(name, kw)
    return str(info.value)


def test_study_defaults():
    s = load_scene("steep-solid")
    assert (s.geometry.still_depth, s.geometry.flat_length, s.geometry.slope_cot) == (0.21, 2.07, 2.08)
    assert s.wave.height_ratio == 0.163 and s.physics.turbulence
    m = load_scene("mild-solid")
    assert (m.geometry.flat_length, m.geometry.slope_cot, m.geometry.flume_length) == (2.0, 20.0, 10.0)
    assert m.wave.height_ratio == 0.28


def test_wave_field_errors_name_field_value_and_range():
    assert "wave.height_ratio = 0.9: must be in (0, 0.8]" in _error("steep-solid", height_ratio=0.9)
    assert 'wave.generation = \'piston\': must be one of "paddle" | "profile"' in _error(
        "steep-solid", generation="piston"
    )
    msg = _error("steep-solid", gauges=[0.05, 1.0, 3.5])
    assert "wave.gauges = [0.05, 1.0, 3.5]: [0.05, 3.5] outside the water" in msg
    msg = _error("steep-solid", flat_length=0.2)
    assert "geometry.flat_length = 0.2: the paddle stroke" in msg and "must fit on the flat bed" in msg
    msg = _error("steep-solid", flume_length=2.2)
    assert "geometry.flume_length = 2.2: the slope" in msg and "not above the still water" in msg
    assert "geometry.flat_length = 3.5 is not below geometry.flume_length = 3.0" in _error(
        "steep-solid", flat_length=3.5
    )
    assert "unknown key 'wave.height_ratio': this scene family has no [wave] fields" in _error(
        {"scene": "dam-break", "wave": {"height_ratio": 0.1}}
    )


def test_gauges_from_the_command_line():
    s = load_scene("steep-solid", {"gauges": "0.5, 1.5"})
    assert s.wave.gauges == (0.5, 1.5)
    assert load_scene("steep-solid", {"gauges": "[]"}).wave.gauges == ()
    assert "expected a list of finite numbers" in _error("steep-solid", gauges="a,b")


@pytest.mark.parametrize("generation", ["paddle", "profile"])
def test_slope_lattice_has_no_gaps_or_overlaps(generation):
    """Fluid and boundary particles continue one lattice along the slope: no two closer than the
    lattice spacing, and every fluid particle has a full kernel support (partition of unity)."""
    scene = load_scene("steep-solid", dp=0.02, generation=generation)
    lay = build_layout(scene)
    dp, h = 0.02, 0.024
    ax = lattice_spacing(dp, "hexagonal")[0]
    d, _ = cKDTree(lay.position).query(lay.position, k=2)
    # The rows are stretched by the depth fit (fitted_spacing): nearest neighbours within 2 % of ax.
    assert d[:, 1].min() > 0.97 * ax
    fluid = lay.position[lay.kind == Kind.FLUID]
    # Fluid particles away from the free surface (2h below the still-water line).
    deep = fluid[fluid[:, 1] < 0.21 - 2 * h - 0.05]
    pairs = cKDTree(lay.position).query_ball_point(deep, 2 * h)
    sums = np.array(
        [
            dp**2 * float(np.sum(wendland_c2(jnp.asarray(np.sum((lay.position[j] - p) ** 2, axis=1)), h)))
            for p, j in zip(deep, pairs, strict=True)
        ]
    )
    np.testing.assert_allclose(sums / lattice_kernel_sum(1 / 1.2), 1.0, atol=0.02)
    # Boundary particles along the slope are within 2h + dp below it, none above.
    beach = lay.beach
    slope_b = lay.position[(lay.kind != Kind.FLUID) & (lay.position[:, 0] > beach.toe_x + 0.1)]
    dist = beach.distance(slope_b)
    assert dist.max() < 0 and dist.min() > -(2 * h + dp) - 1e-12


def test_paddle_body_and_profile_start():
    lay = build_layout(load_scene("steep-solid", dp=0.02))
    paddle = lay.position[lay.paddle]
    # The paddle: boundary particles behind x = 0 above the bed, nothing else.
    assert np.all(paddle[:, 0] < 0) and np.all(paddle[:, 1] > 0)
    assert np.all(lay.kind[lay.paddle] != Kind.FLUID)
    # Paddle dummies take the pressure of paddle wall particles.
    assert np.all(lay.paddle[lay.mirror[lay.paddle]])
    prof = build_layout(load_scene("steep-solid", dp=0.02, generation="profile"))
    assert prof.paddle is None
    fluid = prof.kind == Kind.FLUID
    H, h0 = 0.163 * 0.21, 0.21
    crest = prof.built["crest_x"]
    # Crest placed so that the front has fallen to 1 % of H at the toe.
    assert crest + wavemaker.profile_extent(H, h0) == pytest.approx(2.07, abs=1e-9)
    # The water is higher at the crest: about H/dp more rows, within a row.
    near = np.abs(prof.position[:, 0] - crest) < 0.02
    far = np.abs(prof.position[:, 0] - (crest - 1.5)) < 0.02
    top_near = prof.position[fluid & near, 1].max()
    top_far = prof.position[fluid & far, 1].max()
    assert top_near - top_far == pytest.approx(H * (1 - 1 / np.cosh(wavemaker.wavenumber(H, h0) * 1.5) ** 2), abs=0.02)
    u = prof.velocity[fluid]
    assert u[:, 0].max() == pytest.approx(float(wavemaker.celerity(H, h0, 9.81)) * H / (h0 + H), rel=0.02)


def test_paddle_particles_follow_the_paddle_motion():
    """After a chunk of steps the paddle particles sit at rest position + X(t) and move at dX/dt."""
    scene = load_scene("steep-solid", dp=0.02, t_end=2.0, dt_max=2e-3)
    sim = prepare(scene)
    advance = make_advance(sim.config)
    state, stats = advance(sim.state, sim.particles, sim.params, 2.0, 4000)
    assert int(stats.flags) == 0
    t = float(state.time)
    assert t == pytest.approx(2.0)
    H, h0 = 0.163 * 0.21, 0.21
    x = float(wavemaker.paddle_position(jnp.asarray(t), H, h0, 9.81))
    v = float(wavemaker.paddle_velocity(jnp.asarray(t), H, h0, 9.81))
    on = np.asarray(sim.particles.paddle)
    moved = np.asarray(state.position)[on] - np.asarray(sim.particles.rest_position)[on]
    np.testing.assert_allclose(moved[:, 0], x, atol=1e-12)
    np.testing.assert_allclose(moved[:, 1], 0.0, atol=0)
    np.testing.assert_allclose(np.asarray(state.velocity)[on, 0], v, atol=1e-12)
    # No fluid particle got behind the paddle.
    fluid = np.asarray(sim.particles.kind) == Kind.FLUID
    assert np.asarray(state.position)[fluid, 0].min() > x
    jax.clear_caches()
