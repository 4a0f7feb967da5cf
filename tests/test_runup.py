"""Runup laws (values computed by hand) and the runup / gauge measurement on synthetic particle sets."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax  # noqa: F401  (float64)
from isph_jax import runup
from isph_jax.kernels import lattice_kernel_sum
from isph_jax.scene.build import lattice_fill


def test_synolakis_nonbreaking_by_hand():
    # eps = 0.1, cot = 2.08: sqrt(2.08) = 1.442221, 0.1^1.25 = 0.0562341
    # 2.831 * 1.442221 * 0.0562341 = 0.229600
    assert float(runup.synolakis_nonbreaking(0.1, 2.08)) == pytest.approx(0.229600, abs=1e-6)


def test_li_raichlen_by_hand():
    # 0.229600 + 0.293 * 2.08^1.5 * 0.1^2.25 = 0.229600 + 0.293 * 2.999819 * 0.00562341
    #          = 0.229600 + 0.004943 = 0.234542
    assert float(runup.li_raichlen(0.1, 2.08)) == pytest.approx(0.234542, abs=1e-6)


def test_synolakis_breaking_by_hand():
    # 1.109 * 0.28^0.582 = 1.109 * 0.476701 = 0.528661
    assert float(runup.synolakis_breaking(0.28)) == pytest.approx(0.528661, abs=1e-6)


def test_breaking_threshold_by_hand():
    # 1:20: 0.8183 * 20^(-10/9) = 0.8183 * 0.0358436 = 0.0293308
    # 1:2.08: 0.8183 * 2.08^(-10/9) = 0.8183 * 0.443196 = 0.362668
    assert float(runup.breaking_threshold(20.0)) == pytest.approx(0.0293308, abs=1e-7)
    assert float(runup.breaking_threshold(2.08)) == pytest.approx(0.362668, abs=1e-6)
    # So every wave of the study breaks on the mild slope and none on the steep one.
    assert bool(jnp.all(runup.breaks(jnp.array([0.1, 0.188, 0.28, 0.416]), 20.0)))
    assert not bool(jnp.any(runup.breaks(jnp.array([0.1, 0.163, 0.2, 0.25, 0.3]), 2.08)))


def test_hughes_by_hand():
    # eps = 0.1: tanh(0.224) = 0.220327, ^0.44 = 0.513984, M = 0.98 * 0.513984 = 0.503705
    # N = 0.69 tanh(0.238) = 0.69 * 0.233606 = 0.161188
    # arg = M/2 * 1.1 = 0.277038, tan = 0.284350, tan^3 / 3 = 0.007664
    # F = 0.5 * (0.01 + 0.2) + 0.161188^2 / (2 * 0.503705) * 1.1 * (0.284350 + 0.007664)
    #   = 0.105 + 0.0257817 * 1.1 * 0.292014 = 0.105 + 0.0082815 = 0.113284
    assert float(runup.hughes_momentum_flux(0.1)) == pytest.approx(0.113284, abs=2e-6)
    # non-breaking on 1:2.08: 1.82 * 2.08^0.2 * F = 1.82 * 1.157744 * 0.113284 = 0.238701
    assert float(runup.hughes_nonbreaking(0.1, 2.08)) == pytest.approx(0.238701, abs=2e-6)
    # eps = 0.28: F = 0.397749; breaking on 1:20: (1.39 - 0.54) * sqrt(0.397749) = 0.85 * 0.630674 = 0.536072
    assert float(runup.hughes_breaking(0.28, 20.0)) == pytest.approx(0.536072, abs=2e-6)


def test_permeable_law_by_hand():
    # k1 = 0.5, k2 = 0.1, Kp = 1e-6, h0 = 0.21, Rs = 0.1: Kp/h0^2 = 2.267574e-5, ^0.1 = 0.343207
    # R = 0.5 * 0.1 * 0.343207 = 0.0171604
    assert float(runup.permeable(0.1, 1e-6, 0.21, 0.5, 0.1)) == pytest.approx(0.0171604, abs=1e-7)
    # d ln R / d ln Kp = k2
    dlog = jax.grad(lambda lk: jnp.log(runup.permeable(0.1, jnp.exp(lk), 0.21, 0.5, 0.1)))(jnp.log(1e-6))
    assert float(dlog) == pytest.approx(0.1, rel=1e-12)


def test_laws_vectorise_and_differentiate():
    eps = jnp.linspace(0.05, 0.3, 6)
    r = runup.li_raichlen(eps, 2.08)
    assert r.shape == (6,)
    # d (R/h0) / d eps of the Synolakis law: 1.25 R / eps
    d = jax.vmap(jax.grad(lambda e: runup.synolakis_nonbreaking(e, 2.08)))(eps)
    np.testing.assert_allclose(
        np.asarray(d), np.asarray(1.25 * runup.synolakis_nonbreaking(eps, 2.08) / eps), rtol=1e-12
    )


def test_law_predictions_pick_the_regime():
    assert set(runup.law_predictions(0.163, 2.08)) == {"synolakis_nonbreaking", "li_raichlen", "hughes_nonbreaking"}
    assert set(runup.law_predictions(0.28, 20.0)) == {"hughes_breaking", "synolakis_breaking"}
    assert set(runup.law_predictions(0.28, 10.0)) == {"hughes_breaking"}


BEACH = runup.Beach(toe_x=1.0, slope_cot=2.0, end_x=2.0, still_depth=0.2)
DP, H = 0.01, 0.012


def _water_on_beach(top: float) -> np.ndarray:
    """Lattice water in the flume below ``top``, above the bed (flat then 1:2)."""
    pts = lattice_fill(0.0, 2.0, 0.0, 0.5, DP, "hexagonal")
    return pts[(pts[:, 1] < top) & (BEACH.distance(pts) > 0)]


def test_runup_finds_the_highest_particle_on_the_face():
    pts = _water_on_beach(0.25)
    # A tongue of water 2 particles thick (centres 0.5 and 1.5 dp off the face, both in the 2 dp band)
    # running up the face to a known point.
    s = np.arange(0.0, 0.3, DP)
    n = np.array([-1.0, 2.0]) / np.sqrt(5.0)  # normal of the 1:2 face
    t = np.array([2.0, 1.0]) / np.sqrt(5.0)
    foot = np.array([1.0 + 2 * 0.25, 0.25])
    tongue = np.concatenate([foot + si * t + (k + 0.5) * DP * n for si in s for k in range(2)])
    tongue = tongue.reshape(-1, 2)
    pos = np.concatenate([pts, tongue])
    fluid = np.ones(len(pos), bool)
    r, i = runup.runup_of_frame(pos, fluid, BEACH, DP, H)
    top = tongue[np.argmax(tongue[:, 1])]
    assert i == len(pts) + int(np.argmax(tongue[:, 1]))
    assert r == pytest.approx(top[1] - 0.2, abs=1e-12)


def test_runup_ignores_droplets_and_boundary_particles():
    pts = _water_on_beach(0.2)
    r0, _ = runup.runup_of_frame(pts, np.ones(len(pts), bool), BEACH, DP, H)
    # A droplet of 3 particles on the face far above the shoreline, and a wall particle higher still.
    drop = np.array([[1.8, 0.4 + 0.5 * DP], [1.8 + DP, 0.4 + DP], [1.8 + 2 * DP, 0.4 + 1.5 * DP]])
    wall = np.array([[1.9, 0.45]])
    pos = np.concatenate([pts, drop, wall])
    fluid = np.concatenate([np.ones(len(pts) + 3, bool), [False]])
    r, _ = runup.runup_of_frame(pos, fluid, BEACH, DP, H)
    assert r == r0
    # The still-water shoreline: the highest particle centre within 2 dp of the face is below h0.
    assert -2 * DP < r0 < 0.0


def test_runup_ignores_a_clump_of_spray_on_the_face():
    """Five particles 1.5 dp apart (the three inner ones with 3 of the others within 2h = 2.4 dp), on the face
    0.2 m above the water's edge (the face ends 0.05 m higher), are not the water body unless water joins them."""
    pts = _water_on_beach(0.25)
    r0, _ = runup.runup_of_frame(pts, np.ones(len(pts), bool), BEACH, DP, H)
    n = np.array([-1.0, 2.0]) / np.sqrt(5.0)
    t = np.array([2.0, 1.0]) / np.sqrt(5.0)
    foot = np.array([1.0 + 2 * 0.45, 0.45]) + 0.5 * DP * n
    clump = np.array([foot + 1.5 * DP * (i * t + j * n) for i, j in [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1)]])
    pos = np.concatenate([pts, clump])
    fluid = np.ones(len(pos), bool)
    assert runup.water_body(pos, fluid, 2 * H, runup.MIN_FLUID_NEIGHBOURS)[len(pts) :].sum() == 0
    assert runup.runup_of_frame(pos, fluid, BEACH, DP, H)[0] == r0
    # Joined to the water by a tongue two particles thick, the same particles are part of it.
    s_ = np.arange(0.0, 0.2 * np.sqrt(5.0) + DP, DP)  # 0.2 m up a 1:2 face
    edge = np.array([1.0 + 2 * 0.25, 0.25])
    tongue = np.array([edge + si * t + (k + 0.5) * DP * n for si in s_ for k in range(2)])
    tongue = tongue[(tongue @ t) < (foot @ t)]
    pos = np.concatenate([pts, tongue, clump])
    assert runup.water_body(pos, np.ones(len(pos), bool), 2 * H, runup.MIN_FLUID_NEIGHBOURS)[-5:].sum() >= 3
    r, _ = runup.runup_of_frame(pos, np.ones(len(pos), bool), BEACH, DP, H)
    assert r >= foot[1] - 0.2 > r0 + 0.15


