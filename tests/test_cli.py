"""The command line, run as a user runs it."""

import json
import subprocess
import sys

import h5py


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "isph_jax.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_default_run_writes_both_outputs(tmp_path):
    out = tmp_path / "run"
    proc = _cli("run", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["scene"] == "steep-solid-coarse"
    # The default scene is a solitary wave on the steep beach: runup next to the laws.
    for key in ("runup_m", "runup_over_h0", "runup_time_s", "H", "h0", "slope_cot", "breaking_expected"):
        assert key in summary
    assert summary["breaking_expected"] is False
    assert "Li & Raichlen (2001)" in proc.stdout and "runup R = " in proc.stdout
    # ... and at the wave height that reached the gauge at 1 m, the only one 1.5 / k in front of the toe
    # (k = 1.66 1/m at H/h0 = 0.163: 0.90 m; the toe is at 2.07 m).
    assert summary["incident_gauge_x_m"] == 1.0 and "li_raichlen" in summary["laws_at_incident_height_over_h0"]
    assert "at the incident height measured at x = 1 m" in proc.stdout
    runup = (out / "runup.csv").read_text().splitlines()
    assert runup[0] == "time_s,runup_m" and len(runup) == summary["frames"] + 1
    gauges = (out / "gauges.csv").read_text().splitlines()
    assert gauges[0] == "time_s,eta_m_at_x=1,eta_m_at_x=1.5,eta_m_at_x=2"
    for key in (
        "n_fluid",
        "n_boundary",
        "dp",
        "h",
        "dtype",
        "t_end",
        "steps",
        "wall_time_s",
        "compile_time_s",
        "max_ppe_residual",
        "min_dt",
        "max_dt",
    ):
        assert key in summary
    with h5py.File(out / "particles.h5", "r") as f:
        assert "scene" in f.attrs
        assert len(f["frames"]) == summary["frames"]


def test_scenes_and_show():
    listed = _cli("scenes")
    assert listed.returncode == 0
    assert {"still-water", "dam-break", "poiseuille"} <= {line.split()[0] for line in listed.stdout.splitlines()}
    shown = _cli("show", "dam-break", "--set", "dp=0.01")
    assert shown.returncode == 0 and "dp = 0.01" in shown.stdout


def test_bad_input_fails_before_compute(tmp_path):
    proc = _cli("run", "dam-break", "--set", "dp=-0.01", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    assert "numerics.dp = -0.01" in proc.stderr
    assert not (tmp_path / "x").exists()
