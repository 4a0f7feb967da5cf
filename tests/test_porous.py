"""Porous media: apparent porosity, Ergun drag, porosity-aware free surface, porous scenes.

References: PHYSICS.md sections 3, 4 and 6 and the closed forms written out
in each test (Kozeny-Carman, the terminal velocity of a uniform medium).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax as isph
from isph_jax import neighbours
from isph_jax.pairs import pair_geometry
from isph_jax.physics import porosity as po
from isph_jax.physics.free_surface import porous_free_surface_ratio, porous_surface_ratio
from isph_jax.physics.resistance import FORCHHEIMER, ergun_coefficients, implicit_drag
from isph_jax.scene.schema import permeability_of
from isph_jax.simulate import prepare
from isph_jax.state import Kind

NU, NW, G = 1.0e-6, 0.49, 9.81
KP_STUDY = (1.21e-10, 3.02e-7, 1.21e-4)  # both ends of the study's series and one between


@pytest.fixture(scope="module")
def tank():
    """The porous still-water tank as prepared for a run (dp = 0.01 m, block x in [0.2, 0.4] m)."""
    return prepare(isph.load_scene("porous-still-water"))


def _porosity_at(sim, points):
    loc = po.local_medium(sim.particles.medium, jnp.asarray(points), sim.params)
    return np.asarray(loc.porosity)


def test_kozeny_carman_of_the_liu_dam():
    # D50 = 15.9 mm, n = 0.49: Kp = 0.0159^2 0.49^3 / (150 0.51^2) = 2.528e-4 * 0.117649 / 39.015 = 7.62e-7 m^2
    assert float(po.kozeny_carman(0.0159, 0.49)) == pytest.approx(7.624e-7, rel=1e-3)
    scene = isph.load_scene("porous-dam-break")
    assert isph.scene.schema.permeability_of(scene) == pytest.approx(7.624e-7, rel=1e-3)


def test_porosity_is_one_in_clear_water_nw_in_the_medium_and_monotone_between(tank, validation):
    h = float(tank.params.h)
    x = np.linspace(0.0, 0.3, 601)  # from the left wall to the block's centre, at mid-depth
    nw = _porosity_at(tank, np.stack([x, np.full_like(x, 0.15)], axis=1))
    # The porous particles nearest the face sit up to one lattice column inside it.
    face = tank.layout.porous.particles[:, 0].min()
    assert np.all(nw[x < face - 2.0 * h - 1e-9] == 1.0)
    # Deep inside: Nw up to the ripple of the porous particles' kernel sum between
    # lattice sites (the fill reads 1 on a site and 0.98 between sites at h = 1.2 s).
    assert np.allclose(nw[x > face + 2.0 * h], NW, atol=0.02 * (1.0 - NW))
    f = (1.0 - nw) / (1.0 - NW)
    start, end = np.argmax(f > 0.05), np.argmax(f > 0.95)
    clear = nw[x < face - 2.0 * h - 1e-9]
    deep = nw[x > face + 2.0 * h]
    monotone = bool(np.all(np.diff(nw[start : end + 1]) < 0.0))
    width = (x[end] - x[start]) / h
    validation(
        "porous-field",
        "apparent porosity across a block face",
        "",
        "PHYSICS.md section 3: 1 in clear water, Nw inside, monotone over about 2h",
        f"{clear.min():g} beyond 2h outside; {deep.min():.4f} .. {deep.max():.4f} beyond 2h inside (Nw = {NW}); "
        f"{'monotone' if monotone else 'not monotone'}, 5-95 % over {width:.2f} h",
        bool(np.all(clear == 1.0)) and np.allclose(deep, NW, atol=0.02 * (1 - NW)) and monotone and 1 < width < 3,
        "2 % of 1 - Nw; 1 .. 3 h",
        tank.scene.numerics.dp,
    )
    assert np.all(np.diff(nw[start : end + 1]) < 0.0)  # monotone through the transition
    assert 1.0 * h < x[end] - x[start] < 3.0 * h  # about 2h thick


def test_interpolated_fill_matches_the_direct_sum_over_porous_particles(tank):
    region, h = tank.layout.porous, float(tank.params.h)
    rng = np.random.default_rng(1)
    pts = np.stack([rng.uniform(0.1, 0.5, 2000), rng.uniform(-0.02, 0.45, 2000)], axis=1)
    interpolated = np.asarray(po.fill_at(tank.particles.medium, jnp.asarray(pts)))
    # rho_p: the sum at a porous particle deep inside the block.
    deep = region.particles[[np.argmin(np.sum((region.particles - [0.3, 0.15]) ** 2, axis=1))]]
    exact = po.kernel_sums(pts, region.particles, h) / po.kernel_sums(deep, region.particles, h)[0]
    # Bilinear on a dp/4 grid of a field that varies over 2h = 3.4 dp and ripples
    # on the porous lattice (1.43 dp): measured 4.6e-3 at worst, 2.4e-3 in porosity.
    assert np.max(np.abs(interpolated - exact)) < 5e-3
    assert np.sqrt(np.mean((interpolated - exact) ** 2)) < 1e-3


def test_boundary_particles_count_as_clear(tank):
    nw = np.asarray(
        po.local_medium(tank.particles.medium, tank.state.position, tank.params, None, tank.particles.fluid).porosity
    )
    assert np.all(nw[tank.layout.kind != Kind.FLUID] == 1.0)


def _terminal(kp, nw=NW, g=G):
    """Positive root of beta u^2 + alpha u - g = 0 by numpy.roots (independent of the package)."""
    alpha, beta = NU / (kp * nw), FORCHHEIMER / (math.sqrt(kp) * nw**2)
    return max(np.roots([beta, alpha, -g]).real)


@pytest.mark.parametrize("kp", [1.21e-10, 1.0e-10, 3.02e-7, 1.21e-4])
def test_implicit_drag_is_stable_and_converges_to_the_terminal_velocity(kp, validation):
    dt = 2.5e-4  # the study's time step: alpha dt = 5e3 at Kp = 1e-10, far past explicit stability (2)
    nw = jnp.full(1, NW, jnp.float64)
    alpha, beta = ergun_coefficients(nw, NW, kp, NU, "local")
    u = jnp.zeros((1, 2))
    speeds = []
    for _ in range(4000):
        v = u + dt * jnp.array([[G, 0.0]])
        u = implicit_drag(v, dt, alpha, beta)
        assert float(jnp.linalg.norm(u)) <= float(jnp.linalg.norm(v)) + 1e-15  # it only ever slows down
        speeds.append(float(u[0, 0]))
    gap = abs(speeds[-1] / _terminal(kp) - 1)
    validation(
        f"porous-drag-{kp:.2e}",
        "point-implicit Ergun drag from rest, dt = 2.5e-4 s",
        f"Kp = {kp:.2e} m^2",
        "root of g = alpha u + beta u^2 (numpy.roots)",
        f"monotone from rest, never speeds up, ends {gap:.0e} from the root",
        bool(np.all(np.diff(speeds) >= -1e-15)) and gap < 1e-9,
        "1e-9",
    )
    assert np.all(np.diff(speeds) >= -1e-15)  # no overshoot from rest
    assert speeds[-1] == pytest.approx(_terminal(kp), rel=1e-9)


def test_drag_acts_only_in_the_medium_and_the_indicator_fades_it():
    nw = jnp.array([1.0, 0.9, NW])
    a_loc, _ = ergun_coefficients(nw, NW, 1e-6, NU, "local")
    a_ind, b_ind = ergun_coefficients(nw, NW, 1e-6, NU, "indicator")
    assert float(a_loc[0]) == 0.0 and float(a_ind[0]) == 0.0 and float(b_ind[0]) == 0.0
    assert float(a_loc[1]) == pytest.approx(NU / (1e-6 * 0.9))
    assert float(a_ind[1]) == pytest.approx(NU / (1e-6 * 0.9) * 0.1 / 0.51)
    assert float(a_ind[2]) == pytest.approx(float(a_loc[2]))


def test_drag_is_differentiable_in_log_permeability():
    def speed(log_kp):
        nw = jnp.full(1, NW)
        alpha, beta = ergun_coefficients(nw, NW, jnp.exp(log_kp), NU, "local")
        return implicit_drag(jnp.array([[1.0, 0.0]]), 2.5e-4, alpha, beta)[0, 0]

    x = math.log(3.02e-7)
    grad = float(jax.grad(speed)(x))
    fd = (float(speed(x + 1e-6)) - float(speed(x - 1e-6))) / 2e-6
    assert grad == pytest.approx(fd, rel=1e-6)


def _initial_ratio(sim, width="step"):
    """``(ratio, pairs)`` at t = 0: the porosity-aware free-surface ratio of every particle (section 6).

    ``width``: ``step`` the ratio the step compares with theta, ``scene`` the sum at the scene's h alone.
    """
    r, p = sim.state.position, sim.params
    idx, _, _ = neighbours.update(r, sim.config.neighbours)
    loc = po.local_medium(sim.particles.medium, r, p, None, sim.particles.fluid)
    pairs = pair_geometry(r, idx, p.h, None)
    volume = p.mass / loc.density
    fill = porous_surface_ratio(pairs, volume, loc.lattice_sum)
    if width == "scene":
        return np.asarray(fill), pairs
    ratio = porous_free_surface_ratio(fill, pairs, volume, p.h, p.porosity, loc.porosity, p.surface_lattice_sum)
    return np.asarray(ratio), pairs


def _half_lattice_ratio(h_over_spacing, row):
    """The ratio of a particle in row ``row`` (0 = top) of a flat free surface on the hexagonal lattice.

    Brute force over a half-plane of a lattice of unit area per particle (rows ``az = ax sqrt(3) / 2``
    apart, alternate rows shifted by ``ax / 2``): ``sum_j W_ij`` over the rows at and below the top one,
    over the same sum on the full lattice. W is Wendland C2 written out here from PHYSICS.md section 2
    (its normalisation cancels in the ratio), not the solver's kernel.
    """
    ax = math.sqrt(2.0 / math.sqrt(3.0))
    az = ax * math.sqrt(3.0) / 2.0
    i, j = np.meshgrid(np.arange(-12, 13), np.arange(-12, 13))
    pts = np.stack([(i + 0.5 * (j % 2)) * ax, j * az], axis=-1).reshape(-1, 2)
    centre = np.array([0.5 * (row % 2) * ax, -row * az])
    q = np.sqrt(np.sum((pts - centre) ** 2, axis=1)) / h_over_spacing
    w = np.where(q < 2.0, (1.0 - q / 2.0) ** 4 * (2.0 * q + 1.0), 0.0)
    return w[pts[:, 1] <= 1e-9].sum() / w.sum()


def test_only_the_top_row_of_clear_water_is_on_the_surface_in_a_porous_scene(tank):
    """In clear water a porous scene's h is 1.2 dp / sqrt(Nw) = 1.71 dp: the second row misses 5.4 % of its support.

    By the half-lattice sums (independent of the solver), at h = 1.71 dp the second row of a flat
    surface reads 0.946 at the scene's h, below every theta of section 6's range [0.95, 1), and
    0.996 at h = 1.2 dp, the width the step's test uses at each particle's own lattice
    (:func:`~isph_jax.physics.free_surface.porous_free_surface_ratio`); the top row reads 0.70 / 0.79.
    In the tank, away from the walls and the block: every top-row particle flagged, no second-row one.
    """
    assert _half_lattice_ratio(1.2 / math.sqrt(NW), 1) < 0.95 < 0.99 < _half_lattice_ratio(1.2, 1)
    assert _half_lattice_ratio(1.2, 0) < 0.8
    theta = tank.scene.numerics.theta
    ratio, _ = _initial_ratio(tank)
    scene_ratio, _ = _initial_ratio(tank, "scene")
    R = np.asarray(tank.state.position)
    fluid = tank.layout.kind == Kind.FLUID
    h = float(tank.params.h)
    clear = fluid & (
        ((R[:, 0] > 2 * h) & (R[:, 0] < 0.2 - 2 * h)) | ((R[:, 0] > 0.4 + 2 * h) & (R[:, 0] < 0.6 - 2 * h))
    )
    rows = np.unique(np.round(R[clear, 1], 6))[::-1]
    top, second = clear & np.isclose(R[:, 1], rows[0]), clear & np.isclose(R[:, 1], rows[1])
    assert top.sum() >= 10 and second.sum() >= 10
    assert np.all(ratio[top] < theta) and np.all(ratio[second] >= theta)
    assert np.all(scene_ratio[second] < theta)  # what the scene's h alone would flag
    np.testing.assert_allclose(scene_ratio[second], _half_lattice_ratio(1.2 / math.sqrt(NW), 1), atol=2e-3)


def test_free_surface_of_a_saturated_block(tank, validation):
    """Section 6: no particle inside the wet block is flagged; its top surface is; the classical test flags all."""
    sim = tank
    r, p = sim.state.position, sim.params
    ratio, pairs = _initial_ratio(sim)
    R = np.asarray(r)
    h, h0, theta = float(p.h), sim.scene.geometry.water_depth, sim.scene.numerics.theta
    fluid = sim.layout.kind == Kind.FLUID
    block = fluid & (R[:, 0] > 0.2 + 2 * h) & (R[:, 0] < 0.4 - 2 * h)
    interior = block & (R[:, 1] < h0 - 2 * h)
    top = block & (R[:, 1] > R[block, 1].max() - 0.5 * sim.layout.porous.spacing)
    assert interior.sum() > 50 and top.sum() >= 5
    classical = float(p.mass) * np.asarray(jnp.sum(pairs.w, axis=1)) / (float(p.density) * float(p.lattice_sum))
    validation(
        "porous-free-surface",
        "free surface of a saturated porous block",
        "",
        "section 6: interior not flagged, top flagged",
        f"{int(np.sum(ratio[interior] < theta))} of {int(interior.sum())} interior particles flagged, "
        f"{int(np.sum(ratio[top] < theta))} of {int(top.sum())} top ones; the classical sum m W / rho_w would flag "
        f"{int(np.sum(classical[interior] < theta))} interior ones",
        bool(np.all(ratio[interior] >= theta) and np.all(ratio[top] < theta)),
        "none / all",
        sim.scene.numerics.dp,
    )
    assert np.all(ratio[interior] >= theta)
    assert np.all(ratio[top] < theta)
    assert np.all(classical[interior] < theta)  # sum m W / rho_w reads about Nw there


def test_no_particle_below_the_water_line_is_flagged_beside_the_block(tank, validation):
    """Section 6 across the whole tank: at t = 0 nothing deeper than 2h is on the free surface, near the faces too.

    Where clear water meets the medium the two lattices leave gaps, which
    ``physics.porosity.interface_gaps`` fills before the relaxation. Measured
    at dp = 0.01 m: 0 of 1301 flagged, ratio 0.973 .. 1.057 (the larger of the two widths'
    ratios, see ``porous_free_surface_ratio``). Without the
    filling 195 of 1283 were flagged (ratio down to 0.90 within about 3h of
    either face), and the run's first steps squeezed that band, with pressures
    up to 40 rho g h0 off hydrostatic (means over 0.04 m bins) in the first 0.5 ms.
    """
    sim = tank
    r, p = sim.state.position, sim.params
    ratio, _ = _initial_ratio(sim)
    h, h0, theta = float(p.h), sim.scene.geometry.water_depth, sim.scene.numerics.theta
    fluid = sim.layout.kind == Kind.FLUID
    interior = fluid & (np.asarray(r)[:, 1] < h0 - 2 * h)
    flagged = interior & (ratio < theta)
    validation(
        "porous-free-surface-faces",
        "free surface beside a porous block's faces, t = 0",
        "",
        "section 6: no particle deeper than 2h flagged",
        f"{int(flagged.sum())} of {int(interior.sum())} flagged; ratio {ratio[interior].min():.3f} .. "
        f"{ratio[interior].max():.3f}",
        not flagged.any(),
        "none",
        sim.scene.numerics.dp,
    )
    assert not flagged.any()


@pytest.mark.parametrize("kp", KP_STUDY)
def test_porous_channel_reaches_the_terminal_velocity(kp, validation):
    """Section 10: periodic flow driven by g = 9.81 m/s^2 through Nw = 0.49, mean intrinsic velocity within 2 %."""
    scene = isph.load_scene("porous-channel", {"permeability": kp, "t_end": 0.1, "output_interval": 0.05})
    result = isph.run(scene)
    assert result.summary["status"] == "ok"
    assert result.summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    frame = result.frames[-1]
    fluid = frame.kind == Kind.FLUID
    z = frame.position[fluid, 1]
    height = scene.geometry.channel_height
    # The middle half: the walls (no slip, and a porosity between Nw and 1 within about h of
    # them, see scene.build.porous_container) slow the water next to them.
    middle = (z > 0.25 * height) & (z < 0.75 * height)
    u = frame.velocity[fluid][middle, 0]
    ratio = u.mean() / _terminal(kp)
    validation(
        f"porous-channel-{kp:.2e}",
        "porous channel, Nw = 0.49",
        f"Kp = {kp:.2e} m^2",
        "terminal intrinsic velocity (section 10)",
        f"mean velocity in the middle half {ratio:.4f} of the root at 0.1 s",
        abs(ratio - 1) < 0.02,
        "2 %",
        scene.numerics.dp,
    )
    assert u.mean() == pytest.approx(_terminal(kp), rel=0.02)


@pytest.fixture(scope="module")
def porous_still_water():
    scene = isph.load_scene("porous-still-water")
    return scene, isph.run(scene)


def test_frames_carry_the_porosity_field(porous_still_water):
    """Output frames of a porous scene hold Nw_i: Nw deep in the block, 1 beyond 2h from it and for the boundary."""
    scene, result = porous_still_water
    frame = result.frames[0]
    g, h, nw = scene.geometry, isph.scene.smoothing_length(scene), scene.porous.porosity
    x0, x1 = g.block_start, g.block_start + g.block_width
    fluid = frame.kind == Kind.FLUID
    x, z = frame.position[:, 0], frame.position[:, 1]
    deep = fluid & (x > x0 + 2 * h) & (x < x1 - 2 * h) & (z > 2 * h) & (z < g.water_depth - 2 * h)
    clear = fluid & ((x < x0 - 2 * h) | (x > x1 + 2 * h))
    assert deep.sum() > 50 and clear.sum() > 50
    # The fill ripples down to 0.98 between lattice sites, and its grid interpolation is good to 5e-3
    # (test_interpolated_fill_matches_the_direct_sum_over_porous_particles): Nw_i within 2.5 % of (1 - Nw).
    np.testing.assert_allclose(frame.porosity[deep], nw, rtol=0, atol=0.025 * (1.0 - nw))
    np.testing.assert_array_equal(frame.porosity[clear], 1.0)
    np.testing.assert_array_equal(frame.porosity[~fluid], 1.0)


def _rms_inside_outside(frame, h0, x0, x1):
    fluid = frame.kind == Kind.FLUID
    x, z = frame.position[fluid, 0], frame.position[fluid, 1]
    err = (frame.pressure[fluid] - 1000.0 * G * (h0 - z)) / (1000.0 * G * h0)
    deep = z < h0 - 0.05  # below the surface rows, whose Dirichlet P = 0 sits half a row low
    inside = (x > x0) & (x < x1)
    return np.sqrt(np.mean(err[inside & deep] ** 2)), np.sqrt(np.mean(err[~inside & deep] ** 2))


def test_porous_still_water_runs_clean(porous_still_water):
    scene, result = porous_still_water
    assert result.summary["status"] == "ok"
    assert result.summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="the pressure sits below hydrostatic by a nearly uniform offset: measured after 1 s at dp = 0.01 m, "
    "pressure RMS 1.6 % of rho g h0 inside the block and 2.3 % outside, RMS speed 0.019 m/s (2026-12-21, with the "
    "cut-support correction of the PPE; 2.2 / 3.0 % and 0.022 m/s before it, with the "
    "free-surface test at each particle's own lattice and theta = 0.97; 2.3 / 3.0 % and 0.023 m/s before, with "
    "theta = 0.9, the fastest water, 0.07 - 0.13 m/s, in the top rows beside the block's faces), fluctuating by "
    "about 1 % from one 0.05 s frame to the next (2.1 / 2.7 % at 1 s in a run with frames every 0.05 s). The Dirichlet P = 0 at the surface particles' "
    "centres, half a row below the water line, accounts for 1.4 % (clear) to 2.1 % (medium) of it",
)
def test_porous_still_water_stays_hydrostatic_inside_and_outside_the_block(porous_still_water, validation):
    """Section 10: P = rho_w g (h0 - z) within 2 % RMS inside and outside the block after 1 s."""
    scene, result = porous_still_water
    g = scene.geometry
    last = result.frames[-1]
    rms_in, rms_out = _rms_inside_outside(last, g.water_depth, g.block_start, g.block_start + g.block_width)
    fluid = last.kind == Kind.FLUID
    speed = np.sqrt(np.mean(np.sum(last.velocity[fluid] ** 2, axis=1)))
    validation(
        "porous-still-water-pressure",
        f"porous still water (block through the surface, Kp = {permeability_of(scene):.3g}), 1 s",
        "",
        "rho g (h0 - z) within 2 % RMS",
        f"RMS {rms_in:.1%} inside, {rms_out:.1%} outside, RMS speed {speed:.3f} m/s "
        f"(drag weight {scene.porous.drag_weight})",
        rms_in < 0.02 and rms_out < 0.02,
        "2 %",
        scene.numerics.dp,
    )
    assert rms_in < 0.02 and rms_out < 0.02


def _gauge_levels_at_rest_and_late(scene, result):
    """Water line [m] read by gauges (porosity-aware fill) at x = 0.08 m (clear water left), 0.3 m (the
    block's middle) and 0.52 m (clear water right): at t = 0, and the mean over the frames from 0.5 s."""
    from isph_jax.kernels import lattice_kernel_sum
    from isph_jax.runup import gauge_elevations
    from isph_jax.simulate import host_medium

    sim = prepare(scene)
    medium = host_medium(scene, sim.particles.medium)
    dp, h = scene.numerics.dp, float(sim.params.h)
    lsum = lattice_kernel_sum(dp / h, scene.numerics.lattice)
    xs = [0.08, 0.3, 0.52]

    def levels(frame):
        fluid = frame.kind == Kind.FLUID
        return gauge_elevations(frame.position, xs, lambda _: 0.0, dp, h, lsum, 0.0, 1.0, fluid, medium)

    late = np.mean([levels(f) for f in result.frames if f.time >= 0.5 - 1e-9], axis=0)
    return levels(result.frames[0]), late


def _assert_level_kept(scene, first, late):
    """The gauges read the level at rest at t = 0 (within dp / 10), and their mean from 0.5 s is within dp / 4 of it."""
    dp = scene.numerics.dp
    assert np.allclose(first, scene.geometry.water_depth, atol=0.1 * dp)
    assert np.allclose(late, first, atol=0.25 * dp), (first, late)


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="measured 2026-12-21 with the cut-support correction of the PPE: the mean gauge level over 0.5 - 1 s "
    "moved by -2.54 / +0.31 / -2.11 mm at x = 0.08 / 0.3 / 0.52 m, just beyond dp / 4 = 2.5 mm at the left gauge "
    "(-1.94 / +0.53 / -1.46 mm before it, while the pressure was 2.2 / 3.0 % off hydrostatic, now 1.6 / 2.3 %)",
)
def test_porous_still_water_level_does_not_drift(porous_still_water):
    """The water line read by gauges (porosity-aware fill) inside and outside the block: its mean over 0.5 - 1 s is within dp / 4 of the start.

    The water breathes between the clear water and the block (out of the clear water by up to 4.5 mm at
    0.25 s, back, and again at 0.6 and 0.85 s; at dp = 0.01 m, x = 0.08, 0.3 (in the block), 0.52 m), by
    up to 5 - 7 mm at the clear-water gauges, so the level at one instant measures the phase of that
    breathing rather than a drift: at 1 s it read +0.4, +0.7, +3.8 mm on 2026-12-21 (frames every
    0.1 s), +0.1, +0.4, +1.5 mm in a run with frames every 0.05 s (-1.2, +0.6, +1.7 mm on the build
    before, which breathed as much). The mean over the frames from 0.5 s, about one period of it,
    is the drift: -2.5, +0.3, -2.1 mm with this fixture's frames every 0.1 s since the cut-support correction
    of the PPE (see the xfail), -1.9, +0.5, -1.5 mm before it (-2.2, +0.5, -2.0 mm with
    frames every 0.05 s; -1.5, +0.6, -1.6 mm on the build before).
    Before the gaps beside the block's faces were filled (``physics.porosity.interface_gaps``) the level
    at 1 s had fallen by -4.6, -2.7, -2.3 mm.
    """
    scene, result = porous_still_water
    _assert_level_kept(scene, *_gauge_levels_at_rest_and_late(scene, result))


