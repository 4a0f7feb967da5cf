"""Whole-run validations of the core engine against independent references.

Checks that do not pass yet (the dam-break front within 5 %, an acceptance check of the issue;
the standing wave's bed row and the solitary wave's celerity) are marked ``xfail(strict=True)``:
each asserts the tolerance the project aims for,
so the day it passes the marker must go (strict makes an unexpected pass a failure). The markers say
``raises=AssertionError``: a crash or a missing data file fails the test instead of passing for the
expected failure.
What is known about each is in its reason string and in the README.
"""

import dataclasses

import numpy as np
import pytest

import isph_jax as isph
from isph_jax import Kind, simulate, sloshing
from isph_jax.runup import crest_of

from .helpers import load_reference

RHO, G = 1000.0, 9.81
REFERENCE_NAMES = {
    "koshizuka_oka_1996.txt": "Koshizuka & Oka 1996",
    "martin_moyce_1952_a2p25in.txt": "Martin & Moyce 1952, a = 2.25 in",
    "martin_moyce_1952_a1p125in.txt": "Martin & Moyce 1952, a = 1.125 in",
}


def _hydrostatic_rms(frame, h0):
    fluid = frame.kind == Kind.FLUID
    z = frame.position[fluid, 1]
    ref = RHO * G * (h0 - z)
    return np.sqrt(np.mean((frame.pressure[fluid] - ref) ** 2)) / (RHO * G * h0)


@pytest.fixture(scope="module")
def still_water():
    # 0.4 m deep, 0.2 m wide tank at dp = 0.01 m (817 fluid particles), 1 s = 4000 steps.
    scene = isph.load_scene("still-water", dp=0.01, tank_length=0.2, t_end=1.0, output_interval=0.1)
    return scene, isph.run(scene)


def test_still_water_stays_hydrostatic_for_one_second(still_water, validation):
    scene, result = still_water
    assert result.summary["status"] == "ok"
    assert result.summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    h0 = scene.geometry.water_depth
    # Tolerance 2 % RMS of rho g h0 (the acceptance criterion), at any frame
    # over the second. The Dirichlet condition P = 0 sits at the centres of the
    # surface particles, half a row (0.0047 m at dp = 0.01 m) below the water
    # line, a first-order error of 0.0047 / 0.4 = 1.2 % at every particle; the
    # rest is particle-scale noise. At dp = 0.02 m the half row alone is 2.3 %.
    rms = [_hydrostatic_rms(frame, h0) for frame in result.frames]
    validation(
        "core-still-water-pressure",
        "still water, 0.4 m deep, t = 0 .. 1 s",
        "",
        "rho g (h0 - z)",
        f"{rms[-1]:.1%} RMS at 1 s (largest {max(rms):.1%}); P = 0 at the surface particles' centres, half a row "
        "below the water line, alone accounts for 1.2 %",
        max(rms) < 0.02,
        "2 %",
        scene.numerics.dp,
    )
    assert max(rms) < 0.02


def test_still_water_particles_stay_put(still_water, validation):
    scene, result = still_water
    first, last = result.frames[0], result.frames[-1]
    fluid = last.kind == Kind.FLUID
    h0 = scene.geometry.water_depth
    speed = np.linalg.norm(last.velocity[fluid], axis=1)
    rms = np.sqrt(np.mean(speed**2))
    moved = np.abs(last.position[fluid] - first.position[fluid]).max() / scene.numerics.dp
    validation(
        "core-still-water-rest",
        "still water at rest after 1 s",
        "",
        "RMS speed < 0.2 % sqrt(g h0); no particle moves a spacing",
        f"RMS speed {rms:.2g} m/s ({rms / np.sqrt(G * h0):.2%}); max speed {speed.max():.2g} m/s; largest "
        f"displacement {moved:.2f} dp",
        rms < 0.002 * np.sqrt(G * h0) and moved < 1,
        "0.2 %, 1 dp",
        scene.numerics.dp,
    )
    # "At rest": RMS speed below 0.2 % of the long-wave speed sqrt(g h0) = 1.98 m/s,
    # i.e. under 2 % of the particle speeds of the solitary waves this solver is for
    # (0.1 .. 0.3 sqrt(g h0)). Measured 1.4e-3 m/s = 0.07 %.
    assert np.sqrt(np.mean(speed**2)) < 0.002 * np.sqrt(G * h0)
    # No particle wanders by a whole spacing (measured 0.45 dp).
    assert np.abs(last.position[fluid] - first.position[fluid]).max() < scene.numerics.dp
    x = last.position[fluid, 0]
    length = result.summary["geometry_built"]["tank_length"]  # 0.2 m snapped to whole columns
    assert x.min() > 0.0 and x.max() < length  # nothing through the side walls