def test_gauge_reads_the_water_line_of_a_lattice_at_rest():
    """On an undisturbed lattice the fill fraction crosses 1/2 at the water line (half a row above the top row)."""
    dp, h = 0.01, 0.012
    depth = 0.2
    from isph_jax.scene.build import fitted_spacing

    spacing = fitted_spacing(dp, "hexagonal", depth)
    water = lattice_fill(0.0, 2.0, 0.0, depth - 1e-9, dp, "hexagonal", spacing)
    bed = lattice_fill(-0.1, 2.1, -0.04, -1e-9, dp, "hexagonal", spacing)
    pos = np.concatenate([water, bed])
    eta = runup.gauge_elevations(pos, [0.5, 1.0], lambda x: 0.0, dp, h, lattice_kernel_sum(1 / 1.2), depth, 0.4)
    # Tolerance: 2 % of a spacing (the kernel sum is within 0.4 % of its lattice value near the surface).
    np.testing.assert_allclose(eta, 0.0, atol=0.02 * dp)
    # Raise the water by 3 cm (3 rows more): the gauge follows to the same accuracy.
    spacing3 = fitted_spacing(dp, "hexagonal", depth + 0.03)
    water3 = lattice_fill(0.0, 2.0, 0.0, depth + 0.03 - 1e-9, dp, "hexagonal", spacing3)
    bed3 = lattice_fill(-0.1, 2.1, -0.04, -1e-9, dp, "hexagonal", spacing3)
    eta3 = runup.gauge_elevations(
        np.concatenate([water3, bed3]), [0.5], lambda x: 0.0, dp, h, lattice_kernel_sum(1 / 1.2), depth, 0.4
    )
    assert eta3[0] == pytest.approx(0.03, abs=0.02 * dp)
    # A droplet above the surface does not count.
    eta_d = runup.gauge_elevations(
        np.concatenate([pos, [[0.5, 0.3], [0.505, 0.3]]]),
        [0.5],
        lambda x: 0.0,
        dp,
        h,
        lattice_kernel_sum(1 / 1.2),
        depth,
        0.4,
    )
    assert eta_d[0] == pytest.approx(eta[0], abs=1e-12)