@pytest.mark.parametrize(
    ("source", "overrides", "expected"),
    [
        (
            "steep-porous-beach",
            {"permeability": 1e-13},
            "porous.permeability = 1e-13 is outside in [1e-12, 0.01] [m^2]",
        ),
        (
            "porous-dam-break",
            {"permeability": 1e-6},
            "porous.permeability = 1e-06 and porous.grain_diameter = 0.0159: give exactly one of them (the other 0)",
        ),
        (
            "porous-channel",
            {"permeability": 0.0, "grain_diameter": 2.0},
            # 2^2 0.49^3 / (150 0.51^2) = 0.470596 / 39.015 = 0.0120619
            "porous.grain_diameter = 2.0 gives Kp = 0.0120619 m^2 (Kozeny-Carman) and is outside in [1e-12, 0.01]",
        ),
        ("porous-still-water", {"porosity": 1.0}, "porous.porosity = 1.0: "),
        (
            "porous-still-water",
            {"block_start": 0.5},
            "geometry.block_start + geometry.block_width = 0.7 m is beyond geometry.tank_length = 0.6",
        ),
        ("still-water", {"porosity": 0.4}, "unknown key 'porosity'"),
    ],
)
def test_porous_scene_errors_name_field_value_and_range(source, overrides, expected):
    with pytest.raises(isph.SceneError) as err:
        isph.load_scene(source, overrides)
    assert expected in str(err.value)


