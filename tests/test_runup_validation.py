"""Runup on the study's solid slopes against the runup laws (slow: about an hour on two CPU cores).

Cases that do not reach the tolerance yet are ``xfail(strict=True)`` with the measured error in
the reason (strict: the marker must go the day they pass; ``raises``: only the asserted tolerance, not a
crash, is the expected failure). Run with
``pytest -m slow tests/test_runup_validation.py``; ``benchmarks/runup_laws.py`` runs the
same cases and prints the full table. Paddle start, dp = 0.01 m (h0 / dp = 21).

Tolerance: 15 % of the law. The laws themselves follow the laboratory runup to about 10 %
(Synolakis 1987, Fig. 9 and 12; Li & Raichlen 2001). On the steep slope the runup of H/h0 = 0.163 is
converged at this spacing: R/h0 = 0.358 / 0.394 / 0.394 / 0.393 at dp = 0.02 / 0.01 / 0.0075 / 0.005 m
(``python benchmarks/runup_resolution.py --dtypes float64 --generations paddle``, 2026-12-20). H/h0 = 0.25
gives 0.575 / 0.589 at dp = 0.01 / 0.005 m (-24.4 / -22.6 %), so most of what is left against the law there
is not resolution; the small wave (H/h0 = 0.1, two spacings high at dp = 0.01 m) gives 0.264 / 0.247
(+12.6 / +5.1 %).
These spacings were run on the build before the cut-support correction of the PPE (2026-12-21); on
it, dp = 0.01 m gave R/h0 = 0.259 / 0.402 / 0.611 at H/h0 = 0.1 / 0.163 / 0.25 (+10.4 / -8.1 / -19.7 %), and
with the bed rows of the PPE and the moving paddle corner (2026-12-22) 0.257 / 0.412 / 0.614 (+9.5 / -5.8 /
-19.2 %). All of these are at PHYSICS.md's h = 1.2 dp; the solid flumes now default to h = 1.4 dp
(``schema.WAVE_H_OVER_DP``), where the lattice's shear modulus under pressure is a fifth of that at 1.2 dp
and the paddle's wave arrives 0.97 - 0.99 H high instead of 0.92 - 0.94 H: 0.251 / 0.411 / 0.651
(+7.1 / -6.1 / -14.4 %, 2026-12-25, 2,323 s for the three sharing two cores with two other runs).
"""

from __future__ import annotations

import pytest

import isph_jax as isph
from isph_jax.runup import LAW_NAMES

