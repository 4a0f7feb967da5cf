"""The speed-accuracy trade of runup: particle spacing, precision and wave start against runup and cost.

Runs a flume scene (default ``steep-solid``, H/h0 = 0.163) at each ``--dps``
spacing, in each of ``--dtypes`` and each of ``--generations`` (paddle start,
profile start), all in this one process, with ``isph_jax.run(scene,
keep_frames=False)``. Per run it records the smoothing length ``h / dp`` (the
scene's ``numerics.h_over_dp``; runs at different ``h / dp`` are separate
series), the maximum runup R (largest
``z - h0`` of a water-body particle centre within 2 dp of the beach face,
sampled every output interval), the particle counts, steps, wall time without
compilation, compile time, and the mean and largest true relative PPE
residual. The table adds, per series (start, dtype, h / dp), the change of R from the
next finer spacing and from the finest spacing run, and R against the laws
(Li & Raichlen 2001 for non-breaking waves). A second table compares float32
with float64 and the profile start with the paddle start at equal dp
(ratios of runup and wall time).

Run::

    python benchmarks/runup_resolution.py [--dps 0.02,0.01,0.0075,0.005] [--dtypes float64,float32]
        [--generations paddle,profile] [--scene steep-solid] [--set wave.height_ratio=0.163]

Writes ``benchmarks/results/runup_resolution.json`` after every run (so an
interrupted sweep keeps what finished; ``--resume`` skips the runs already in
the file with the same start, dtype, ``h / dp`` and dp, and keeps their
settings under ``earlier_settings``) and, when matplotlib is installed, ``runup_resolution.png``
(runup and wall time against dp).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from _common import RESULTS_DIR, environment, parse_dtypes, table, write_json

import isph_jax
from isph_jax import SimulationError
from isph_jax.scene import parse_set_options


def _key(entry: dict) -> tuple:
    return (entry["generation"], entry["dtype"], entry["h_over_dp"], entry["dp"])


def series_key(entry: dict) -> tuple:
    """Runs that differ only in dp: the same start, precision and smoothing length h / dp."""
    return (entry["generation"], entry["dtype"], entry["h_over_dp"])


def load_resolution_scene(scene_name: str, dp: float, dtype: str, generation: str, t_end: float, extra: dict):
    overrides = dict(extra) | {"dp": dp, "dtype": dtype, "generation": generation, "t_end": t_end}
    if dtype == "float32":
        # float32 CG stalls near a true relative residual of 1e-4 (docs/known-limitations.md).
        overrides.setdefault("ppe_tol", 1e-5)
        overrides.setdefault("ppe_max_residual", 1e-3)
    return isph_jax.load_scene(scene_name, overrides)


def run_one(scene) -> dict:
    t0 = time.perf_counter()
    n = scene.numerics
    entry = {
        "generation": scene.wave.generation,
        "dtype": scene.dtype,
        "dp": n.dp,
        "h_over_dp": n.h_over_dp,
        "t_end": scene.run.t_end,
    }
    try:
        s = isph_jax.run(scene, keep_frames=False).summary
        entry["status"] = "ok"
    except SimulationError as err:
        s = err.summary
        entry["status"] = str(err)
    entry |= {
        "n_fluid": s["n_fluid"],
        "n_boundary": s["n_boundary"],
        "steps": s.get("steps"),
        "wall_s": s.get("wall_time_s", math.nan) - s.get("compile_time_s", 0.0),
        "compile_s": s.get("compile_time_s"),
        "mean_ppe_residual": s.get("mean_ppe_residual"),
        "max_ppe_residual": s.get("max_ppe_residual"),
        "runup_m": s.get("runup_m"),
        "runup_over_h0": s.get("runup_over_h0"),
        "runup_time_s": s.get("runup_time_s"),
        "laws_runup_over_h0": s.get("laws_runup_over_h0"),
        "gauges": s.get("gauges"),
        "H_over_h0": s.get("H_over_h0"),
        "total_s": time.perf_counter() - t0,
    }
    return entry


def _rel(a, b):
    return math.nan if a is None or b is None or not b else 100.0 * (a - b) / b


def report(entries: list[dict]) -> str:
    out = []
    groups = sorted({series_key(e) for e in entries})
    rows = []
    for series in groups:
        gen, dtype, h_over_dp = series
        es = sorted((e for e in entries if series_key(e) == series), key=lambda e: e["dp"])
        finest = es[0]
        for i, e in enumerate(es):
            finer = es[i - 1] if i > 0 else None
            laws = e.get("laws_runup_over_h0") or {}
            law = laws.get("li_raichlen") or laws.get("hughes_breaking")
            r = e.get("runup_over_h0")
            rows.append(
                [
                    gen,
                    dtype,
                    h_over_dp,
                    e["dp"],
                    e["n_fluid"] + e["n_boundary"],
                    e["steps"] or 0,
                    e["wall_s"],
                    e["runup_m"] if e["runup_m"] is not None else math.nan,
                    r if r is not None else math.nan,
                    _rel(e["runup_m"], finer["runup_m"]) if finer else math.nan,
                    _rel(e["runup_m"], finest["runup_m"]) if e is not finest else math.nan,
                    _rel(r, law) if law else math.nan,
                    e["mean_ppe_residual"] if e["mean_ppe_residual"] is not None else math.nan,
                    "ok" if e["status"] == "ok" else "FAILED",
                ]
            )
    out.append(
        table(
            [
                "start",
                "dtype",
                "h/dp",
                "dp",
                "particles",
                "steps",
                "wall s",
                "R m",
                "R/h0",
                "vs finer %",
                "vs finest %",
                "vs law %",
                "mean res",
                "status",
            ],
            rows,
        )
    )
    by = {_key(e): e for e in entries}
    pairs = []
    for gen, dtype, h, dp in sorted(by):
        e = by[(gen, dtype, h, dp)]
        if dtype == "float32" and (gen, "float64", h, dp) in by:
            b = by[(gen, "float64", h, dp)]
            pairs.append(
                [f"{gen} float32 / float64", h, dp, e["wall_s"] / b["wall_s"], _rel(e["runup_m"], b["runup_m"])]
            )
        if gen == "profile" and ("paddle", dtype, h, dp) in by:
            b = by[("paddle", dtype, h, dp)]
            pairs.append(
                [f"{dtype} profile / paddle", h, dp, e["wall_s"] / b["wall_s"], _rel(e["runup_m"], b["runup_m"])]
            )
    if pairs:
        out.append("")
        out.append(table(["comparison", "h/dp", "dp", "wall ratio", "R change %"], pairs))
    return "\n".join(out)


def plot(entries: list[dict], path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for series in sorted({series_key(e) for e in entries}):
        es = sorted((e for e in entries if series_key(e) == series and e["runup_m"] is not None), key=lambda e: e["dp"])
        dps = [e["dp"] for e in es]
        label = "{}, {}, h = {:g} dp".format(*series)
        a1.plot(dps, [e["runup_over_h0"] for e in es], "o-", label=label)
        a2.loglog(dps, [e["wall_s"] for e in es], "o-", label=label)
    laws = next((e["laws_runup_over_h0"] for e in entries if e.get("laws_runup_over_h0")), {})
    for (name, value), style in zip(laws.items(), [":", "--", "-."], strict=False):
        a1.axhline(value, ls=style, lw=1, color="gray", label=f"law: {name}")
    a1.set_xlabel("dp [m]")
    a1.set_ylabel("R / h0")
    a1.set_xscale("log")
    a1.legend(fontsize=8)
    a2.set_xlabel("dp [m]")
    a2.set_ylabel("wall time [s] (2-core CPU unless noted)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return True


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", default="steep-solid")
    p.add_argument("--dps", default="0.02,0.01,0.0075,0.005")
    p.add_argument("--dtypes", default="float64,float32")
    p.add_argument("--generations", default="paddle,profile")
    p.add_argument("--t-end-paddle", type=float, default=4.5, help="simulated time of a paddle start [s]")
    p.add_argument("--t-end-profile", type=float, default=2.5, help="simulated time of a profile start [s]")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override")
    p.add_argument("--resume", action="store_true", help="skip runs already in the output file")
    p.add_argument("--out", type=Path, default=RESULTS_DIR / "runup_resolution.json")
    args = p.parse_args()
    dps = sorted((float(x) for x in args.dps.split(",") if x.strip()), reverse=True)
    dtypes = parse_dtypes(p, args.dtypes)
    gens = [g.strip() for g in args.generations.split(",") if g.strip()]
    extra = parse_set_options(args.set)
    entries: list[dict] = []
    settings = vars(args) | {"out": str(args.out)}
    earlier: list = []
    if args.resume and args.out.exists():
        old = json.loads(args.out.read_text())
        entries = old["runs"]
        earlier = [*old.get("earlier_settings", []), old["settings"]]
    done = {_key(e) for e in entries}
    for gen in gens:
        for dtype in dtypes:
            for dp in dps:
                t_end = args.t_end_paddle if gen == "paddle" else args.t_end_profile
                scene = load_resolution_scene(args.scene, dp, dtype, gen, t_end, extra)
                h = scene.numerics.h_over_dp
                if (gen, dtype, h, dp) in done:
                    continue
                print(f"running {args.scene} {gen} {dtype} h = {h:g} dp, dp = {dp} to t = {t_end} s ...", flush=True)
                entries.append(run_one(scene))
                e = entries[-1]
                print(f"  R = {e['runup_m']} m, {e['wall_s']:.1f} s, status {e['status']}", flush=True)
                write_json(
                    args.out,
                    {"settings": settings, "earlier_settings": earlier, "environment": environment(), "runs": entries},
                )
    print(report(entries))
    if plot(entries, args.out.with_suffix(".png")):
        print(f"plot: {args.out.with_suffix('.png')}")
    return 0 if all(e["status"] == "ok" for e in entries) else 1


if __name__ == "__main__":
    raise SystemExit(main())