def test_probes_flag_runup_at_the_end_of_the_beach():
    """Water that reaches the top of the modelled beach is reported (the runup may be higher)."""
    pts = _water_on_beach(0.2)
    probes = runup.WaveProbes(BEACH, (), BEACH.bed, DP, H, 1.0, 0.2, 0.6)
    probes.record(0.0, pts, np.zeros(len(pts), int))
    assert probes.summary()["runup_at_beach_end"] is False
    # A sheet of water 2 particles thick along the whole face, up to its end at x = 2.
    s = np.arange(0.0, np.hypot(1.0, 0.5), DP)
    n = np.array([-1.0, 2.0]) / np.sqrt(5.0)
    t = np.array([2.0, 1.0]) / np.sqrt(5.0)
    sheet = np.array([[1.0, 0.0] + si * t + (k + 0.5) * DP * n for si in s for k in range(2)])
    pos = np.concatenate([pts, sheet])
    probes.record(0.1, pos, np.zeros(len(pos), int))
    summary = probes.summary()
    assert summary["runup_at_beach_end"] is True and summary["runup_time_s"] == 0.1


def test_crest_of_a_sampled_solitary_wave():
    """The crest of ``H sech^2(k c (t - t0))`` sampled every 0.02 s, t0 between samples."""
    H_, kc, t0 = 0.04, 2.97, 0.333
    t = np.arange(0.0, 1.0, 0.02)
    time, height = runup.crest_of(t, H_ / np.cosh(kc * (t - t0)) ** 2)
    # Near its crest sech^2(x) = 1 - x^2 + 2 x^4 / 3: the parabola through three samples has an error of
    # about (2/3) (kc dt)^4 H = 1e-7 H in height; in time, the quartic shifts the vertex by well under 1 % of dt.
    assert height == pytest.approx(H_, rel=1e-5)
    assert time == pytest.approx(t0, abs=0.01 * 0.02)
    # At the end of a series the last sample is the answer.
    assert runup.crest_of(t[:10], t[:10]) == (t[9], t[9])