def test_porous_layers_and_beaches_are_built_as_the_study_describes():
    layouts = {}
    for name, lb in (("steep-porous-layer", 0.30), ("steep-porous-layer", 1.00), ("steep-porous-beach", None)):
        over = {"dp": 0.02} | ({"layer_offset": lb} if lb else {})
        scene = isph.load_scene(name, over)
        layout = layouts[lb] = isph.scene.build.build_layout(scene)
        (poly,) = layout.porous.polygons
        # The top of the medium is the 1:2.08 beach face from the toe at x = 2.07 m.
        assert poly[0].tolist() == [2.07, 0.0]
        assert poly[1][1] == pytest.approx((poly[1][0] - 2.07) / 2.08)
        if lb is not None and 2.07 + lb < poly[1][0]:
            # A parallelogram: the solid slope's toe Lb behind, thickness Lb sin(phi) normal to the slope.
            assert poly[3].tolist() == [pytest.approx(2.07 + lb), 0.0]
            phi = math.atan(1 / 2.08)
            normal = np.array([-math.sin(phi), math.cos(phi)])
            assert (poly[0] - poly[3]) @ normal == pytest.approx(lb * math.sin(phi))
        else:
            assert len(poly) == 3  # the whole beach triangle
        fluid = layout.kind == Kind.FLUID
        inside = isph.scene.build.inside_polygon(layout.position, poly) & fluid
        # The water in the medium sits on the dp / sqrt(Nw) lattice: half the particles per area.
        assert inside.sum() > 0 and np.all(layout.position[inside, 1] < scene.geometry.still_depth)
    # The 1.00 m layer's solid toe (3.07 m) lies beyond the flume's end (3.0 m): the layer is the
    # whole triangle, and the scene is the permeable beach particle for particle (so the sweep runs
    # the beach only once for both).
    for field in ("position", "kind", "pressure", "mirror"):
        np.testing.assert_array_equal(getattr(layouts[1.00], field), getattr(layouts[None], field), err_msg=field)