CASES = [
    # +7.1 % (R/h0 0.251 against 0.235) on 2026-12-25 at the flume's h = 1.4 dp (schema.WAVE_H_OVER_DP);
    # at PHYSICS.md's 1.2 dp:
    # +11.8 % (R/h0 0.262 against 0.235) on 2026-12-25 with CG stopping at ppe_tol of the right-hand side;
    # +2.5 % (0.240) on 2026-12-24 with the wall condition at 0.1 dp (+7.4 %, 0.252, at 0.25 dp);
    # +8.5 % (0.254) on 2026-12-22, on another machine, with the moment test of the free surface;
    # +9.5 % (0.257) the same day with the spread test, the bed rows and the moving paddle corner;
    # +10.4 % (0.259) on 2026-12-21 with the cut-support correction of the PPE; +12.6 % (0.264)
    # on 2026-12-20 with no suction next to the free surface; +6.6 % (0.250)
    # before, with even boundary rows through the toe and no wall-plane form beside it; +9.0 % (0.256) before,
    # with the wall-plane form of the pressure gradient everywhere (`benchmarks/runup_laws.py --cases steep:0.1`,
    # the same run); +25.0 % before that, when the wall lattice
    # held the bottom row and the incident wave read 1.13 H at the 1 m gauge (now 1.02 H).
    ("steep-solid", 0.1, "li_raichlen"),
    # -6.1 % (R/h0 0.411 against 0.438; -4.9 % against the law at the incident height, 0.990 H at x = 1 m)
    # on 2026-12-25 at the flume's h = 1.4 dp (schema.WAVE_H_OVER_DP), this test; -5.3 % (0.414) the same day
    # through a script with the same scene settings; at PHYSICS.md's 1.2 dp:
    # -6.1 % (R/h0 0.411 against 0.438) on 2026-12-25 with CG stopping at ppe_tol of the right-hand side, +2.3 %
    # against the law at the incident height (0.936 H at x = 1 m);
    # -8.6 % (0.400) on 2026-12-24 with the wall condition at 0.1 dp, -0.3 % against the law at
    # the incident height (0.935 H at x = 1 m; H/h0 = 0.1 has no gauge 1.5 / k = 1.15 m in front of the toe) (-5.5 %, 0.414, at 0.25 dp;
    # -5.9 %, 0.412, without it on the same machine); -1.8 % (0.430) on 2026-12-22, on another machine, with the
    # moment test of the free surface;
    # -5.8 % (0.412) the same day with the spread test, the bed rows and the moving paddle corner;
    # -8.1 % (0.402) on 2026-12-21 with the cut-support correction of the PPE; -9.9 % (0.394)
    # on 2026-12-20 with no suction next to the free surface; -10.1 % (0.393)
    # with the toe rows; -8.4 % (0.401) before; -0.7 % (0.435) before
    # the wall-plane form of the pressure gradient; -3.3 % before the spread test of the free surface.
    ("steep-solid", 0.163, "li_raichlen"),
    # -14.4 % (R/h0 0.651 against 0.761; -10.7 % against the law at the incident height, 0.968 H at x = 1 m)
    # on 2026-12-25 at the flume's h = 1.4 dp (schema.WAVE_H_OVER_DP); at PHYSICS.md's 1.2 dp -21.6 % (0.596;
    # -13.1 % at the incident height, 0.924 H) the same day, -21.3 % (0.599) on 2026-12-24 with the wall
    # condition, -19.2 % (0.614) on 2026-12-22, -24.4 % (0.575) on 2026-12-20, and -22.6 % at the study's
    # dp = 0.005 m on the build of 2026-12-20 (0.589, 19,223 fluid particles, 2,548 s): at 1.2 dp it barely
    # shrank with dp, the paddle's wave arriving 6 - 8 % low.
    ("steep-solid", 0.25, "li_raichlen"),
    # 2026-12-25 and 2026-12-24 (the wall condition and the water-body rule of the runup): see the marker.
    # +1.1 % (R/h0 0.424 against 0.419, 2026-12-22, `isph-jax run mild-solid --set dp=0.01 --set height_ratio=0.188`,
    # 3,704 s sharing two cores) with the moment test of the free surface; +1.3 % (0.425) with the spread test, the
    # bed rows of the PPE's divergence and the moving paddle corner; -35.4 % (0.271, 2026-12-21) with the
    # cut-support correction of the PPE before the bed rows; -10.7 % (0.374, 2026-12-20) with no suction next to the
    # free surface; -14.2 % (0.360) before, with even boundary rows through the toe and no wall-plane form beside it;
    # +0.9 % (0.423, 2026-12-19) with free-surface flags for particles nothing holds up; the build before stopped at
    # 4.75 s (a particle out through the bottom at 267 m/s), and -23.9 % (R/h0 0.319, 2026-12-18) before the
    # wall-plane form of the pressure gradient.
    pytest.param(
        "mild-solid",
        0.188,
        "synolakis_breaking",
        marks=pytest.mark.xfail(
            strict=True,
            raises=AssertionError,
            reason=(
                "known: R/h0 0.299 against 0.419 (-28.7 %; -28.2 % against the law at the incident height, 0.988 H "
                "at x = 1 m), 2026-12-25, at the flume's h = 1.4 dp (3,485 s sharing two cores); at PHYSICS.md's "
                "1.2 dp 0.300 (-28.5 %; -26.2 % at the incident height, 0.946 H) the same day, with CG stopping at "
                "ppe_tol of the right-hand side (2,452 s sharing two cores); 0.310 (-26.0 %) on 2026-12-24, `isph-jax run mild-solid --set dp=0.01 --set "
                "height_ratio=0.188` (3,310 s sharing two cores) re-measured with the water-body rule of the runup: the swash tip is a trail of "
                "particles that joins the body and parts from it from frame to frame (R/h0 0.155 <-> 0.29); the "
                "neighbour count alone gave 0.541 (+29 %) from a clump of spray on the face"
            ),
        ),
    ),
    # 2026-12-25 and 2026-12-24 (the wall condition and the water-body rule of the runup): see the marker.
    # +1.7 % (R/h0 0.538 against 0.529, 2026-12-22, `isph-jax run mild-solid --set dp=0.01`, 3,819 s sharing two
    # cores) with the moment test of the free surface. With the spread test before it the run stopped at 6.28 s: a
    # sheet of swash one particle thick bunched along the slope, read as water (spread 1.02 - 1.26, density ratio
    # 0.99 - 1.22), was solved to 51 kPa and thrown at 7 - 10 m/s. -34.3 % (0.348, 2026-12-21) with the cut-support
    # correction of the PPE before the bed rows; -2.8 % (0.514, 2026-12-20) with no suction next to the free
    # surface; before that clamp the run stopped at 7.78 s (a clump of swash particles on the wall solved to
    # -0.5 MPa, two thrown out at 70 m/s), at 6.03 / 7.18 s on earlier builds, and gave R/h0 0.452 (-14.4 %,
    # 2026-12-18) on the first build to reach 10 s.
    pytest.param(
        "mild-solid",
        0.28,
        "synolakis_breaking",
        marks=pytest.mark.xfail(
            strict=True,
            raises=AssertionError,
            reason=(
                "known: R/h0 0.391 against 0.529 (-26.1 %; -24.8 % against the law at the incident height, 0.971 H "
                "at x = 1 m), 2026-12-25, at the flume's h = 1.4 dp (4,673 s sharing two cores with two or three "
                "other runs); at PHYSICS.md's 1.2 dp 0.410 (-22.4 %; -19.5 % at the incident height, 0.939 H) the "
                "same day, with CG stopping at ppe_tol of the right-hand side; 0.366 (-30.8 %) on 2026-12-24, `isph-jax run mild-solid --set dp=0.01` "
                "(3,355 s sharing two cores) re-measured with the water-body rule of the runup; the neighbour count "
                "alone gave 0.915 (+73 %) for one frame, from five spray particles collected at the end of the beach"
            ),
        ),
    ),
]
T_END = {"steep-solid": 4.5, "mild-solid": 10.0}


