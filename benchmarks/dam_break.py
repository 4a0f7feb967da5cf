"""Dam break: run speed and surge-front error against the experiments, float64 and float32.

A water column ``a = 1 m`` wide and ``2a`` high at the left wall of a
4 m x 4 m tank (``dp = 0.02 m``, ``t_end = 0.5 s``, a frame every 0.01 s) is
run with ``isph_jax.run(scene, progress=False)`` once per dtype, in the same
process, at each largest time step of ``--dt-max`` (the scene's default
2.5e-4 s and 1e-3 s, the flume scenes' value, under which still water at this
spacing stays quiet: docs/known-limitations.md), and for float64 once more at
each CG tolerance of ``--ppe-tols`` (the true relative residual the PPE is
solved to, 1e-6 by default; ``ppe_max_residual``, the residual above which a
run stops, is raised to ``max(1e-4, 10 ppe_tol)`` with it), which measures what
a looser pressure solve saves and costs. Reported per run:

- wall time of the run without compilation (``summary["wall_time_s"] -
  summary["compile_time_s"]``; it includes copying the frames to the host),
  compile time, steps, simulated seconds per wall second and its ratio to the
  reference rate ``--reference-rate`` (0.018 simulated s per wall s, a
  well-known Python ISPH code on a 2-core machine), ``n_fluid`` and the
  largest true relative PPE residual of the run;
- the surge front ``x_front = max x of the fluid particles + ax/4`` of every
  frame, as ``Z = x_front / a`` against ``T = t sqrt(2 g / a)``, interpolated
  linearly at the reference times ``0 < T <= --t-ref-max`` of Martin & Moyce
  (1952, ``a = 2.25 in``, ``n^2 = 2``) and Koshizuka & Oka (1996), and the mean
  relative error ``mean |Z_sim - Z_ref| / Z_ref``. ``T = 0`` (the initial
  column, error zero by construction) is left out.

The reference files (columns ``T Z``, ``#`` comments) are read from
``--validation-dir``, by default ``../shared/validation/dam_break`` next to
the repository.

Run::

    python benchmarks/dam_break.py [--dtypes float64,float32] [--dt-max scene,1e-3] [--ppe-tols scene,1e-5,1e-4]

Writes ``benchmarks/results/dam_break.json``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from _common import RESULTS_DIR, environment, parse_dtypes, table, write_json

import isph_jax
from isph_jax import Kind, SimulationError
from isph_jax.scene import parse_set_options
from isph_jax.scene.build import fitted_spacing

REPO = Path(__file__).resolve().parent.parent
REFERENCES = {
    "martin_moyce": "martin_moyce_1952_a2p25in.txt",
    "koshizuka_oka": "koshizuka_oka_1996.txt",
}
REFERENCE_RATE = 0.018  # simulated s per wall s


def load_reference(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Columns ``T, Z`` of a reference file (``#`` comments)."""
    data = np.loadtxt(path, comments="#", ndmin=2)
    return data[:, 0], data[:, 1]