def test_interior_drag_is_zero_outside_the_face_full_inside_and_continuous_across(tank):
    """drag_weight = interior: the Ergun drag acts only on particles whose centre is in the medium.

    On a line through the block's left face (x = 0.2 m) at mid-depth, dp/40 apart.
    The fill of the porous particles is 0.33 on the face (the first porous column
    sits 0.73 dp inside it) and 1/2 at 0.4 dp inside, so every centre outside the
    face has s < 1/2 and no drag, exactly, where the indicator weighting still
    applies 3-33 % of it within a dp. From 2h inside, the fill ripples between
    0.98 and 1 between lattice sites: the smoothstep weight is 0.995 - 1 there (asserted >= 0.99).
    """
    from isph_jax.physics.resistance import interior_weight

    kp, h, dp = 3.02e-7, float(tank.params.h), float(tank.params.dp)
    x = np.arange(0.2 - 3.0 * h, 0.2 + 4.0 * h, dp / 40.0)
    nw = jnp.asarray(_porosity_at(tank, np.stack([x, np.full_like(x, 0.15)], axis=1)))
    a_int, b_int = (np.asarray(c) for c in ergun_coefficients(nw, NW, kp, NU, "interior"))
    a_ind, _ = (np.asarray(c) for c in ergun_coefficients(nw, NW, kp, NU, "indicator"))
    a_loc, b_loc = (np.asarray(c) for c in ergun_coefficients(nw, NW, kp, NU, "local"))
    outside, deep = x <= 0.2, x >= 0.2 + 2.0 * h
    assert np.all(a_int[outside] == 0.0) and np.all(b_int[outside] == 0.0)
    assert a_ind[np.argmin(np.abs(x - (0.2 - 0.5 * dp)))] > 0.05 * NU / kp  # what the indicator does there
    assert np.all(a_int[deep] >= 0.99 * a_loc[deep]) and np.all(b_int[deep] >= 0.99 * b_loc[deep])
    # Grows monotonically into the medium, up to h inside (fill 0.93; beyond, the lattice ripple).
    assert np.all(np.diff(a_int[x <= 0.2 + h]) >= 0.0)
    # No jump at the face: the weight is C1 in s (w' = 6 t (1 - t) / (1 - 1/2) <= 3) and s
    # changes by at most 0.43 / dp (the fill's steepest slope, on the grid), so the drag changes
    # by at most 3 * 0.43 / 40 = 3.2 % of its full value per step; "local" jumps by all of it.
    full = NU / (kp * NW)
    assert np.max(np.abs(np.diff(a_int))) < 0.035 * full
    assert np.max(np.abs(np.diff(a_loc))) > 0.9 * NU / kp  # from 0 to nu / Kp where the support first touches
    s = jnp.linspace(0.0, 1.0, 101)
    w = np.asarray(interior_weight(s))
    slope = np.asarray(jax.vmap(jax.grad(interior_weight))(s))
    assert np.all(w[s <= 0.5] == 0.0) and w[-1] == 1.0 and np.all(np.diff(w) >= 0.0)
    assert abs(slope[50]) < 1e-12 and abs(slope[-1]) < 1e-12  # C1 at both ends of the ramp


