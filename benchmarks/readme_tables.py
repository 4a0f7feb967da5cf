"""Regenerate the README's result tables from the recorded measurements (no number in them is typed).

Each generated block of ``README.md`` sits between

    <!-- generated: NAME (benchmarks/readme_tables.py) -->
    ...
    <!-- end generated: NAME -->

and is rebuilt from a file in ``benchmarks/results/``:

- ``validation``: ``validation.json``, written by the test suite with
  ``pytest --record-validation benchmarks/results/validation.json`` (fast
  tests; add ``-m slow`` for the long ones, which merge into the same file):
  one line per check, the measured numbers, the tolerance the test asserts and
  whether it passed;
- ``runup-resolution``: ``runup_resolution.json`` (``benchmarks/runup_resolution.py``),
  the speed-accuracy table;
- ``runup-laws``: ``runup_laws.json`` (``benchmarks/runup_laws.py``);
- ``permeability-sweep``: ``permeability_sweep.json`` and ``permeability_law_fit.json``
  (``benchmarks/permeability_sweep.py``), runup against Kp with the law fits.

Run::

    python benchmarks/readme_tables.py           # rewrite README.md in place
    python benchmarks/readme_tables.py --check   # exit 1 if README.md is not what the results give
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

import permeability_sweep
from runup_resolution import series_key

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
README = ROOT / "README.md"

ORDER = (
    "core-kernel",
    "core-neighbours",
    "core-ppe",
    "core-still-water",
    "core-dam-break",
    "core-poiseuille",
    "wave-paddle",
    "wave-solitary",
    "runup-steep",
    "runup-mild",
    "porous-field",
    "porous-free-surface",
    "porous-drag",
    "porous-channel",
    "porous-still-water",
    "porous-dam-break",
    "porous-extremes",
    "porous-calm",
    "diff",
    "calibrate",
)
"""Validation rows in the order of the first of these prefixes their key starts with; within a check, by the
first number in their case (Kp, H/h0, ...)."""

LAW_LABELS = {
    "li_raichlen": "Li & Raichlen",
    "synolakis_nonbreaking": "Synolakis",
    "hughes_nonbreaking": "Hughes",
    "synolakis_breaking": "Synolakis 1:20 fit",
    "hughes_breaking": "Hughes breaking",
}


def _rows_table(header: list[str], rows: list[list[str]]) -> str:
    def cell(text: str) -> str:
        return text.replace("|", "\\|")  # a literal bar, not a column

    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _dp(value) -> str:
    return "-" if value in (None, "") else (f"{value:g} m" if isinstance(value, (int, float)) else str(value))


def validation_table(results: Path) -> str:
    rows = json.loads((results / "validation.json").read_text())["rows"]

    def rank(key: str):
        prefix = next((i for i, p in enumerate(ORDER) if key.startswith(p)), len(ORDER))
        number = re.search(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?", rows[key]["case"] or "")
        return (prefix, float(number.group()) if number else 0.0, key)

    groups: dict[str, list[dict]] = {}
    for key in sorted(rows, key=rank):
        groups.setdefault(rows[key]["group"], []).append(rows[key])
    body = []
    for group, members in groups.items():
        references = list(dict.fromkeys(m["reference"] for m in members))
        if len(members) == 1 or not any(m["case"] for m in members):
            result = "; ".join(m["result"] for m in members)
        else:
            result = "; ".join(f"{m['case']}: {m['result']}" for m in members)
        failed = [m for m in members if not m["passed"]]
        tolerance = "; ".join(dict.fromkeys(m["tolerance"] for m in members if m["tolerance"]))
        status = "pass" if not failed else "**fail**"
        if failed and len(members) > 1:
            status += " (all)" if len(failed) == len(members) else " (" + ", ".join(m["case"] for m in failed) + ")"
        if tolerance:
            status += f", tolerance {tolerance}"
        dps = list(dict.fromkeys(_dp(m["dp"]) for m in members))
        body.append([group, "; ".join(references), result, ", ".join(dps), status])
    dates = sorted(m["date"][:10] for m in rows.values())
    table = _rows_table(["check", "reference", "result", "dp", "status"], body)
    when = f"on {dates[0]}" if dates[0] == dates[-1] else f"between {dates[0]} and {dates[-1]}"
    return table + f"\n\n{len(rows)} measurements recorded by `pytest --record-validation` {when} (float64, CPU)."


def _pct(x: float | None) -> str:
    return "" if x is None else f"{100 * x:+.1f} %"


def resolution_table(results: Path) -> str:
    runs = [r for r in json.loads((results / "runup_resolution.json").read_text())["runs"] if r["status"] == "ok"]
    order = {"paddle": 0, "profile": 1}
    runs.sort(key=lambda r: (-r["h_over_dp"], order.get(r["generation"], 2), r["dtype"] != "float64", -r["dp"]))
    body = []
    for r in runs:
        same = [s for s in runs if series_key(s) == series_key(r)]
        finer = [s for s in same if s["dp"] < r["dp"]]
        next_finer = max(finer, key=lambda s: s["dp"]) if finer else None
        finest = min(same, key=lambda s: s["dp"])
        rel = None if next_finer is None else r["runup_over_h0"] / next_finer["runup_over_h0"] - 1
        rel_finest = None if finest is r else r["runup_over_h0"] / finest["runup_over_h0"] - 1
        body.append(
            [
                r["generation"],
                r["dtype"],
                f"{r['h_over_dp']:g}",
                f"{r['dp']:g}",
                f"{r['n_fluid'] + r['n_boundary']:,}",
                f"{r['steps']:,}",
                f"{r['wall_s']:.0f}",
                f"{r['runup_over_h0']:.3f}",
                _pct(rel) or "-",
                (_pct(rel_finest) + f" (of {finest['dp']:g})") if rel_finest is not None else "-",
                f"{r['mean_ppe_residual']:.1e}",
            ]
        )
    header = ["start", "dtype", "h / dp", "dp [m]", "particles", "steps", "wall s", "R/h0", "vs next finer"]
    return (
        _rows_table([*header, "vs finest", "mean PPE residual"], body) + "\n\n" + "\n".join(_resolution_findings(runs))
    )


def _resolution_findings(runs: list[dict]) -> list[str]:
    """The choices the table answers, as sentences: which dp is within 2 % and 5 % of the finest run, and the
    float32 / profile-start ratios at equal dp and h / dp."""
    lines = []
    for series in dict.fromkeys(series_key(r) for r in runs):
        generation, dtype, h_over_dp = series
        same = sorted((r for r in runs if series_key(r) == series), key=lambda r: -r["dp"])
        finest = same[-1]
        if len(same) < 2:
            continue
        parts = []
        for tol in (0.02, 0.05):
            # the coarsest spacing from which every finer run is within tol of the finest
            coarsest = None
            for r in reversed(same[:-1]):
                if abs(r["runup_over_h0"] / finest["runup_over_h0"] - 1) > tol:
                    break
                coarsest = r
            if coarsest is not None:
                parts.append(
                    f"within {100 * tol:.0f} % at dp <= {coarsest['dp']:g} m (there "
                    f"{coarsest['n_fluid'] + coarsest['n_boundary']:,} particles, {coarsest['wall_s']:.0f} s)"
                )
            else:
                parts.append(f"no coarser run within {100 * tol:.0f} %")
        lines.append(
            f"- **{generation}, {dtype}, h = {h_over_dp:g} dp**: against the finest run (dp = {finest['dp']:g} m, "
            f"{finest['wall_s']:.0f} s): " + "; ".join(parts) + "."
        )

    def pair(a: dict, b: dict) -> str:
        return f"R x {a['runup_over_h0'] / b['runup_over_h0']:.3f}, wall time x {a['wall_s'] / b['wall_s']:.2f}"

    by = {(*series_key(r), r["dp"]): r for r in runs}
    for (generation, dtype, h, dp), r in sorted(by.items(), key=lambda kv: (-kv[0][2], kv[0][0], -kv[0][3])):
        if dtype == "float32" and (generation, "float64", h, dp) in by:
            lines.append(
                f"- float32 / float64, {generation}, h = {h:g} dp, dp = {dp:g} m: "
                f"{pair(r, by[(generation, 'float64', h, dp)])}."
            )
    for (generation, dtype, h, dp), r in sorted(by.items(), key=lambda kv: (-kv[0][2], kv[0][1], -kv[0][3])):
        if generation == "profile" and ("paddle", dtype, h, dp) in by:
            lines.append(
                f"- profile / paddle start, {dtype}, h = {h:g} dp, dp = {dp:g} m: {pair(r, by[('paddle', dtype, h, dp)])}."
            )
    return lines


def laws_table(results: Path) -> str:
    data = json.loads((results / "runup_laws.json").read_text())
    body = []
    for c in data["cases"]:
        laws = c.get("laws_runup_over_h0") or {}
        if c["status"] != "ok" and (c.get("runup_over_h0") is None or not laws):
            body.append([c["case"], "-", "-", "-", c["status"], "-", "-", "-"])
            continue
        slope = "steep 1:2.08" if c["scene"].startswith("steep") else "mild 1:20"
        regime = " (breaks)" if c["breaking_expected"] else ""
        # A run that stopped keeps its runup up to the last good frame; the row says so.
        runup = f"{c['runup_over_h0']:.3f}"
        if c["status"] != "ok":
            runup += f" at {c['runup_time_s']:.2f} s, before the run stopped: {c['status']}"
        body.append(
            [
                f"{slope}, H/h0 = {c['H_over_h0']:g}{regime}",
                f"{c['n_fluid']:,}",
                f"{c['steps']:,}",
                f"{c['wall_s']:.0f}",
                runup,
                " / ".join(LAW_LABELS.get(k, k) for k in laws),
                " / ".join(f"{v:.3f}" for v in laws.values()),
                " / ".join(f"{100 * c['error_vs_law'][k]:+.1f}" for k in laws) + " %",
            ]
        )
    header = ["case", "particles (fluid)", "steps", "wall s", "R/h0 simulated", "law", "R/h0 law", "error"]
    return _rows_table(header, body) + f"\n\ndp = {data['settings']['dp']:g} m, paddle start."


SERIES_LABELS = {"beach": "beach, H/h0 = {:g}", "layer": "layer Lb = {:.2f} m"}


def _series_key(series: str) -> tuple[int, float]:
    kind, _, value = series.partition(":")
    return (0 if kind == "beach" else 1, float(value))


def sweep_table(results: Path) -> str:
    points = json.loads((results / "permeability_sweep.json").read_text())
    fits = json.loads((results / "permeability_law_fit.json").read_text())
    weights = {p["drag_weight"] for p in points if p["series"] != "solid"}
    dps = {p["dp"] for p in points}
    if len(weights) != 1 or len(dps) != 1:
        raise ValueError(f"permeability_sweep.json mixes drag weights {weights} or spacings {dps}: one table each")
    (weight,), (dp,) = weights, dps
    series = sorted({p["series"] for p in points if p["series"] != "solid"}, key=_series_key)
    kps = sorted({p["permeability"] for p in points if p["series"] != "solid"})
    cell: dict[tuple[str, float], str] = {}
    for p in points:
        if p["series"] == "solid":
            continue
        if p["status"] != "ok":
            cell[(p["series"], p["permeability"])] = "stopped: " + p["status"]
        else:
            ratio = p["runup_ratio"]
            text = f"{p['runup_over_h0']:.3f} / {ratio:.2f}" if ratio is not None else f"{p['runup_over_h0']:.3f}"
            cell[(p["series"], p["permeability"])] = text + f" ({p['wall_s']:.0f} s)"
    body = [[f"{kp:.2e}", *(cell.get((s, kp), "") for s in series)] for kp in kps]

    def falls(s: str) -> str:
        monotone = permeability_sweep.monotone(points, s, weight)
        if monotone is None:
            return "-"
        if monotone:
            return "yes"
        r = [p["runup_over_h0"] for p in permeability_sweep.series_points(points, s, weight)]
        return f"no (largest step up {100 * max(b / a - 1 for a, b in itertools.pairwise(r)):+.1f} %)"

    fit = {f["series"]: f for f in fits if f["drag_weight"] == weight and f["dp"] == dp}
    body.append(["falls with Kp", *(falls(s) for s in series)])
    for label, key, fmt in (("fit k1", "k1", ".3f"), ("fit k2", "k2", ".4f")):
        body.append(
            [label, *(f"{fit[s][key]:{fmt}} +- {fit[s][key + '_se']:{fmt}}" if s in fit else "" for s in series)]
        )
    body.append(["RMS log residual", *(f"{fit[s]['rms_log_residual']:.3f}" if s in fit else "" for s in series)])
    header = ["Kp [m^2]", *(SERIES_LABELS[s.partition(":")[0]].format(float(s.partition(":")[2])) for s in series)]
    solid = sorted((p for p in points if p["series"] == "solid"), key=lambda p: p["H_over_h0"])
    rs = ", ".join(
        f"R/h0 = {p['runup_over_h0']:.3f} at H/h0 = {p['H_over_h0']:g} (h = {p['h_over_dp']:g} dp)" for p in solid
    )
    fluid = sorted({p["n_fluid"] for p in points if p["series"] != "solid" and p["n_fluid"]})
    return _rows_table(header, body) + (
        f"\n\nEach cell is R/h0 / R/Rs (wall time). dp = {dp:g} m, drag weighting `{weight}`, "
        f"{fluid[0]:,} - {fluid[-1]:,} fluid particles; the solid slope at the same dp gives {rs}; the layers "
        "carry the H/h0 = 0.163 wave. Fit: R = k1 Rs (Kp / h0^2)^k2, least squares on ln(R / Rs)."
    )


BLOCKS: dict[str, Callable[[Path], str]] = {
    "validation": validation_table,
    "runup-resolution": resolution_table,
    "runup-laws": laws_table,
    "permeability-sweep": sweep_table,
}


def render(text: str, results: Path = RESULTS) -> str:
    """``text`` with every generated block rebuilt; a block whose source file is missing is left as it is."""

    def rebuild(match: re.Match) -> str:
        name = match.group("name")
        if name not in BLOCKS:
            raise KeyError(f"README block {name!r}: no generator (known: {', '.join(BLOCKS)})")
        try:
            body = BLOCKS[name](results)
        except FileNotFoundError:
            return match.group(0)
        return f"{match.group('start')}\n{body}\n{match.group('end')}"

    pattern = re.compile(
        r"(?P<start><!-- generated: (?P<name>[\w-]+) \(benchmarks/readme_tables\.py\) -->)\n(?:.*?\n)?"
        r"(?P<end><!-- end generated: (?P=name) -->)",
        re.S,
    )
    return pattern.sub(rebuild, text)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="only check; exit 1 if README.md is out of date")
    p.add_argument("--readme", type=Path, default=README)
    p.add_argument("--results", type=Path, default=RESULTS)
    args = p.parse_args()
    text = args.readme.read_text()
    new = render(text, args.results)
    if args.check:
        if new != text:
            print(f"{args.readme} is out of date: run python benchmarks/readme_tables.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        args.readme.write_text(new)
        print(f"updated {args.readme}")
    else:
        print(f"{args.readme} is up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
