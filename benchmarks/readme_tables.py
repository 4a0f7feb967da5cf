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
- ``runup-laws``: ``runup_laws.json`` (``benchmarks/runup_laws.py``).

Run::

    python benchmarks/readme_tables.py           # rewrite README.md in place
    python benchmarks/readme_tables.py --check   # exit 1 if README.md is not what the results give
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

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
    return table + (
        f"\n\n{len(rows)} measurements recorded by `pytest --record-validation` between {dates[0]} and "
        f"{dates[-1]} (float64, CPU)."
    )


def _pct(x: float | None) -> str:
    return "" if x is None else f"{100 * x:+.1f} %"


def resolution_table(results: Path) -> str:
    runs = [r for r in json.loads((results / "runup_resolution.json").read_text())["runs"] if r["status"] == "ok"]
    order = {"paddle": 0, "profile": 1}
    runs.sort(key=lambda r: (order.get(r["generation"], 2), r["dtype"] != "float64", -r["dp"]))
    body = []
    for r in runs:
        same = [s for s in runs if (s["generation"], s["dtype"]) == (r["generation"], r["dtype"])]
        finer = [s for s in same if s["dp"] < r["dp"]]
        next_finer = max(finer, key=lambda s: s["dp"]) if finer else None
        finest = min(same, key=lambda s: s["dp"])
        rel = None if next_finer is None else r["runup_over_h0"] / next_finer["runup_over_h0"] - 1
        rel_finest = None if finest is r else r["runup_over_h0"] / finest["runup_over_h0"] - 1
        body.append(
            [
                r["generation"],
                r["dtype"],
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
    header = ["start", "dtype", "dp [m]", "particles", "steps", "wall s", "R/h0", "vs next finer", "vs finest"]
    return _rows_table([*header, "mean PPE residual"], body)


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


BLOCKS: dict[str, Callable[[Path], str]] = {
    "validation": validation_table,
    "runup-resolution": resolution_table,
    "runup-laws": laws_table,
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
        r"(?P<start><!-- generated: (?P<name>[\w-]+) \(benchmarks/readme_tables\.py\) -->)\n.*?\n"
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