def test_pore_water_divergence_is_zero_for_a_uniform_darcy_flux_across_the_face(tank):
    """The PPE's divergence is that of the Darcy flux Nw u (pore-water continuity).

    Water crossing the block's face with a uniform Darcy flux q has the intrinsic
    velocity u = q / Nw_i, twice as fast inside (Nw = 0.49) as outside: it is
    incompressible, and the discrete div(Nw u) / Nw vanishes exactly for it (each
    pair's flux difference is zero). The divergence of u itself, what a projection
    without the Nw weighting drives to zero, is of order q / h through the 2h layer.
    """
    from isph_jax.pairs import gather
    from isph_jax.pressure import pore_water_divergence

    sim = tank
    r, fluid = sim.state.position, sim.particles.fluid
    idx, overflow, _ = neighbours.update(r, sim.config.neighbours)
    assert not bool(overflow)
    pairs = pair_geometry(r, idx, sim.params.h, None)
    local = po.local_medium(sim.particles.medium, r, sim.params, None, fluid)
    q = 0.1  # Darcy flux [m/s], horizontal
    u = jnp.where(fluid[:, None], jnp.stack([q / local.porosity, jnp.zeros_like(local.porosity)], axis=1), 0.0)
    volume = sim.params.mass / local.density
    pore = np.asarray(pore_water_divergence(pairs, u, volume, local.porosity))
    u_ij = u[:, None, :] - gather(u, idx)
    intrinsic = np.asarray(-jnp.sum(gather(volume, idx) * jnp.sum(u_ij * pairs.grad_w, axis=-1), axis=1))
    # Rows whose support holds fluid only (walls have u = 0) and reaches across the face layer.
    only_fluid = np.asarray(jnp.all(gather(fluid, idx) | (idx == len(fluid)), axis=1)) & np.asarray(fluid)
    nw = np.asarray(local.porosity)
    crossing = only_fluid & (nw < 0.98) & (nw > NW + 0.02)
    h = float(sim.params.h)
    assert crossing.sum() > 20
    assert np.max(np.abs(pore[crossing])) < 1e-12 * q / h
    # 1/Nw rises from 1 to 2.04 over the 5-95 % width of 1.8 h, a mean slope of 0.58 q / h
    # (measured RMS over these rows 0.40 q / h).
    assert np.sqrt(np.mean(intrinsic[crossing] ** 2)) > 0.2 * q / h