def test_still_water_max_speed(still_water, validation):
    """The acceptance criterion: after 1 s the largest fluid speed is below 0.5 % of sqrt(g h0) (0.0099 m/s).

    The fastest particles are where the free surface meets a side wall. Before the wall particles above
    the water line entered through the hydrostatic extension (``pressure.dry_walls``) they were PPE
    unknowns, held 50 - 75 Pa next to surface particles at P = 0, and pushed the corner particles off the
    wall: 0.020 m/s at 1 s.
    """
    scene, result = still_water
    _assert_largest_speed_below_limit(
        scene, result, validation, "core-still-water-max-speed", "still water, largest speed at 1 s"
    )


def _assert_largest_speed_below_limit(scene, result, validation, row, title):
    """The largest fluid speed of the last frame is below 0.5 % of sqrt(g h0) (recorded as ``row``)."""
    last = result.frames[-1]
    fluid = last.kind == Kind.FLUID
    h0 = scene.geometry.water_depth
    speed = np.linalg.norm(last.velocity[fluid], axis=1)
    limit = 0.005 * np.sqrt(G * h0)
    validation(
        row,
        title,
        "",
        "max speed < 0.5 % sqrt(g h0)",
        f"max speed {speed.max():.4f} m/s ({speed.max() / np.sqrt(G * h0):.2%} of sqrt(g h0))",
        speed.max() < limit,
        "0.5 %",
        scene.numerics.dp,
    )
    assert speed.max() < limit


@pytest.mark.parametrize(
    ("h_over_dp", "theta"),
    [(1.4, 0.97), (1.2 / np.sqrt(0.49), 0.9)],
    ids=["h=1.4dp", "h=1.714dp"],
)
def test_still_water_stays_still_with_a_wider_kernel(h_over_dp, theta, validation):
    """The max-speed criterion of still water at wider kernels: 1.4 dp (linear waves keep their period,
    see README) and 1.2 dp / sqrt(0.49) = 1.714 dp, the clear water of a porous scene at Nw = 0.49.

    Tank 0.2 m x 0.3 m deep, dp = 0.01 m (608 fluid particles), 1 s. At 1.714 dp the second row's
    summation-density ratio is 0.947 on the lattice, so theta = 0.9 keeps it off the free surface (the
    porous scenes' test at each particle's own lattice reads 0.996 there). Before the cut-support
    correction of the PPE source (``pressure.cut_support_correction``) the surface row rose steadily
    and the water below it moved in alternating rows until a standing wave took over: largest speed
    at 1 s 0.15 m/s at 1.714 dp (theta = 0.9); measured with it 0.0006 / 0.0024 m/s, limit 0.0086 m/s.
    """
    scene = isph.load_scene(
        "still-water",
        dp=0.01,
        tank_length=0.2,
        water_depth=0.3,
        t_end=1.0,
        output_interval=0.1,
        h_over_dp=h_over_dp,
        theta=theta,
    )
    result = isph.run(scene)
    assert result.summary["status"] == "ok"
    _assert_largest_speed_below_limit(
        scene,
        result,
        validation,
        f"core-still-water-wide-kernel-{h_over_dp:.3f}",
        f"still water at h = {h_over_dp:.3f} dp, largest speed at 1 s",
    )