def test_incident_windows_by_hand():
    # H = 0.042, h0 = 0.21 (H/h0 = 0.2): k = sqrt(3 0.042 / (4 0.21^3)) = sqrt(3.40136) = 1.844278 1/m,
    # c = sqrt(9.81 0.252) = sqrt(2.47212) = 1.572298 m/s; clearance 1.5 / k = 0.813327 m.
    H_, h0, g = 0.042, 0.21, 9.81
    k, c = 1.844278, 1.572298
    from isph_jax import wavemaker

    delay = float(wavemaker.start_delay(H_, h0, g))
    # Paddle start, end wall at 4 m: x = 3 m is 1 m in front of it, x = 3.5 m only 0.5 m.
    w = runup.incident_windows([1.5, 3.0, 3.5], H_, h0, g, 4.0)
    assert w[0] == pytest.approx(delay + 1.5 / c + 2.5 / c, rel=1e-6)
    assert w[1] == pytest.approx(delay + 3.0 / c + 1.0 / c, rel=1e-6)
    assert w[2] is None
    assert 0.5 < 1.5 / k < 1.0
    # Profile start with the crest at 1 m: a gauge behind it never sees the incident crest.
    w = runup.incident_windows([0.5, 2.0], H_, h0, g, 4.0, crest_x=1.0)
    assert w[0] is None and w[1] == pytest.approx(1.0 / c + 2.0 / c, rel=1e-6)


def _water_to_level(level, x0, x1, dp):
    from isph_jax.scene.build import fitted_spacing

    spacing = fitted_spacing(dp, "hexagonal", level)
    water = lattice_fill(x0, x1, 0.0, level - 1e-9, dp, "hexagonal", spacing)
    bed = lattice_fill(x0 - 0.1, x1 + 0.1, -0.04, -1e-9, dp, "hexagonal", spacing)
    return np.concatenate([water, bed]), np.concatenate([np.zeros(len(water), int), np.ones(len(bed), int)])


def test_probes_read_the_incident_crest_before_the_reflection():
    """Frames of level water whose height follows an incident solitary crest and, later, a higher reflected one.

    The gauge at 0.5 m, 1 m in front of the toe at 1.5 m, reports the incident crest (its largest elevation
    is the reflected one); the gauge at 1 m, 0.5 m from the toe (less than 1.5 / k = 0.775 m), reports none.
    The summary gives the laws at the measured incident height.
    """
    dp, h, h0, H_, g = 0.01, 0.012, 0.2, 0.04, 9.81
    beach = runup.Beach(toe_x=1.5, slope_cot=2.08, end_x=3.0, still_depth=h0)
    from isph_jax import wavemaker

    k, c = float(wavemaker.wavenumber(H_, h0)), float(wavemaker.celerity(H_, h0, g))
    gauges = [0.5, 1.0]
    until = runup.incident_windows(gauges, H_, h0, g, beach.toe_x, crest_x=0.0)
    assert until[1] is None
    arrival = 0.5 / c

    def eta(t):  # incident crest at the gauge at t_a, reflected (1.5 H) when it has been to the toe and back
        return H_ / np.cosh(k * c * (t - arrival)) ** 2 + 1.5 * H_ / np.cosh(k * c * (t - arrival - 2.0 / c)) ** 2

    probes = runup.WaveProbes(beach, gauges, beach.bed, dp, h, lattice_kernel_sum(1 / 1.2), h0, 0.5, None, until)
    for t in np.arange(0.0, 2.0, 0.02):
        pos, kind = _water_to_level(h0 + eta(t), 0.3, 1.2, dp)
        probes.record(t, pos, kind)
    s = probes.summary()
    first, second = s["gauges"]
    assert first["eta_max_m"] == pytest.approx(1.5 * H_, abs=0.03 * dp)  # the reflected crest
    # The gauge follows the level to 2 % of a spacing (test above), the sampled crest to 1e-5 H.
    assert first["incident_eta_m"] == pytest.approx(H_, abs=0.03 * dp)
    assert first["incident_time_s"] == pytest.approx(arrival, abs=0.005)
    assert "incident_eta_m" not in second
    assert s["incident_gauge_x_m"] == 0.5 and s["incident_height_m"] == first["incident_eta_m"]
    assert s["laws_at_incident_height_over_h0"] == runup.law_predictions(first["incident_eta_m"] / h0, 2.08)