def test_gaps_are_filled_below_the_water_and_not_before_a_free_face():
    """The porous dam break's reservoir face stands 0.019 m before the dam: that is air, not a gap to fill.

    (Before the enclosure test, 19 particles went into it, a column at x = 0.285 m.)
    """
    from isph_jax.scene.build import build_layout
    from isph_jax.simulate import medium_of, params_from_scene

    scene = isph.load_scene("porous-dam-break")
    layout = build_layout(scene)
    medium = medium_of(scene, layout)
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), params_from_scene(scene))
    g, spacing = scene.geometry, max(scene.numerics.dp, layout.porous.spacing)
    gaps = po.interface_gaps(layout.position, layout.kind == Kind.FLUID, layout.relax[0], medium, params, spacing)
    between = (gaps[:, 0] > g.column_width) & (gaps[:, 0] < g.block_start) & (gaps[:, 1] > g.downstream_depth)
    assert not between.any()
    assert np.all(gaps[:, 1] < np.where(gaps[:, 0] < g.column_width, g.column_height, g.downstream_depth))
    # Inserted after the fluid: every dummy still mirrors a wall particle, and the boundary is unchanged.
    grown = layout.with_fluid(gaps, np.zeros(len(gaps)))
    assert grown.n_fluid == layout.n_fluid + len(gaps) and grown.n_boundary == layout.n_boundary
    dummy = grown.kind == Kind.DUMMY
    assert np.all(grown.kind[grown.mirror[dummy]] == Kind.WALL)
    np.testing.assert_array_equal(grown.position[grown.kind != Kind.FLUID], layout.position[layout.kind != Kind.FLUID])


