"""Long porous validations (``pytest -m slow``): the Liu et al. (1999) porous dam break, and the
steep permeable beach at both ends of the study's permeabilities with the largest wave.

Each takes minutes to tens of minutes on two CPU cores; ``benchmarks/porous_dam_break.py``
runs the dam break standalone and writes the per-time errors to ``benchmarks/results``.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import isph_jax as isph

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

pytestmark = pytest.mark.slow


def test_porous_dam_break_free_surface_against_liu_1999(tmp_path, validation):
    """Liu et al. (1999) at dp = 0.005 m: RMS surface error per measured time; the reservoir drains.

    Measured 2026-12-21 with the cut-support correction of the PPE: RMS 3.2 - 2.1 cm over 0.2 - 2.2 s;
    the reservoir's mean level falls by 31.5 mm from 0.4 to 2.0 s (the measured surfaces: 45.9 mm) and
    never rises between measured times (largest change -0.5 mm); the downstream layer +10.7 mm at 2 s.
    On the build before, the level rose once, by 1.27 mm between 1.2 and 1.4 s (dp / 4 = 1.25 mm).
    """
    import porous_dam_break as bench

    if not bench.DATA.exists():
        pytest.skip(f"validation data not found at {bench.DATA}")
    scene = isph.load_scene("porous-dam-break", {"dp": 0.005})
    summary = isph.run(scene, out=tmp_path, keep_frames=False).summary
    assert summary["status"] == "ok"
    assert summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    rows = {r["time_s"]: r for r in bench.compare(tmp_path)}
    for t, r in sorted(rows.items()):
        print(
            f"t = {t:.1f} s: RMS {r['rms_m']:.4f} m ({r['rms_over_column']:.3f} of the column), max {r['max_m']:.4f} m"
        )
    # What the experiment shows and the model must too: the reservoir drains through
    # the dam (its level falls from one measured time to the next, to within dp / 4,
    # what a surface read from the kernel fill resolves, as in the still-water level
    # test) and the water that passed raises the downstream layer above its initial 0.022 m.
    times = sorted(t for t in rows if 0.4 <= t <= 2.0)
    upstream = np.array(
        [np.mean([y for x, y in zip(rows[t]["x"], rows[t]["simulated"], strict=True) if x < 0.25]) for t in times]
    )
    largest_rise = float(np.max(np.diff(upstream)))
    drains = largest_rise < scene.numerics.dp / 4 and upstream[-1] < upstream[0]
    downstream = [y for x, y in zip(rows[2.0]["x"], rows[2.0]["simulated"], strict=True) if x > 0.65]
    rise = np.mean(downstream) - scene.geometry.downstream_depth
    validation(
        "porous-dam-break",
        f"porous dam break, t = {min(rows):g} .. {max(rows):g} s ({scene.porous.drag_weight} drag)",
        "",
        "Liu et al. 1999, measured surfaces",
        "RMS " + ", ".join(f"{100 * rows[t]['rms_m']:.1f}" for t in sorted(rows)) + " cm; the reservoir level "
        f"falls by {1e3 * (upstream[0] - upstream[-1]):.1f} mm from 0.4 to 2.0 s, its largest rise between "
        f"measured times {1e3 * largest_rise:+.1f} mm; downstream layer +{1e3 * rise:.1f} mm at 2 s",
        drains and rise > 0.002,
        "drains (rises < dp / 4); layer rises > 2 mm",
        scene.numerics.dp,
    )
    assert drains, upstream
    assert rise > 0.002


@pytest.mark.parametrize("permeability", [1.21e-10, 1.21e-4])
def test_steep_porous_beach_at_the_permeability_extremes_runs_clean(permeability, validation):
    """H/h0 = 0.25 on the 1:2.08 permeable beach: no NaN, a converged PPE at every step, a runup."""
    scene = isph.load_scene(
        "steep-porous-beach", {"dp": 0.02, "height_ratio": 0.25, "permeability": permeability, "t_end": 4.5}
    )
    summary = isph.run(scene, keep_frames=False).summary
    clean = summary["status"] == "ok" and summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    validation(
        f"porous-extremes-{permeability:.3g}",
        f"steep permeable beach, H/h0 = 0.25 ({scene.porous.drag_weight} drag)",
        f"Kp = {permeability:.3g} m^2",
        "runs to 4.5 s, no NaN, converged PPE",
        f"status {summary['status']}, max PPE residual {summary['max_ppe_residual']:.1e}, "
        f"{summary['steps']} steps, R/h0 = {summary['runup_over_h0']}",
        clean,
        f"residual <= {scene.numerics.ppe_max_residual:g}",
        scene.numerics.dp,
    )
    assert summary["status"] == "ok"
    assert summary["max_ppe_residual"] <= scene.numerics.ppe_max_residual
    assert summary["runup_over_h0"] is not None and np.isfinite(summary["runup_over_h0"])
    assert 0.0 < summary["runup_ratio"] < 1.5


def test_a_calm_permeable_beach_stays_calm(validation):
    """A wave of H/h0 = 0.01 on the steep permeable beach runs up about as little as on the solid slope.

    At rest the water in and in front of the beach should stay at rest: the runup of this tiny wave on the
    solid slope is 0.007 h0 (measured at the same dp); 0.05 h0 either way allows for the coarse spacing at
    every Kp (the shoreline particle starts up to half a row, 0.013 m = 0.06 h0, below h0, so a shoreline
    that does not climb reads below zero). Measured 2026-12-21: R/h0 = -0.037 / -0.024 / 0.002 at Kp =
    1.21e-10 / 3.02e-7 / 1.21e-4 m^2; 0.033 / 0.068 / 0.021 before the free-surface test of porous scenes
    looked at each particle's own lattice (``physics.free_surface.porous_free_surface_ratio``), with theta
    = 0.9, when the water at the beach's face ran at 0.1 - 0.5 m/s within 0.1 s.
    """
    base = {
        "numerics.dp": 0.03,
        "wave.generation": "profile",
        "wave.height_ratio": 0.01,
        "wave.crest_x": 1.7,
        "wave.tail_length": 0.4,
        "wave.gauges": [2.0],
        "run.t_end": 1.2,
        "run.output_interval": 0.02,
    }
    runups = {}
    for kp in (1.21e-10, 3.02e-7, 1.21e-4):
        scene = isph.load_scene("steep-porous-beach", {**base, "porous.permeability": kp})
        summary = isph.run(scene, keep_frames=False).summary
        assert summary["status"] == "ok"
        runups[kp] = summary["runup_over_h0"]
    calm = all(abs(r) < 0.05 for r in runups.values())
    validation(
        "porous-calm-beach",
        "calm permeable beach: H/h0 = 0.01 on the steep porous beach, 1.2 s",
        "",
        "runup about that of the solid slope (within 0.05 h0 of still water)",
        "R/h0 = "
        + " / ".join(f"{r:.3f}" for r in runups.values())
        + " at Kp = "
        + " / ".join(f"{k:.3g}" for k in runups)
        + " m^2",
        calm,
        "0.05 h0",
        base["numerics.dp"],
    )
    assert calm