def _ax(scene):
    from isph_jax.scene.build import fitted_spacing

    return fitted_spacing(scene.numerics.dp, scene.numerics.lattice, scene.geometry.column_height)[0]


def _front(frames, a, ax):
    # The leading particle stands for the quarter spacing ax/4 of water beyond it
    # (hexagonal rows end ax/4 and 3ax/4 short of the column face).
    T = np.array([fr.time for fr in frames]) * np.sqrt(2 * G / a)
    Z = np.array([(fr.position[fr.kind == Kind.FLUID, 0].max() + ax / 4) / a for fr in frames])
    return T, Z


@pytest.fixture(scope="module")
def dam_break():
    # a = 0.146 m column (Koshizuka & Oka), dp = a / 20: 800 fluid particles, T <= 3.
    scene = isph.load_scene("dam-break", t_end=0.27, output_interval=0.005)
    return scene, isph.run(scene)


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="known: the simulated surge front runs 10.8 / 13.7 / 11.7 % ahead of the measurements (Koshizuka & Oka, "
    "Martin & Moyce 2.25 / 1.125 in) at dp = a/20 (10.5 / 13.7 / 11.5 % with the spread test of the free surface), ahead of all three data sets, which differ among themselves by up "
    "to 10 %; further ahead at a/40 (11.4 / 14.5 / 12.8 %) and the same with h = 1.43 dp (10.9 / 13.6 / 11.5 %; "
    "2026-12-22): no resolution meets 5 %",
)
@pytest.mark.parametrize(
    "reference", ["koshizuka_oka_1996.txt", "martin_moyce_1952_a2p25in.txt", "martin_moyce_1952_a1p125in.txt"]
)
def test_dam_break_front_against_experiments(dam_break, reference, validation):
    scene, result = dam_break
    data = load_reference(f"dam_break/{reference}")
    data = data[(data[:, 0] > 0) & (data[:, 0] <= 3.0)]
    T, Z = _front(result.frames, result.summary["geometry_built"]["column_width"], _ax(scene))
    signed = (np.interp(data[:, 0], T, Z) - data[:, 1]) / data[:, 1]
    error = np.abs(signed)
    validation(
        f"core-dam-break-{reference.removesuffix('.txt')}",
        "dam break front, T <= 3",
        REFERENCE_NAMES[reference],
        "measured front",
        f"mean relative error {error.mean():.1%} (front {'ahead of' if signed.mean() > 0 else 'behind'} the data)",
        error.mean() < 0.05,
        "5 %",
        "a/20",
    )
    assert error.mean() < 0.05


def test_dam_break_runs_and_front_advances(dam_break):
    # Facts that hold independently of the front accuracy: the run completes with a
    # converged PPE, and the front moves monotonically away from the wall.
    scene, result = dam_break
    assert result.summary["status"] == "ok"
    assert result.summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    _, Z = _front(result.frames, result.summary["geometry_built"]["column_width"], _ax(scene))
    before_wall = Z < 0.95 * scene.geometry.tank_length / scene.geometry.column_width
    assert np.all(np.diff(Z[before_wall]) > 0)


