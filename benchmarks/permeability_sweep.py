"""Runup against permeability on the steep permeable beach and the steep porous layers.

For each series (``--series``: ``beach:0.163``, ``beach:0.25`` = the whole 1:2.08
beach porous at H/h0 = 0.163 / 0.25; ``layer:0.30`` ... = a porous layer of
horizontal offset Lb [m] over the solid slope at H/h0 = 0.163; the study's third
layer, ``layer:1.00``, is not in the default: in the 3 m steep flume it covers the
whole beach and builds the H/h0 = 0.163 beach's particles, one for one) it runs every
permeability of ``--kp`` (default: the study's twelve, 1.21e-10 .. 1.21e-4 m^2)
and, once per wave height, the solid slope at the same spacing (and at the
``steep-solid`` scene's own h / dp, 1.4 since 2026-12-25; each point records its
``h_over_dp``) for the reference runup Rs. Prints and saves R/h0 and R/Rs per point, and whether the
runup is monotone in Kp.

Run::

    python benchmarks/permeability_sweep.py [--dp 0.02] [--series beach:0.163,beach:0.25,layer:0.30,layer:0.45]
        [--kp 1.21e-10,3.02e-7,1.21e-4] [--resume] [--out PATH]

Writes ``--out`` (default ``benchmarks/results/permeability_sweep.json``) and
the same points as ``.csv`` beside it after every point, both atomically
(``--resume`` skips points already there), and ``.png`` (runup vs Kp on log
axes, the solid runup as a dashed line) when matplotlib is installed. With
three or more points in a series it fits the permeable law
``R = k1 Rs (Kp / h0^2)^k2`` (least squares on ``ln(R / Rs)``,
:func:`isph_jax.calibrate.closed_form_fit`) and writes
``permeability_law_fit.json`` in the same folder (fits of other series kept).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from _common import RESULTS_DIR, write_json

import isph_jax
from isph_jax import SimulationError
from isph_jax.calibrate import closed_form_fit
from isph_jax.io import atomic_path
from isph_jax.scene.schema import STUDY_PERMEABILITIES

DEFAULT_SERIES = "beach:0.163,beach:0.25,layer:0.30,layer:0.45"
T_END = 4.5


def run_point(kind: str, value: float, kp: float | None, dp: float, solid_rs: float | None = None) -> dict:
    """One run: ``kind`` beach (value = H/h0), layer (value = Lb, H/h0 = 0.163) or solid (value = H/h0)."""
    over = {"dp": dp, "t_end": T_END}
    if kind == "solid":
        name, over["height_ratio"] = "steep-solid", value
    elif kind == "beach":
        name, over["height_ratio"], over["permeability"] = "steep-porous-beach", value, kp
    else:
        name, over["layer_offset"], over["permeability"] = "steep-porous-layer", value, kp
    if solid_rs and kind != "solid":
        over["solid_runup_over_h0"] = solid_rs
    scene = isph_jax.load_scene(name, over)
    try:
        s = isph_jax.run(scene, keep_frames=False).summary
        status = "ok"
    except SimulationError as err:
        s, status = err.summary, str(err)
    return {
        "series": kind if kind == "solid" else f"{kind}:{value:g}",
        "scene": name,
        "H_over_h0": scene.wave.height_ratio,
        "layer_offset": scene.geometry.get("layer_offset"),
        "permeability": kp,
        "drag_weight": scene.porous.get("drag_weight"),
        "dp": dp,
        "h_over_dp": scene.numerics.h_over_dp,
        "status": status,
        "runup_over_h0": s.get("runup_over_h0"),
        "runup_ratio": s.get("runup_ratio"),
        "runup_at_beach_end": s.get("runup_at_beach_end"),
        "steps": s.get("steps"),
        "wall_s": s.get("wall_time_s"),
        "max_ppe_residual": s.get("max_ppe_residual"),
        "n_fluid": s.get("n_fluid"),
    }


def _save(points: list[dict], path: Path) -> None:
    """``path`` (JSON) and the same points as CSV beside it, each written atomically."""
    write_json(path, points)
    with atomic_path(path.with_suffix(".csv")) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, list(points[0]))
        w.writeheader()
        w.writerows(points)


def series_points(points: list[dict], series: str, weight: str, field: str = "runup_over_h0") -> list[dict]:
    """The finished points of ``series`` with drag weighting ``weight`` that have ``field``, by rising Kp."""
    pts = [
        p
        for p in points
        if p["series"] == series and p.get("drag_weight", "local") == weight and p[field] and p["status"] == "ok"
    ]
    return sorted(pts, key=lambda p: p["permeability"])


def _plot(points: list[dict], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(7, 4.5))
    curves = sorted({(p["series"], p.get("drag_weight", "local")) for p in points if p["series"] != "solid"})
    for k, (series, weight) in enumerate(curves):
        pts = series_points(points, series, weight)
        ax.semilogx(
            [p["permeability"] for p in pts],
            [p["runup_over_h0"] for p in pts],
            "o-",
            color=f"C{k}",
            label=f"{series} ({weight} drag)",
        )
    for p in points:
        if p["series"] == "solid" and p["runup_over_h0"]:
            ax.axhline(p["runup_over_h0"], ls="--", color="0.4", lw=1)
            ax.text(1.3e-10, p["runup_over_h0"], f" solid, H/h0 = {p['H_over_h0']:g}", va="bottom", fontsize=8)
    ax.set_xlabel("permeability Kp [m$^2$]")
    ax.set_ylabel("runup R/h0")
    ax.set_title(f"Steep 1:2.08 beach, dp = {points[0]['dp']:g} m")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def monotone(points: list[dict], series: str, weight: str) -> bool | None:
    """Whether R/h0 of ``series`` (drag weighting ``weight``) falls (weakly) as Kp grows; None below two points."""
    r = np.array([p["runup_over_h0"] for p in series_points(points, series, weight)])
    return None if len(r) < 2 else bool(np.all(np.diff(r) <= 0))


def law_fit(points: list[dict], series: str, weight: str, h0: float) -> dict | None:
    """``R = k1 Rs (Kp / h0^2)^k2`` fitted (least squares in log) to ``series``; None below three points."""
    pts = series_points(points, series, weight, "runup_ratio")
    if len(pts) < 3:
        return None
    kp = np.array([p["permeability"] for p in pts])
    ratio = np.array([p["runup_ratio"] for p in pts])
    # R / Rs is what the sweep measured; with Rs = 1 the fit is the same least squares on ln(R / Rs).
    fit = closed_form_fit(kp, ratio, 1.0, h0)
    return {"series": series, "drag_weight": weight, "dp": pts[0]["dp"], **fit.as_dict()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dp", type=float, default=0.02)
    ap.add_argument("--series", default=DEFAULT_SERIES)
    ap.add_argument("--kp", default=",".join(f"{k:g}" for k in STUDY_PERMEABILITIES))
    ap.add_argument("--resume", action="store_true")
    ap.add_argument(
        "--out",
        type=Path,
        default=RESULTS_DIR / "permeability_sweep.json",
        help="the points (JSON); the CSV, the plot and permeability_law_fit.json go beside it",
    )
    args = ap.parse_args(argv)
    kps = [float(k) for k in args.kp.split(",")]
    series = [(s.split(":")[0], float(s.split(":")[1])) for s in args.series.split(",")]
    path = args.out
    points = json.loads(path.read_text()) if args.resume and path.exists() else []

    beach = isph_jax.load_scene("steep-porous-beach")
    weight, h0 = beach.porous.drag_weight, beach.geometry.still_depth

    def done(series_name, kp):
        return any(
            p["series"] == series_name
            and p["permeability"] == kp
            and p["dp"] == args.dp
            and p.get("drag_weight", "local") == weight
            for p in points
        )

    solid: dict[float, float | None] = {}
    # A solid point is reused only at the smoothing length the solid scene has now (it changed on 2026-12-25).
    solid_h = isph_jax.load_scene("steep-solid", {"dp": args.dp}).numerics.h_over_dp
    for kind, value in series:
        height = value if kind == "beach" else 0.163
        if height not in solid:
            old = [
                p
                for p in points
                if p["series"] == "solid"
                and p["H_over_h0"] == height
                and p["dp"] == args.dp
                and p.get("h_over_dp") == solid_h
            ]
            if not old:
                old = [run_point("solid", height, None, args.dp)]
                points += old
                _save(points, path)
            solid[height] = old[0]["runup_over_h0"]
            print(f"solid H/h0 = {height:g}: R/h0 = {solid[height]}", flush=True)
        for kp in kps:
            name = f"{kind}:{value:g}"
            if done(name, kp):
                continue
            p = run_point(kind, value, kp, args.dp, solid[height])
            points.append(p)
            _save(points, path)
            print(
                f"{name:12s} Kp = {kp:9.3g}  R/h0 = {p['runup_over_h0']}  R/Rs = {p['runup_ratio']}  "
                f"{p['wall_s'] or 0:.0f} s  {p['status'][:60]}",
                flush=True,
            )
    if points:
        _save(points, path)  # the CSV follows the JSON even when --resume had nothing left to run
    fits = []
    for kind, value in series:
        name = f"{kind}:{value:g}"
        print(
            f"{name} (drag_weight = {weight}): runup monotone (non-increasing) in Kp: {monotone(points, name, weight)}"
        )
        fit = law_fit(points, name, weight, h0)
        if fit is not None:
            fits.append(fit)
            print(
                f"{name}: R = k1 Rs (Kp/h0^2)^k2 with k1 = {fit['k1']:.3f} +- {fit['k1_se']:.3f}, "
                f"k2 = {fit['k2']:.4f} +- {fit['k2_se']:.4f} ({fit['n']} points, "
                f"RMS log residual {fit['rms_log_residual']:.3f})"
            )
    if fits:
        # Fits of series not swept this time stay.
        fit_path = path.parent / "permeability_law_fit.json"
        fresh = {(f["series"], f["drag_weight"], f["dp"]) for f in fits}
        kept = json.loads(fit_path.read_text()) if fit_path.exists() else []
        kept = [f for f in kept if (f["series"], f["drag_weight"], f["dp"]) not in fresh]
        write_json(fit_path, kept + fits)
    _plot(points, path.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