@pytest.mark.slow
@pytest.mark.parametrize(("scene_name", "height_ratio", "law"), CASES)
def test_runup_against_the_laws(scene_name, height_ratio, law, validation):
    scene = isph.load_scene(scene_name, dp=0.01, height_ratio=height_ratio, t_end=T_END[scene_name])
    s = isph.run(scene, keep_frames=False).summary
    error = s["runup_over_h0"] / s["laws_runup_over_h0"][law] - 1
    # For the record, not the tolerance: the law at the wave height that reached the gauge nearest the toe.
    measured = s.get("laws_at_incident_height_over_h0", {}).get(law)
    incident = (
        f"; at the incident height measured at x = {s['incident_gauge_x_m']:g} m ({s['incident_height_m'] / s['H']:.3f} H) "
        f"{measured:.3f}: {s['runup_over_h0'] / measured - 1:+.1%}"
        if measured
        else ""
    )
    validation(
        f"runup-{scene_name}-{height_ratio:g}",
        f"{scene_name.partition('-')[0]} solid slope 1:{s['slope_cot']:g}, paddle"
        + (" (breaking)" if s["breaking_expected"] else ""),
        f"H/h0 = {height_ratio:g}",
        LAW_NAMES[law],
        f"R/h0 = {s['runup_over_h0']:.3f} against {s['laws_runup_over_h0'][law]:.3f}: {error:+.1%}{incident}",
        s["status"] == "ok" and abs(error) < 0.15,
        "15 %",
        scene.numerics.dp,
    )
    assert s["status"] == "ok"
    assert s["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    assert s["breaking_expected"] == (scene_name == "mild-solid")
    assert s["runup_over_h0"] == pytest.approx(s["laws_runup_over_h0"][law], rel=0.15)
