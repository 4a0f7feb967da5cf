"""Runup on the solid slopes of the study against the runup laws.

Runs the steep solid slope (1:2.08) at H/h0 = 0.1, 0.163, 0.25 and the mild
solid slope (1:20) at H/h0 = 0.188, 0.28 (``--cases`` picks a subset), paddle
start, at one spacing ``--dp``, and prints the simulated maximum runup R/h0
next to every law that applies to the wave's regime (Synolakis 1987 and
Li & Raichlen 2001 for the non-breaking steep-slope waves; Synolakis' 1:20
breaking fit and Hughes 2004 for the breaking mild-slope waves), with the
relative error against each.

Run::

    python benchmarks/runup_laws.py [--dp 0.01] [--cases steep:0.1,steep:0.163,steep:0.25,mild:0.188,mild:0.28]

Writes ``benchmarks/results/runup_laws.json`` after every case (``--resume``
skips cases already in it). The slow test ``tests/test_runup_validation.py``
runs the same cases through :func:`run_case`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import isph_jax
from isph_jax import SimulationError

SCENES = {"steep": ("steep-solid", 4.5), "mild": ("mild-solid", 10.0)}
"""Case prefix -> (scene, simulated time [s] covering generation, travel and the runup maximum)."""

DEFAULT_CASES = "steep:0.1,steep:0.163,steep:0.25,mild:0.188,mild:0.28"


def run_case(slope: str, height_ratio: float, dp: float, extra: dict | None = None) -> dict:
    """Run one case; return the summary's runup, the laws and the errors against them."""
    name, t_end = SCENES[slope]
    scene = isph_jax.load_scene(name, dict(extra or {}) | {"dp": dp, "height_ratio": height_ratio, "t_end": t_end})
    try:
        s = isph_jax.run(scene, keep_frames=False).summary
        status = "ok"
    except SimulationError as err:
        s, status = err.summary, str(err)
    laws = s.get("laws_runup_over_h0", {})
    r = s.get("runup_over_h0")
    return {
        "case": f"{slope}:{height_ratio:g}",
        "scene": name,
        "H_over_h0": height_ratio,
        "dp": dp,
        "status": status,
        "n_fluid": s.get("n_fluid"),
        "steps": s.get("steps"),
        "wall_s": s.get("wall_time_s"),
        "max_ppe_residual": s.get("max_ppe_residual"),
        "breaking_expected": s.get("breaking_expected"),
        "runup_over_h0": r,
        "runup_time_s": s.get("runup_time_s"),
        "laws_runup_over_h0": laws,
        "error_vs_law": {k: (r - v) / v if r is not None else None for k, v in laws.items()},
        "gauges": s.get("gauges"),
    }


def main() -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _common import RESULTS_DIR, environment, table, write_json

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dp", type=float, default=0.01)
    p.add_argument("--cases", default=DEFAULT_CASES)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--out", type=Path, default=RESULTS_DIR / "runup_laws.json")
    args = p.parse_args()
    cases = [(c.split(":")[0], float(c.split(":")[1])) for c in args.cases.split(",") if c.strip()]
    results: list[dict] = []
    if args.resume and args.out.exists():
        results = json.loads(args.out.read_text())["cases"]
    done = {(r["case"], r["dp"]) for r in results}
    for slope, ratio in cases:
        if (f"{slope}:{ratio:g}", args.dp) in done:
            continue
        print(f"running {slope} H/h0 = {ratio} at dp = {args.dp} ...", flush=True)
        results.append(run_case(slope, ratio, args.dp))
        write_json(
            args.out, {"settings": vars(args) | {"out": str(args.out)}, "environment": environment(), "cases": results}
        )
    rows = []
    for r in results:
        for law, value in r["laws_runup_over_h0"].items():
            err = r["error_vs_law"][law]
            rows.append(
                [
                    r["case"],
                    r["dp"],
                    r["n_fluid"],
                    r["steps"],
                    r["wall_s"],
                    r["runup_over_h0"] if r["runup_over_h0"] is not None else math.nan,
                    law,
                    value,
                    100 * err if err is not None else math.nan,
                    "ok" if r["status"] == "ok" else "FAILED",
                ]
            )
    print(table(["case", "dp", "fluid", "steps", "wall s", "R/h0 sim", "law", "R/h0 law", "error %", "status"], rows))
    return 0 if all(r["status"] == "ok" for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