def test_sheet_slides_over_a_flat_bed_without_losing_momentum(monkeypatch, validation):
    # A sheet of water 0.6 m long and 2.6 spacings thick (dp = 0.01 m, 156 particles) sliding at
    # U = 2.5 m/s over the flat bed of a 3 m tank, inviscid (nu = 0, SPS off). U > 2 sqrt(g h) =
    # 1.0 m/s, so the sheet leaves the tank's left wall at once and, until its front reaches the
    # right wall (after 0.7 s), nothing but the frictionless bed touches it: its horizontal
    # momentum is conserved exactly. The tolerance, 1 %, bounds the numerical friction of a
    # particle bed (thin water on a beach, the swash of a runup), which took 67 % of the momentum
    # when the wall rows counted the water sliding over them as compression.
    U, dp = 2.5, 0.01
    build = simulate.build_layout

    def sliding(scene):
        layout = build(scene)
        velocity = np.array(layout.velocity, copy=True)
        velocity[layout.kind == Kind.FLUID, 0] = U
        return dataclasses.replace(layout, velocity=velocity)

    monkeypatch.setattr(simulate, "build_layout", sliding)
    scene = isph.load_scene(
        "dam-break",
        dp=dp,
        t_end=0.6,
        output_interval=0.05,
        column_width=0.6,
        column_height=0.026,
        tank_length=3.0,
        tank_height=0.2,
        viscosity=0.0,
        turbulence=False,
    )
    result = isph.run(scene)
    assert result.summary["status"] == "ok"
    first, last = result.frames[0], result.frames[-1]
    fluid = first.kind == Kind.FLUID
    assert fluid.sum() > 100 and last.position[fluid, 0].max() < 2.9  # the front has not reached the wall
    kept = last.velocity[fluid, 0].mean() / first.velocity[fluid, 0].mean()
    validation(
        "core-sheet-momentum",
        "sheet sliding over a flat bed at 2.5 m/s, t = 0.6 s",
        "",
        "horizontal momentum conserved (inviscid, frictionless bed)",
        f"momentum kept {kept:.2%}",
        abs(1 - kept) < 0.01,
        "1 %",
        dp,
    )
    assert abs(1 - kept) < 0.01


def poiseuille_velocity(z, t, L, F, nu, terms=100):
    """Start-up plane Poiseuille flow (Morris, Fox & Zhu 1997, eq. 22)."""
    u = F / (2 * nu) * z * (L - z)
    for n in range(terms):
        k = 2 * n + 1
        u -= (
            4
            * F
            * L**2
            / (nu * np.pi**3 * k**3)
            * np.sin(np.pi * z * k / L)
            * np.exp(-(k**2) * np.pi**2 * nu * t / L**2)
        )
    return u


def test_poiseuille_developing_profile(validation):
    # H = 1 mm, F = 1e-4 m/s^2, nu = 1e-6 m^2/s (u_max = 1.25e-5 m/s), 40 particles across;
    # the profile develops over ~H^2/nu = 1 s. Tolerance: 2 % of u_max at every frame.
    scene = isph.load_scene("poiseuille", t_end=0.5, output_interval=0.1)
    result = isph.run(scene)
    L, F, nu = scene.geometry.channel_height, scene.physics.gravity[0], scene.physics.viscosity
    u_max = F * L**2 / (8 * nu)
    errors = []
    for frame in result.frames[1:]:
        fluid = frame.kind == Kind.FLUID
        z = frame.position[fluid, 1]
        exact = poiseuille_velocity(z, frame.time, L, F, nu)
        errors.append(np.abs(frame.velocity[fluid, 0] - exact).max() / u_max)
    times = ", ".join(f"{f.time:g}" for f in result.frames[1:])
    validation(
        "core-poiseuille",
        "Poiseuille start-up",
        "",
        "Morris et al. 1997 series",
        f"max error {', '.join(f'{e:.1%}' for e in errors)} of u_max at t = {times} s",
        max(errors) < 0.02,
        "2 %",
        "H/40",
    )
    assert max(errors) < 0.02


@pytest.fixture(scope="module")
def solitary_flat(tmp_path_factory):
    """A paddle-made solitary wave, H/h0 = 0.2, h0 = 0.21 m, dp = 0.02 m (2100 fluid particles), gauges at
    1.5 and 3.0 m: ``(scene, summary, gauges.csv as an array)``."""
    scene = isph.load_scene(
        "solitary-flat", dp=0.02, flume_length=4.0, gauges=[1.5, 3.0], t_end=3.5, output_interval=0.01
    )
    out = tmp_path_factory.mktemp("solitary") / "run"
    result = isph.run(scene, out=out, keep_frames=False)
    return scene, result.summary, np.loadtxt(out / "gauges.csv", delimiter=",", skiprows=1)