def surge_front(frames, scene) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and front positions ``max x_fluid + ax/4`` [m] of the frames.

    The leading particle of a hexagonal row stands for a quarter column
    spacing ``ax`` of water beyond it (``dp/2`` on a square lattice).
    """
    n = scene.numerics
    ax = fitted_spacing(n.dp, n.lattice, scene.geometry.column_height)[0]
    lead = ax / 4 if n.lattice == "hexagonal" else ax / 2
    t = np.array([f.time for f in frames])
    x = np.array([f.position[f.kind == Kind.FLUID, 0].max() + lead for f in frames])
    return t, x


def front_error(T_sim, Z_sim, T_ref, Z_ref, t_ref_max: float) -> dict:
    """Mean relative error of the simulated ``Z(T)`` at the reference points ``0 < T <= min(t_ref_max, T_sim.max())``."""
    use = (T_ref > 0) & (T_ref <= min(t_ref_max, T_sim.max()))
    if not np.any(use):
        return {"points": 0, "mean_rel_error": math.nan, "T": [], "Z_ref": [], "Z_sim": []}
    Z_at = np.interp(T_ref[use], T_sim, Z_sim)
    rel = np.abs(Z_at - Z_ref[use]) / Z_ref[use]
    return {
        "points": int(use.sum()),
        "mean_rel_error": float(rel.mean()),
        "max_rel_error": float(rel.max()),
        "T": T_ref[use].tolist(),
        "Z_ref": Z_ref[use].tolist(),
        "Z_sim": Z_at.tolist(),
    }


def run_one(
    dtype: str, dt_max: float | None, ppe_tol: float | None, args: argparse.Namespace, references: dict
) -> dict:
    scene = isph_jax.load_scene(
        "dam-break",
        {
            "geometry.column_width": args.column_width,
            "geometry.column_height": 2.0 * args.column_width,
            "geometry.tank_length": args.tank,
            "geometry.tank_height": args.tank,
            "dp": args.dp,
            "t_end": args.t_end,
            "output_interval": args.output_interval,
            "dtype": dtype,
            **({} if dt_max is None else {"dt_max": dt_max}),
            **(parse_set_options(args.set) if dtype == "float32" else {}),
            **({} if ppe_tol is None else {"ppe_tol": ppe_tol, "ppe_max_residual": max(1e-4, 10 * ppe_tol)}),
        },
    )
    try:
        result = isph_jax.run(scene, progress=False)
        summary, frames, status = result.summary, result.frames, "ok"
    except SimulationError as e:  # keep what ran; the front is measured on nothing then
        summary, frames, status = e.summary, [], str(e)
    wall = summary.get("wall_time_s", math.nan) - summary.get("compile_time_s", 0.0)
    t_run = float(frames[-1].time) if frames else math.nan
    rate = t_run / wall if frames and wall > 0 else math.nan
    out = {
        "dtype": dtype,
        "dt_max": scene.numerics.dt_max,
        "ppe_tol": scene.numerics.ppe_tol,
        "status": status,
        "n_fluid": summary.get("n_fluid"),
        "n_boundary": summary.get("n_boundary"),
        "steps": summary.get("steps"),
        "simulated_s": t_run,
        "wall_s": wall,
        "compile_s": summary.get("compile_time_s"),
        "sim_s_per_wall_s": rate,
        "ratio_to_reference_rate": rate / args.reference_rate,
        "max_ppe_residual": summary.get("max_ppe_residual"),
        "mean_ppe_residual": summary.get("mean_ppe_residual"),
        "min_dt": summary.get("min_dt"),
        "max_dt": summary.get("max_dt"),
        "neighbour_reallocations": summary.get("neighbour_reallocations"),
        "summary": summary,
    }
    if frames:
        a, g = summary["geometry_built"]["column_width"], abs(scene.physics.gravity[1])
        t, x = surge_front(frames, scene)
        T, Z = t * math.sqrt(2.0 * g / a), x / a
        out["front"] = {"t": t.tolist(), "x_front": x.tolist(), "T": T.tolist(), "Z": Z.tolist()}
        out["errors"] = {name: front_error(T, Z, *ref, args.t_ref_max) for name, ref in references.items()}
    return out


def _scene_or_numbers(parser: argparse.ArgumentParser, option: str, text: str) -> list[float | None]:
    """``text`` split at commas: a number each, or None for ``scene`` (the scene's own value)."""
    try:
        return [None if v.strip() == "scene" else float(v) for v in text.split(",")]
    except ValueError:
        parser.error(f"{option}: expected comma-separated numbers or 'scene', got {text!r}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dtypes", default="float64,float32", help="comma-separated: float64,float32")
    parser.add_argument("--dp", type=float, default=0.02, help="particle spacing [m]")
    parser.add_argument(
        "--dt-max",
        default="scene,1e-3",
        help="comma-separated largest time steps [s] to run each dtype at; 'scene' is the dam-break scene's "
        "default (2.5e-4 s); the CFL and force limits act below each",
    )
    parser.add_argument(
        "--ppe-tols",
        default="scene",
        help="comma-separated CG tolerances (true relative residual) to run each float64 case at, after the "
        "'scene' default (1e-6); float32 runs take theirs from --set",
    )
    parser.add_argument("--t-end", type=float, default=0.5, help="simulated time [s]")
    parser.add_argument("--output-interval", type=float, default=0.01, help="time between frames [s]")
    parser.add_argument("--column-width", type=float, default=1.0, help="column width a [m] (height 2a)")
    parser.add_argument("--tank", type=float, default=4.0, help="tank length and height [m]")
    parser.add_argument(
        "--set",
        action="append",
        default=["ppe_tol=1e-5", "ppe_max_residual=1e-3"],
        metavar="KEY=VALUE",
        help="scene overrides for the float32 run (default: ppe_tol=1e-5, ppe_max_residual=1e-3, the float32 "
        "residual floor being ~1e-4; float64 keeps the scene defaults)",
    )
    parser.add_argument(
        "--t-ref-max", type=float, default=3.0, help="largest reference T = t sqrt(2g/a) compared (capped by the run)"
    )
    parser.add_argument("--reference-rate", type=float, default=REFERENCE_RATE, help="simulated s per wall s")
    parser.add_argument(
        "--validation-dir",
        type=Path,
        default=REPO.parent / "shared" / "validation" / "dam_break",
        help="folder with the reference files",
    )
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "dam_break.json")
    args = parser.parse_args(argv)
    dtypes = parse_dtypes(parser, args.dtypes)
    missing = [f for f in REFERENCES.values() if not (args.validation_dir / f).is_file()]
    if missing:
        parser.error(f"reference files not found in {args.validation_dir}: {', '.join(missing)} (see --validation-dir)")
    references = {name: load_reference(args.validation_dir / f) for name, f in REFERENCES.items()}

    dt_maxes = _scene_or_numbers(parser, "--dt-max", args.dt_max)
    ppe_tols = _scene_or_numbers(parser, "--ppe-tols", args.ppe_tols)
    cases = [(dt_max, dtype, None) for dt_max in dt_maxes for dtype in dtypes]
    if "float64" in dtypes:
        cases += [(dt_max, "float64", tol) for tol in ppe_tols if tol is not None for dt_max in dt_maxes]
    results = []
    for dt_max, dtype, tol in cases:
        r = run_one(dtype, dt_max, tol, args, references)
        results.append(r)
        print(
            f"{dtype}, dt_max {r['dt_max']:g} s, ppe_tol {r['ppe_tol']:g}: {r['status']}, {r['steps']} steps, "
            f"{r['wall_s']:.1f} s wall (+{r['compile_s']:.1f} s compile)",
            flush=True,
        )

    headers = ["dtype", "dt_max", "ppe_tol", "n_fluid", "steps", "wall s", "compile s", "sim s/wall s", "x ref rate"]
    headers += ["max PPE res", "MM err %", "KO err %", "status"]
    rows = []
    for r in results:
        err = {k: v["mean_rel_error"] * 100 for k, v in r.get("errors", {}).items()}
        rows.append(
            [
                r["dtype"],
                f"{r['dt_max']:g}",
                f"{r['ppe_tol']:g}",
                r["n_fluid"],
                r["steps"],
                r["wall_s"],
                r["compile_s"],
                r["sim_s_per_wall_s"],
                r["ratio_to_reference_rate"],
                f"{r['max_ppe_residual']:.2e}" if r["max_ppe_residual"] is not None else "-",
                err.get("martin_moyce", math.nan),
                err.get("koshizuka_oka", math.nan),
                r["status"] if r["status"] == "ok" else "FAILED",
            ]
        )
    print()
    print(
        f"Dam break a = {args.column_width:g} m, column {args.column_width:g} x {2 * args.column_width:g} m, "
        f"tank {args.tank:g} x {args.tank:g} m, dp = {args.dp} m, t_end = {args.t_end} s"
    )
    print(
        f"(wall s excludes compilation; x ref rate = sim s/wall s / {args.reference_rate}; front errors: mean "
        f"|Z - Z_ref| / Z_ref at the reference points 0 < T <= {args.t_ref_max}, MM = Martin & Moyce 1952, "
        "KO = Koshizuka & Oka 1996)"
    )
    print(table(headers, rows))
    for r in results:
        for name, e in r.get("errors", {}).items():
            pts = zip(e["T"], e["Z_sim"], e["Z_ref"], strict=True)
            text = ", ".join(f"T={T:.3f}: Z {zs:.3f} vs {zr:.3f}" for T, zs, zr in pts) or "no reference point in range"
            print(f"  {r['dtype']} dt_max {r['dt_max']:g} ppe_tol {r['ppe_tol']:g} {name}: {text}")
    write_json(
        args.out,
        {
            "benchmark": "dam_break",
            "environment": environment(),
            "settings": {
                "column_width_m": args.column_width,
                "column_height_m": 2 * args.column_width,
                "tank_m": [args.tank, args.tank],
                "dp": args.dp,
                "dt_max": args.dt_max,
                "ppe_tols": args.ppe_tols,
                "t_end": args.t_end,
                "output_interval": args.output_interval,
                "t_ref_max": args.t_ref_max,
                "reference_rate": args.reference_rate,
                "references": {k: str(args.validation_dir / v) for k, v in REFERENCES.items()},
            },
            "results": results,
        },
    )
    print(f"\nwrote {args.out}")
    return 0 if all(r["status"] == "ok" for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
