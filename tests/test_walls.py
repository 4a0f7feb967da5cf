"""The kinematic wall condition (physics.walls): the gap to a solid surface and no penetration."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax as isph
from isph_jax import neighbours, simulate
from isph_jax.pairs import gather, pair_geometry
from isph_jax.physics.free_surface import unsupported
from isph_jax.physics.walls import MIN_WALL_GAP, no_penetration, wall_gap
from isph_jax.scene.build import lattice_spacing
from isph_jax.simulate import prepare
from isph_jax.state import Kind

from .helpers import keep_particles

DROP_DP = 0.02
"""Spacing of the lone-drop scene [m]."""


def _gaps(sim, position):
    r = jnp.asarray(position)
    idx, overflow, _ = neighbours.update(r, sim.config.neighbours)
    assert not overflow
    pairs = pair_geometry(r, idx, sim.params.h, sim.config.neighbours.periodic_length)
    p = sim.particles
    gap, nearest = wall_gap(pairs, p.wall | p.dummy, p.wall_normal, p.wall_depth)
    return np.asarray(gap), np.asarray(gather(p.wall_normal, nearest))


def test_gap_in_a_tank_at_rest_is_the_height_above_the_bed_and_the_distance_from_the_side_walls():
    """Still-water tank at rest: the solid surfaces are the bed z = 0 and the side walls x = 0 and
    x = L (the wall particles sit dp/2 behind them). Away from the corners each fluid particle's gap is its
    distance from the nearest of those planes; within reach of a corner block the diagonal planes of
    the block's particles make it smaller, never larger. No particle at rest is within MIN_WALL_GAP dp:
    the closest, 0.27 dp, are the rows of the hexagonal lattice that end a quarter of their spacing
    (1.075 dp) short of a side wall."""
    sim = prepare(isph.load_scene("still-water"))
    dp, fluid = float(sim.params.dp), np.asarray(sim.particles.fluid)
    r = np.asarray(sim.state.position)
    gap, normal = _gaps(sim, r)
    length = sim.layout.built["tank_length"]
    x, z = r[fluid, 0], r[fluid, 1]
    exact = np.minimum(z, np.minimum(x, length - x))
    g = gap[fluid]
    reach = np.isfinite(g)
    corner = (np.minimum(x, length - x) < 3 * dp) & (z < 3 * dp)
    plane = reach & ~corner
    assert plane.sum() > 50
    np.testing.assert_allclose(g[plane], exact[plane], atol=1e-9)
    assert np.all(g[reach & corner] <= exact[reach & corner] + 1e-9)
    assert (exact[~reach] > 2 * float(sim.params.h) - dp).all()  # no wall in reach: far from them
    assert g.min() == pytest.approx(0.25 * lattice_spacing(dp, "hexagonal")[0], rel=0.01)  # spacing fitted to the tank
    assert g.min() > MIN_WALL_GAP * dp
    bed = plane & (z < x) & (z < length - x)
    np.testing.assert_allclose(normal[fluid][bed], np.tile([0.0, 1.0], (bed.sum(), 1)), atol=1e-12)


def test_no_penetration_removes_only_the_approach_below_the_gap():
    n = jnp.array([[0.0, 1.0]] * 4)
    u = jnp.array([[0.3, -0.2], [0.3, 0.2], [0.3, -0.2], [0.3, -0.2]])
    wall = jnp.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -0.5]])
    gap = jnp.array([0.001, 0.001, 0.004, 0.001])
    held = np.asarray(no_penetration(u, wall, gap, n, 0.0025))
    # Approaching below the gap: the normal part goes, the tangential stays. Receding, above the gap,
    # or slower than a wall that moves away (relative velocity +0.3 along n): unchanged.
    np.testing.assert_allclose(held, [[0.3, 0.0], [0.3, 0.2], [0.3, -0.2], [0.3, -0.2]])
    # Against a wall moving into the particle, the particle takes the wall's normal velocity.
    pushed = np.asarray(no_penetration(u[:1], jnp.array([[0.0, 0.4]]), gap[:1], n[:1], 0.0025))
    np.testing.assert_allclose(pushed, [[0.3, 0.4]])


def _drop_on_the_beach_face(monkeypatch, t_end, gap):
    """The steep slope at dp = DROP_DP with one fluid particle left, ``gap`` dp in front of the beach face
    at x = 2.83 m (1:2.08 from x = 2.07 m), at rest: a drop left behind by the backwash."""
    scene = isph.load_scene("steep-solid", dp=DROP_DP, t_end=t_end, output_interval=0.02)
    build = simulate.build_layout
    cot = scene.geometry.slope_cot
    toe = scene.geometry.flat_length
    normal = np.array([-1.0, cot]) / np.hypot(1.0, cot)

    def drop(scene):
        layout = build(scene)
        fluid = layout.kind == Kind.FLUID
        pos = np.array(layout.position, copy=True)
        i = np.flatnonzero(fluid)[0]
        pos[i] = np.array([2.83, (2.83 - toe) / cot]) + gap * DROP_DP * normal
        keep = ~fluid
        keep[i] = True
        return keep_particles(dataclasses.replace(layout, position=pos, velocity=np.zeros_like(pos)), keep)

    monkeypatch.setattr(simulate, "build_layout", drop)
    return scene


def test_a_lone_drop_on_a_beach_face_slides_down_it_without_sinking_in(monkeypatch):
    """With no water round it the drop is free surface (P = 0) and little in the PPE holds it out of
    the wall: without the wall condition it sinks steadily while sliding down (dp = 0.02 m), from 0.5 dp
    to 0.15 dp in front of the face within 0.6 s, and from 0.2 dp in front to 0.76 dp behind it. Started 0.2 dp in
    front, with the condition its gap never falls below MIN_WALL_GAP dp by more than one step's approach
    (about dt |u_n| = 1e-3 s x 0.5 m/s = 0.025 dp), and it is flagged free surface in every frame."""
    scene = _drop_on_the_beach_face(monkeypatch, t_end=0.6, gap=0.2)
    sim = prepare(scene)
    result = isph.run(scene)
    assert result.summary["status"] == "ok"
    fluid = np.asarray(sim.particles.fluid)
    gaps = np.array([_gaps(sim, f.position)[0][fluid][0] for f in result.frames])
    assert gaps.min() > (MIN_WALL_GAP - 0.025) * DROP_DP, gaps.min() / DROP_DP
    assert all(f.free_surface[fluid][0] for f in result.frames[1:])
    start, end = result.frames[0].position[fluid][0], result.frames[-1].position[fluid][0]
    assert end[0] < start[0] - 0.1 and end[1] < start[1]  # it slid down the face, 0.1 m or more


@pytest.mark.parametrize("others", [0, 1])
def test_a_fluid_particle_with_no_fluid_neighbour_is_free_surface(others):
    """A particle whose support holds only wall particles is a drop, free surface however full of wall
    its support is (unsupported; here half a spacing from a bed's top row). With one more fluid particle
    beside it both are held up by the wall, as a sheet one particle thick is (whose flags come from the
    moment, not from unsupported)."""
    dp = 0.01
    h = 1.2 * dp
    bed = np.array([[i * dp, -k * dp] for i in range(-5, 6) for k in range(3)])
    drop = np.array([[0.0, 0.5 * dp], [dp, dp]])[: 1 + others]
    pos = np.concatenate([drop, bed])
    spec = neighbours.allocate(pos, 2 * h, ((-0.1, 0.1), (-0.1, 0.1)))
    idx, overflow, _ = neighbours.update(jnp.asarray(pos), spec)
    assert not overflow
    pairs = pair_geometry(jnp.asarray(pos), idx, h, None)
    fluid = jnp.asarray(np.arange(len(pos)) < len(drop))
    flags = np.asarray(unsupported(pairs, jnp.zeros(len(pos), bool), fluid))
    assert flags[: len(drop)].tolist() == [others == 0] * len(drop)
    assert not flags[len(drop) :].any()