def test_summary_reports_the_incident_crests_of_the_gauges(solitary_flat):
    """The summary's incident crests are the crests of the gauge series (gauges.csv holds 9 digits): the
    windows of the run (until the crest is at the end wall, 2.5 and 1 m ahead of the gauges) hold them."""
    _, s, data = solitary_flat
    crests = [crest_of(data[:, 0], data[:, k])[1] for k in (1, 2)]
    assert [g["incident_eta_m"] for g in s["gauges"]] == pytest.approx(crests, rel=1e-8)
    assert s["incident_gauge_x_m"] == 3.0 and s["incident_height_m"] == s["gauges"][1]["incident_eta_m"]


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="known: at the flume's h = 1.4 dp (schema.WAVE_H_OVER_DP) the wave reaches the 1.5 m gauge at 0.989 H "
    "(5 % asked) but runs 3.2 % above sqrt(g (h0 + H)) (3 % asked; 2026-12-25), +3.1 % at dp = 0.01 m (0.990 H, the same "
    "day, 8,395 fluid particles) and +3.3 % in an 8 m flume, while a wave from the first-order profile ran +0.5 % "
    "while it passed within 1.6 s of the start and about +2 % later (docs/known-limitations.md); at PHYSICS.md's 1.2 dp it arrived "
    "0.945 H high at +2.4 %: the lattice's shear modulus under pressure (kernels.lattice_shear_modulus, 0.059 P "
    "there, 0.011 P at 1.4 dp) made the water carry the paddle's waves fast; +5.0 % and 0.936 H at dp = 0.01 m "
    "and 1.2 dp (2026-12-24)",
)
def test_solitary_wave_from_the_paddle_keeps_height_and_celerity(solitary_flat, validation):
    """The solitary wave of ``solitary_flat``: gauges at 1.5 m (about 7 h0 from the paddle, where the wave
    has formed) and 3.0 m; the end wall at 4 m reflects only the front, below 1e-4 H at the gauges while
    the crest passes.
    """
    scene, s, data = solitary_flat
    assert s["status"] == "ok" and s["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    H, h0 = s["H"], s["h0"]
    t1, eta1 = crest_of(data[:, 0], data[:, 1])
    t2, _ = crest_of(data[:, 0], data[:, 2])
    # Height within 5 % of the target at the first gauge; celerity within 3 % of sqrt(g (h0 + H))
    # between the gauges; the crest times are good to about 1 ms
    # (a tenth of the sampling interval), 0.1 % of the 0.97 s between them.
    c = 1.5 / (t2 - t1)
    c_ref = np.sqrt(G * (h0 + H))
    validation(
        "wave-solitary-flat",
        "solitary wave on a flat bed, paddle, H/h0 = 0.2, h0 = 0.21 m",
        "",
        "target H; sqrt(g (h0 + H))",
        f"height {eta1 / H:.3f} H at 1.5 m; celerity 1.5 -> 3 m {c / c_ref - 1:+.1%}",
        abs(eta1 / H - 1) < 0.05 and abs(c / c_ref - 1) < 0.03,
        "5 %, 3 %",
        scene.numerics.dp,
    )
    assert eta1 == pytest.approx(H, rel=0.05)
    assert c == pytest.approx(c_ref, rel=0.03)


def _standing_wave(**overrides):
    """The ``sloshing-tank`` scene (first mode from linear potential flow) to 0.45 s, a little past T/4.

    Returns the mode's wavenumber and linear frequency for the built tank, the output times, per
    output the modal velocity of the whole water and of its bottom and top rows (least-squares fits
    of the potential-flow shape, [m/s]), and those rows' heights above the bed.
    """
    scene = isph.load_scene("sloshing-tank", **({"t_end": 0.45} | overrides))
    result = isph.run(scene)
    built = result.summary["geometry_built"]
    length, depth = built["tank_length"], built["water_depth"]
    first = result.frames[0]
    fluid = first.kind == Kind.FLUID
    z = first.position[fluid, 1]
    rows = {"bottom": np.isclose(z, z.min()), "top": np.isclose(z, z.max())}
    series = {"whole": [], "bottom": [], "top": []}
    for frame in result.frames:
        p, u = frame.position[fluid], frame.velocity[fluid]
        series["whole"].append(sloshing.modal_velocity(p, u, length, depth))
        for name, row in rows.items():
            shape = sloshing.mode_shape(p[row], length, depth)[:, 0]
            series[name].append(np.sum(u[row, 0] * shape) / np.sum(shape**2))
    times = np.array([f.time for f in result.frames])
    k, omega = sloshing.wavenumber(length), sloshing.frequency(length, depth, G)
    heights = (z[rows["bottom"]].mean(), z[rows["top"]].mean())
    return k, omega, times, *(np.array(series[n]) for n in ("whole", "bottom", "top")), heights


@pytest.fixture(scope="module")
def standing_wave():
    return _standing_wave()


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="known: at the tank's h = 1.4 dp (schema.WAVE_H_OVER_DP) the bed row moves at 1.111 of its "
    "potential-flow speed relative to the top row (2026-12-25); 0.929 at h = 1.2 dp, where the period is 5.2 % short",
)
def test_standing_wave_slides_along_the_bed(standing_wave, validation):
    """The first sloshing mode of a 1 m tank, h0 = 0.21 m (k h0 = 0.66), dp = 0.02 m, 6 mm amplitude.

    Linear potential theory: the horizontal velocity of each row varies as cosh(k z), and the bed
    does not slow the water (the viscosity, 1e-6 m^2/s, gives a boundary layer of sqrt(2 nu / omega)
    = 0.7 mm, a thirtieth of dp). Before the wall-plane form of the pressure gradient
    (``pressure.off_plane_part``) the wall lattice held the bed row: 0.24 of its potential-flow speed
    at T/16 and -0.43 at T/8 (already moving backwards); now 0.93 at T/8. What is left is the same
    ripple in the pressure-difference part of the sum, ``(P_j - P_i) grad W``, about rho g dp where the
    removed part was 2 P. The tolerance, 10 %, tells the two apart.
    """
    k, omega, t, _, bottom, top, (z_bottom, z_top) = standing_wave
    eighth = np.argmin(np.abs(t - 2 * np.pi / omega / 8))
    ratio = (bottom[eighth] / top[eighth]) / (np.cosh(k * z_bottom) / np.cosh(k * z_top))
    validation(
        "core-standing-wave-bed",
        "standing wave in a 1 m tank, h0 = 0.21 m, first mode",
        "linear potential theory",
        "bed / surface row speed cosh(k z_bed) / cosh(k z_top) at T/8",
        f"bed row at {ratio:.3f} of its potential-flow speed",
        abs(ratio - 1) < 0.1,
        "10 %",
        0.02,
    )
    assert ratio == pytest.approx(1.0, abs=0.1)


def test_standing_wave_keeps_its_period(standing_wave, validation):
    """The same wave: its velocity passes zero at a quarter of the linear period T = 2 pi / omega.

    Tolerance 5 % of T/4. The known answer is linear theory, omega^2 = g k tanh(k h0), for the built
    tank (1.0057 m: a whole number of lattice columns); the amplitude, 6 mm (a k = 0.019), shifts it by
    far less than that. At PHYSICS.md's h = 1.2 dp the lattice's shear modulus under pressure
    (kernels.lattice_shear_modulus, 0.059 P) puts the zero 5.2 % early; at the tank's default 1.4 dp
    (0.011 P) it was measured 0.1 % early (2026-12-25).
    """
    _, omega, t, whole, *_ = standing_wave
    error = sloshing.first_zero(t, whole) / (np.pi / omega / 2) - 1
    validation(
        "core-standing-wave-period",
        "standing wave in a 1 m tank, h0 = 0.21 m, first mode",
        "linear theory, omega^2 = g k tanh(k h0)",
        "velocity zero at T/4",
        f"velocity zero at {error:+.1%} of T/4",
        abs(error) < 0.05,
        "5 %",
        0.02,
    )
    assert error == pytest.approx(0.0, abs=0.05)