@pytest.fixture(scope="module")
def porous_still_water_fine():
    """The porous still-water tank at dp = 0.005 m (about 8 minutes on two cores, 18 on one), frames every 0.05 s."""
    scene = isph.load_scene("porous-still-water", dp=0.005, output_interval=0.05)
    return scene, isph.run(scene)


@pytest.mark.slow
def test_porous_still_water_is_hydrostatic_at_half_the_spacing(porous_still_water_fine, validation):
    """Section 10 at dp = 0.005 m: within 2 % RMS inside and outside the block after 1 s.

    The error at dp = 0.01 m (the strict xfail above) is mostly the Dirichlet P = 0 at the surface
    particles' centres, half a row below the water line: an offset of first order in dp, so halving dp
    should about halve it.
    """
    scene, result = porous_still_water_fine
    assert result.summary["status"] == "ok"
    assert result.summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    g = scene.geometry
    rms_in, rms_out = _rms_inside_outside(
        result.frames[-1], g.water_depth, g.block_start, g.block_start + g.block_width
    )
    validation(
        "porous-still-water-pressure-fine",
        f"porous still water at half the spacing (block through the surface, Kp = {permeability_of(scene):.3g}), 1 s",
        "",
        "rho g (h0 - z) within 2 % RMS",
        f"RMS {rms_in:.1%} inside, {rms_out:.1%} outside (drag weight {scene.porous.drag_weight})",
        rms_in < 0.02 and rms_out < 0.02,
        "2 %",
        scene.numerics.dp,
    )
    assert rms_in < 0.02 and rms_out < 0.02


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="measured 2026-12-21 (with the cut-support correction of the PPE; -0.94 / +1.74 / -0.73 mm before it): "
    "the mean gauge level from 0.5 s moved by -1.20 / +1.74 / -0.92 mm at x = 0.08 / "
    "0.3 (the block) / 0.52 m, against dp / 4 = 1.25 mm: water runs from the clear water into the block (at dp = "
    "0.01 m the block's top row rises by 3.6 mm within 0.25 s as built, starting 1.8 mm below the clear water's top "
    "row, and still by 2.0 mm in a trial with the two top rows level)",
)
def test_porous_still_water_level_does_not_drift_at_half_the_spacing(porous_still_water_fine, validation):
    """The level check of the test at dp = 0.01 m at half the spacing: mean gauge level from 0.5 s within dp / 4."""
    scene, result = porous_still_water_fine
    dp = scene.numerics.dp
    first, late = _gauge_levels_at_rest_and_late(scene, result)
    drift = late - first
    validation(
        "porous-still-water-level-fine",
        "porous still water at half the spacing, mean gauge level over 0.5 - 1 s",
        "",
        "the level at rest, within dp / 4",
        "moved " + " / ".join(f"{1e3 * d:+.2f}" for d in drift) + " mm at x = 0.08 / 0.3 / 0.52 m",
        bool(np.all(np.abs(drift) < 0.25 * dp)),
        "dp / 4",
        dp,
    )
    _assert_level_kept(scene, first, late)
