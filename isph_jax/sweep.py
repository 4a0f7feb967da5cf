"""Parameter sweeps: a grid of scene overrides, run point by point, resumable, tabulated and fitted.

A sweep file is TOML::

    scene = "steep-porous-beach"        # built-in name or a scene file, relative to the sweep file
    [set]                               # fixed overrides for every point
    "numerics.dp" = 0.02
    [grid]                              # the Cartesian product of these lists, last key fastest
    "porous.permeability" = [1.21e-10, 3.02e-7, 1.21e-4]
    "wave.height_ratio" = [0.163, 0.25]
    [fit]                               # optional
    group_by = ["wave.height_ratio"]    # one permeable-runup law per group

Keys are the override keys of :func:`~isph_jax.scene.load_scene` (dotted or bare field names); unquoted
dotted keys (``numerics.dp = 0.02``) work too. Every point's scene is validated by :func:`load_sweep`
before anything runs.

Output directory ``DIR``:

- ``DIR/points/NNN-<slug>/``: one folder per point (``NNN`` its index in the grid, the slug its grid
  values), holding ``point.json`` (its overrides), ``scene.toml`` (its resolved scene), the run's outputs and
  ``summary.json``, written last.
- ``DIR/results.csv`` and ``DIR/results.json``: a row per point (:data:`COLUMNS` after the grid keys; status
  ``pending`` for points not run yet), rewritten atomically after every point.
- ``DIR/fit.json`` and ``DIR/fit.png``: the law R/Rs(Kp/h0^2) fitted per group by
  :func:`isph_jax.calibrate.fit_permeable_law`, when rows have a permeability and a runup ratio.

A rerun into the same ``DIR`` reuses every point whose ``summary.json`` says ``ok`` and whose
``scene.toml`` is the point's resolved scene; failed points are kept (rerun with ``retry_failed``); an
interrupted point (Ctrl-C, SIGTERM, a kill) continues from its checkpoint (``checkpoint.h5``) where it has
one, and is run again from an empty folder otherwise. A folder whose slug matches a point at
a new index (a grid extended with more values) is renamed to the new index and reused.

Backends
--------
- ``local`` (default): the points in turn in this process, each by :func:`isph_jax.simulate.run`: adaptive
  time steps, runup sampled every output frame (``run.output_interval``), ``particles.h5`` and the probe
  tables written into the point's folder.
- ``dask``: each point a task running the same :func:`run_point` on a dask.distributed worker (sharing the
  file system); the same rows as ``local``.
- ``batch``: vmapped batches where the layout allows. The points still to run are grouped by their resolved
  scene with the traced controls of :func:`isph_jax.differentiable.simulate` blanked (:data:`BATCH_FIELDS`:
  ``porous.permeability``, ``numerics.theta`` and, for paddle waves only, ``wave.height_ratio``; not
  ``porous.porosity``, which sets the porous lattice spacing dp/sqrt(Nw) and h, nor anything else that
  shapes the particle layout). Each group is one batch (a point that shares its layout with no other is a
  batch of one): :func:`~isph_jax.differentiable.prepare_run` on its first member's scene with
  ``t_end = run.t_end`` and ``dt = numerics.dt_max``, then one compiled
  :func:`~isph_jax.differentiable.simulate_batch` over the members' controls, then every member checked
  on its own by :func:`~isph_jax.differentiable.check` (a failed member does not fail the others) and its
  folder written as with the other backends (``point.json``, ``scene.toml``, ``summary.json`` last), but
  without ``particles.h5``, ``runup.csv`` or ``gauges.csv``: only the summary. Rows come from
  **fixed-step runs** (``time_stepping = "fixed"``, ``steps`` steps of ``dt``, a step above the natural
  CFL/force/viscous one fails the member: lower ``numerics.dt_max``) with the **runup sampled every step**
  on device (``runup_sampling = "every step"``), so they are not comparable bit-for-bit with ``local``
  or ``dask`` rows; ``wall_time_s`` is the batch's wall time (build, compile and run) over its members,
  ``batch_wall_time_s`` and ``batch_size`` the batch's. Use it where one compiled program for a whole
  series pays: a GPU running a permeability series (or wave heights, or thresholds) at once. On a CPU it
  is usually slower than ``local`` (measured: 0.63x its speed for 8 members on 2 cores). A permeability
  given by ``porous.grain_diameter`` is not batched (vary ``porous.permeability``), and a batch holds every
  member's particles at once (split a sweep whose batch does not fit in device memory). Resuming works as
  for the other backends: finished members are skipped and batches are formed from the points still to run.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io as _stdio
import itertools
import json
import re
import shutil
import sys
import time
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from . import checkpoint, io, simulate
from .scene import SceneError, load_scene, scene_to_toml

SWEEP_KEYS = ("fit", "grid", "scene", "set")
FIT_KEYS = ("group_by",)
BACKENDS = ("local", "dask", "batch")
BATCH_FIELDS = (("porous", "permeability"), ("numerics", "theta"), ("wave", "height_ratio"))
"""``(table, field)`` of the scene fields the members of one ``batch`` batch may differ in: traced controls of
:func:`isph_jax.differentiable.simulate` (``wave.height_ratio`` only where ``wave.generation = "paddle"``)."""
FIXED_STEP_NOTE = (
    "fixed-step run (backend batch, isph_jax.differentiable.simulate_batch): steps of dt, runup sampled every "
    "step on device; not comparable bit-for-bit with local or dask rows (adaptive steps, runup sampled every "
    "output frame); no particles.h5"
)
COLUMNS = (
    "status",
    "runup_m",
    "runup_over_h0",
    "runup_ratio",
    "solid_runup_over_h0",
    "permeability",
    "H_over_h0",
    "h0",
    "layer_offset",
    "dp",
    "steps",
    "wall_time_s",
    "max_ppe_residual",
)
"""Columns of the results table taken from each point's summary (None where absent), after the grid keys;
``folder`` (relative to the output directory) is the last column."""

MAX_SLUG = 120


class SweepError(SceneError):
    """An invalid sweep; ``str(error)`` has one line per problem, naming the field, the value and what is allowed."""


@dataclass(frozen=True)
class Point:
    """One grid point: its index, grid values, all overrides, folder name and resolved scene (TOML)."""

    index: int
    values: dict[str, Any]
    overrides: dict[str, Any]
    folder: str
    scene_toml: str

    @property
    def label(self) -> str:
        return ", ".join(f"{k} = {_text(v)}" for k, v in self.values.items())


@dataclass(frozen=True)
class Sweep:
    """A validated sweep (see :func:`load_sweep`)."""

    path: Path
    scene: str
    fixed: dict[str, Any]
    grid: dict[str, list]
    group_by: tuple[str, ...]
    points: tuple[Point, ...]


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns: a row per point (in grid order), the fits per group, the output directory."""

    rows: list[dict[str, Any]]
    fits: list[dict[str, Any]]
    out: Path

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"].startswith("failed")]


# --------------------------------------------------------------------------
# Loading


def _text(value: Any) -> str:
    """A grid value as text: shortest round-trip floats, lowercase booleans, lists comma-joined."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return ",".join(_text(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys: ``{"numerics": {"dp": 0.02}}`` -> ``{"numerics.dp": 0.02}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            out |= _flatten(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def slug(values: Mapping[str, Any]) -> str:
    """A stable, filesystem-safe name for grid values: ``permeability=3.02e-07_height_ratio=0.25``.

    Keys by their last dotted part (the full key where two share one); characters outside
    ``[A-Za-z0-9._=,+-]`` become ``-``; past :data:`MAX_SLUG` characters, cut and ended by a hash.
    """
    bare = [k.rpartition(".")[2] for k in values]
    names = [b if bare.count(b) == 1 else k for k, b in zip(values, bare, strict=True)]
    text = "_".join(f"{n}={_text(v)}" for n, v in zip(names, values.values(), strict=True))
    text = re.sub(r"[^A-Za-z0-9._=,+-]", "-", text)
    if len(text) > MAX_SLUG:
        text = text[: MAX_SLUG - 11] + "-" + hashlib.sha1(text.encode()).hexdigest()[:10]
    return text


def _table(raw: Mapping[str, Any], name: str, problems: list[str]) -> dict[str, Any]:
    value = raw.get(name, {})
    if not isinstance(value, Mapping):
        problems.append(f"{name} = {value!r}: expected a table [{name}]")
        return {}
    return _flatten(value)


def _scene_source(scene: str, base: Path) -> str:
    """The scene source for :func:`load_scene`: a built-in name, or a file path resolved against ``base``."""
    candidate = base / scene
    return str(candidate.resolve()) if scene.endswith(".toml") or candidate.is_file() else scene


def _grid_problems(grid: Mapping[str, Any], fixed: Mapping[str, Any], group_by: Any) -> list[str]:
    problems = []
    if not grid:
        problems.append("[grid] is missing or empty: give at least one key with a list of values, e.g. dp = [0.02]")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            problems.append(f"grid {key!r} = {values!r}: expected a non-empty list of values")
        if key in fixed:
            problems.append(f"{key!r} is in both [set] and [grid]: give it in one of them")
    if not isinstance(group_by, list) or not all(isinstance(k, str) for k in group_by):
        problems.append(f"fit.group_by = {group_by!r}: expected a list of [grid] keys")
    else:
        problems += [
            f"fit.group_by: {k!r} is not a [grid] key; allowed: {', '.join(map(repr, grid)) or 'none'}"
            for k in group_by
            if k not in grid
        ]
    return problems


def _points(source: str, fixed: dict[str, Any], grid: dict[str, list]) -> tuple[Point, ...]:
    """Every grid point with its resolved scene; raise SweepError naming each invalid point and duplicate."""
    combos = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    width = max(3, len(str(len(combos) - 1)))
    points, errors = [], {}
    for index, values in enumerate(combos):
        overrides = fixed | values
        try:
            scene_toml = scene_to_toml(load_scene(source, overrides))
        except SceneError as err:
            scene_toml = ""
            errors[index] = err.problems
        points.append(Point(index, values, overrides, f"{index:0{width}d}-{slug(values)}", scene_toml))
    first = next(iter(errors.values()), ())
    common = (
        [line for line in first if all(line in e for e in errors.values())] if len(errors) == len(points) > 1 else []
    )
    problems = [f"every point: {line}" for line in common]
    for index, lines in errors.items():
        problems += [f"point {index} ({points[index].label}): {line}" for line in lines if line not in common]
    if problems:
        raise SweepError(problems)
    scenes: dict[str, Point] = {}
    slugs: dict[str, Point] = {}
    for p in points:
        same = scenes.setdefault(p.scene_toml, p)
        if same is not p:
            problems.append(f"point {p.index} ({p.label}) is the same scene as point {same.index} ({same.label})")
        same = slugs.setdefault(p.folder.partition("-")[2], p)
        if same is not p:
            problems.append(
                f"point {p.index} ({p.label}) has the folder name slug of point {same.index} ({same.label})"
            )
    if problems:
        raise SweepError(problems)
    return tuple(points)


def load_sweep(path: str | Path) -> Sweep:
    """Read and completely validate a sweep file (module docstring), every point's scene included.

    Raises SweepError listing every problem: unreadable or invalid TOML, unknown keys, a missing scene,
    grid values that are not non-empty lists, invalid points (the scene's problems prefixed by the point's
    values; problems every point has, once) and duplicate points.
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SweepError(f"cannot read sweep file '{path}': {err.strerror or err}") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"sweep file '{path}' is not valid TOML: {err}") from None
    problems = [
        f"unknown key {k!r} in sweep file '{path}'; allowed: {', '.join(SWEEP_KEYS)}"
        for k in raw
        if k not in SWEEP_KEYS
    ]
    if "scene" not in raw:
        problems.append("missing key 'scene': a built-in scene name or a scene file path relative to the sweep file")
    elif not isinstance(raw["scene"], str):
        problems.append(f"scene = {raw['scene']!r}: expected a string, a built-in scene name or a scene file path")
    fixed, grid, fit = (_table(raw, name, problems) for name in ("set", "grid", "fit"))
    problems += [f"unknown key fit.{k}; allowed: {', '.join(FIT_KEYS)}" for k in fit if k not in FIT_KEYS]
    group_by = fit.get("group_by", [])
    problems += _grid_problems(grid, fixed, group_by)
    if problems:
        raise SweepError(problems)
    source = _scene_source(raw["scene"], path.parent)
    return Sweep(path, source, fixed, grid, tuple(group_by), _points(source, fixed, grid))


# --------------------------------------------------------------------------
# Running one point


def run_point(point: Point, folder: str | Path) -> dict[str, Any]:
    """Run ``point`` into an emptied ``folder`` and return its summary (also in ``folder/summary.json``).

    A failure of the run (a :class:`~isph_jax.simulate.SimulationError` or any other exception) gives a
    summary whose status starts ``failed:``; an interrupt propagates (with a checkpoint written by a SIGINT or
    SIGTERM). A folder holding an interrupted run of the same scene with a checkpoint is continued, not emptied.
    """
    folder = Path(folder)
    resume = resumable(point, folder)
    scene = load_scene(tomllib.loads(point.scene_toml)) if resume else start_folder(point, folder)
    try:
        summary = simulate.run(scene, out=folder, progress=False, keep_frames=False, resume=resume).summary
    except simulate.SimulationError as err:
        summary = err.summary
    except Exception as err:
        summary = {"status": f"failed: {type(err).__name__}: {err}"}
    io.write_json(folder / "summary.json", summary)
    return summary


def start_folder(point: Point, folder: Path):
    """Empty ``folder``, write the point's ``point.json`` and ``scene.toml`` and return its scene."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    io.write_json(folder / "point.json", {"index": point.index, "grid": point.values, "overrides": point.overrides})
    with io.atomic_path(folder / "scene.toml") as tmp:
        tmp.write_text(point.scene_toml)
    return load_scene(tomllib.loads(point.scene_toml))


def resumable(point: Point, folder: Path) -> bool:
    """Whether ``folder`` holds an unfinished run of ``point``'s scene with a checkpoint to continue."""
    try:
        stored = tomllib.loads((folder / "scene.toml").read_text())
        status = (
            json.loads((folder / "summary.json").read_text()).get("status")
            if (folder / "summary.json").exists()
            else None
        )
    except (OSError, ValueError):
        return False
    return (
        status in (None, "running", "interrupted")
        and stored == tomllib.loads(point.scene_toml)
        and checkpoint.exists(folder)
    )


def stored_summary(point: Point, folder: Path) -> dict[str, Any] | None:
    """The summary a finished run of ``point`` left in ``folder``, or None (absent, unreadable, or another scene)."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
        stored = tomllib.loads((folder / "scene.toml").read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(summary, dict) and isinstance(summary.get("status"), str)
    return summary if ok and stored == tomllib.loads(point.scene_toml) else None


def _adopt(points_dir: Path, point: Point) -> None:
    """Rename a folder of the same slug at another index (the grid grew) to the point's folder."""
    target = points_dir / point.folder
    if target.exists() or not points_dir.is_dir():
        return
    tail = point.folder.partition("-")[2]
    moved = [d for d in points_dir.iterdir() if d.is_dir() and d.name.partition("-")[2] == tail]
    if len(moved) == 1:
        moved[0].rename(target)


# --------------------------------------------------------------------------
# Table


def row_of(point: Point, summary: Mapping[str, Any]) -> dict[str, Any]:
    """The table row of a point: grid values, :data:`COLUMNS` from its summary (else a grid key of that name),
    its folder."""
    columns = {c: summary.get(c, point.values.get(c)) for c in COLUMNS}
    return point.values | columns | {"folder": f"points/{point.folder}"}


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.9g}"
    return json.dumps(value) if isinstance(value, list) else str(value)


def write_table(out: Path, sweep: Sweep, rows: list[dict[str, Any]]) -> None:
    """``results.csv`` and ``results.json`` (rows in grid order), each written atomically."""
    header = list(rows[0])
    text = _stdio.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([_cell(r.get(c)) for c in header] for r in rows)
    with io.atomic_path(out / "results.csv") as tmp:
        tmp.write_text(text.getvalue())
    io.write_json(
        out / "results.json",
        {"sweep": str(sweep.path), "scene": sweep.scene, "set": sweep.fixed, "grid": sweep.grid, "rows": rows},
    )


def format_table(rows: list[dict[str, Any]], grid: Iterable[str]) -> str:
    """The table as aligned text: point, grid values, R, R/h0, R/Rs, wall time and status."""

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    keys = list(grid)
    head = ["#", *[k.rpartition(".")[2] for k in keys], "R [m]", "R/h0", "R/Rs", "wall [s]", "status"]
    body = [
        [
            str(i),
            *[_text(r[k]) for k in keys],
            num(r["runup_m"], ".4f"),
            num(r["runup_over_h0"], ".3f"),
            num(r["runup_ratio"], ".3f"),
            num(r["wall_time_s"], ".1f"),
            r["status"],
        ]
        for i, r in enumerate(rows)
    ]
    widths = [max(len(line[j]) for line in [head, *body]) for j in range(len(head))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in [head, *body]
    )


# --------------------------------------------------------------------------
# Fit


def _fit_inputs(rows: Iterable[Mapping[str, Any]]) -> tuple[list[float], list[float], list[float], list[float]]:
    """``(Kp, R, Rs, h0)`` of rows: R = runup_ratio Rs, Rs = solid_runup_over_h0 h0."""
    rows = list(rows)
    rs = [r["solid_runup_over_h0"] * r["h0"] for r in rows]
    return (
        [r["permeability"] for r in rows],
        [r["runup_ratio"] * s for r, s in zip(rows, rs, strict=True)],
        rs,
        [r["h0"] for r in rows],
    )


def fit_rows(rows: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows a law can be fitted to: status ok, with a permeability and a runup ratio."""
    return [r for r in rows if r["status"] == "ok" and r["permeability"] is not None and r["runup_ratio"] is not None]


def groups_of(rows: Iterable[Mapping[str, Any]], group_by: Iterable[str]) -> list[tuple[dict, list]]:
    """``(group values, rows)`` per distinct value of the ``group_by`` keys, in order of first appearance."""
    keys = list(group_by)
    groups: list[tuple[dict, list]] = []
    for r in rows:
        values = {k: r[k] for k in keys}
        match = next((g for g in groups if g[0] == values), None)
        if match is None:
            groups.append((values, [r]))
        else:
            match[1].append(r)
    return groups


def fit_groups(rows: Iterable[Mapping[str, Any]], group_by: Iterable[str]) -> list[tuple[dict, list, Any]]:
    """``(group values, rows, LawFit or the error text)`` per group of :func:`fit_rows`, by
    :func:`~isph_jax.calibrate.fit_permeable_law`."""
    from .calibrate import fit_permeable_law

    fitted = []
    for values, members in groups_of(fit_rows(rows), group_by):
        try:
            law = fit_permeable_law(*_fit_inputs(members))
        except ValueError as err:
            law = str(err)
        fitted.append((values, members, law))
    return fitted


def fit_entry(values: Mapping[str, Any], members: list[Mapping[str, Any]], law: Any) -> dict[str, Any]:
    """The ``fit.json`` entry of a group: its values, the folders fitted, ``LawFit.as_dict()`` or ``error``."""
    entry = {"group": dict(values), "folders": [m["folder"] for m in members]}
    return entry | ({"error": law} if isinstance(law, str) else law.as_dict())


def _group_label(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k.rpartition('.')[2]} = {_text(v)}" for k, v in values.items()) or "all points"


def format_fits(fits: Iterable[Mapping[str, Any]]) -> str:
    """One line per fitted group: k1, k2 with standard errors (``nan`` where None), RMS log residual, points."""

    def g(v, fmt):
        return format(float("nan") if v is None else v, fmt)

    lines = []
    for f in fits:
        if "error" in f:
            lines.append(f"fit {_group_label(f['group'])}: not fitted: {f['error']}")
        else:
            lines.append(
                f"fit {_group_label(f['group'])}: k1 = {g(f['k1'], '.4g')} +- {g(f['k1_se'], '.2g')}, "
                f"k2 = {g(f['k2'], '.4g')} +- {g(f['k2_se'], '.2g')}, RMS log residual "
                f"{g(f['rms_log_residual'], '.3g')} ({f['n']} points, {f['method']})"
            )
    return "\n".join(lines)


def plot_fits(path: Path, fitted: list[tuple[dict, list, Any]]) -> None:
    """Log-log R/Rs against Kp/h0^2 per group (:func:`fit_groups`): points and fitted line, as a PNG."""
    from . import plot

    plot.save(plot.fits_figure(fitted, _fit_inputs, _group_label), path, dpi=120)


# --------------------------------------------------------------------------
# Backends


def _run_local(todo: list[Point], points_dir: Path, on_result: Callable[[Point, dict], None], **_) -> None:
    for point in todo:
        on_result(point, run_point(point, points_dir / point.folder))


def _dask():
    try:
        from dask import distributed
    except ImportError:
        raise SweepError(
            "backend 'dask' needs dask.distributed, which is not installed: pip install 'isph-jax[dask]'"
        ) from None
    return distributed


def _run_dask(
    todo: list[Point], points_dir: Path, on_result: Callable[[Point, dict], None], scheduler: str | None, workers: int
) -> None:
    """Each point a task running :func:`run_point` on a worker (sharing the file system); results as they come."""
    distributed = _dask()
    points_dir = points_dir.resolve()
    cluster = (
        distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        if scheduler is None
        else contextlib.nullcontext(scheduler)
    )
    with cluster as address, distributed.Client(address) as client:
        futures = {client.submit(run_point, p, str(points_dir / p.folder), pure=False): p for p in todo}
        for future in distributed.as_completed(futures):
            try:
                summary = future.result()
            except Exception as err:
                summary = {"status": f"failed: {type(err).__name__} on the dask worker: {err}"}
            on_result(futures[future], summary)


def batch_key(point: Point) -> str:
    """The point's resolved scene with :data:`BATCH_FIELDS` blanked, as canonical JSON: points of one key
    share the particle layout, the steps and the compiled program, and differ only in traced controls."""
    scene = tomllib.loads(point.scene_toml)
    for table, field in BATCH_FIELDS:
        section = scene.get(table)
        if not isinstance(section, dict) or field not in section:
            continue
        if table == "wave" and section.get("generation") != "paddle":
            continue  # a wave laid out from its profile: H/h0 shapes the particles
        section[field] = None
    return json.dumps(scene, sort_keys=True, default=str)


def batches(points: Iterable[Point]) -> list[list[Point]]:
    """``points`` grouped by :func:`batch_key`, groups in order of their first point, points in grid order."""
    groups: dict[str, list[Point]] = {}
    for p in points:
        groups.setdefault(batch_key(p), []).append(p)
    return list(groups.values())


def _batch_summary(scene, layout, run, out, k: int) -> dict[str, Any]:
    """The summary of member ``k`` of a batch (host outputs ``out`` of the whole batch), status included."""
    import jax

    from . import differentiable
    from .scene import smoothing_length

    member = jax.tree_util.tree_map(lambda a: a[k], out)
    summary: dict[str, Any] = {
        "scene": scene.name,
        "family": scene.family,
        "status": "ok",
        "backend": "batch",
        "time_stepping": "fixed",
        "runup_sampling": "every step",
        "note": FIXED_STEP_NOTE,
        "n_fluid": layout.n_fluid,
        "n_boundary": layout.n_boundary,
        "geometry_built": layout.built or {},
        "dp": scene.numerics.dp,
        "h": smoothing_length(scene),
        "dtype": scene.dtype,
        "t_end": run.t_end,
        "device": str(jax.devices()[0]),
    }
    summary |= simulate.wave_summary(scene, layout)
    summary |= simulate.porous_summary(scene, layout)
    try:
        differentiable.check(run, member)
    except simulate.SimulationError as err:
        summary["status"] = f"failed: {err}"
        summary["problems"] = err.summary.get("problems", [])
        if float(member.dt_ratio) > 1.0:
            summary["hint"] = "the batch backend steps by numerics.dt_max: lower it"
    step = int(member.runup_step)
    if run.beach is not None:
        h0 = summary.get("h0") or layout.still_depth
        reached = step >= 0
        summary["runup_m"] = float(member.runup) if reached else None
        summary["runup_over_h0"] = float(member.runup) / h0 if reached else None
        summary["runup_time_s"] = step * run.dt if reached else None
        summary["runup_step"] = step
        summary["smooth_runup_m"] = float(member.smooth_runup)
    summary |= {
        "steps": run.n_steps,
        "dt": run.dt,
        "chunk": run.chunk,
        "max_ppe_residual": float(member.max_residual),
        "dt_ratio": float(member.dt_ratio),
        "kinetic_energy_J_per_m": float(member.kinetic_energy),
        "failed_step": int(member.first_failure) if int(member.first_failure) >= 0 else None,
        "neighbour_capacity": run.config.neighbours.capacity,
    }
    if summary["status"] == "ok":
        reference = simulate.solid_runup_reference(scene, summary)
        if reference is not None and summary.get("runup_over_h0") is not None:
            summary["solid_runup_over_h0"], summary["runup_ratio_reference"] = reference
            summary["runup_ratio"] = summary["runup_over_h0"] / reference[0]
    return summary


def run_batch(members: list[Point], points_dir: Path) -> list[dict[str, Any]]:
    """Run ``members`` (points of one :func:`batch_key`) as one vmapped fixed-step batch; their summaries.

    Each member's folder is emptied and gets ``point.json`` and ``scene.toml`` first and ``summary.json``
    (atomically) once the batch is done; an exception of the whole batch (building, compiling, running)
    fails every member with its text, an interrupt propagates and leaves no summary.
    """
    import jax
    import jax.numpy as jnp

    from . import differentiable

    scenes = [start_folder(p, points_dir / p.folder) for p in members]
    first = scenes[0]
    start = time.perf_counter()
    try:
        run = differentiable.prepare_run(first, t_end=first.run.t_end, dt=first.numerics.dt_max)
        each = [differentiable.controls_of(s) for s in scenes]
        controls = differentiable.Controls(
            *(None if values[0] is None else jnp.stack(values) for values in zip(*each, strict=True))
        )
        built = time.perf_counter()
        # Compiled once per run structure (and reused by later batches of the same structure).
        out = jax.device_get(differentiable.simulate_batch(run, controls)._replace(state=None))
    except Exception as err:
        wall = time.perf_counter() - start
        failed = {
            "status": f"failed: {type(err).__name__}: {err}",
            "backend": "batch",
            "batch_size": len(members),
            "batch_wall_time_s": wall,
        }
        summaries = [dict(failed) for _ in members]
    else:
        wall = time.perf_counter() - start
        summaries = [_batch_summary(s, run.layout, run, out, k) for k, s in enumerate(scenes)]
        for k, summary in enumerate(summaries):
            summary |= {
                "wall_time_s": wall / len(members),
                "batch_wall_time_s": wall,
                "batch_prepare_time_s": built - start,
                "batch_size": len(members),
                "batch_member": k,
                "batch_folders": [p.folder for p in members],
            }
    for p, summary in zip(members, summaries, strict=True):
        io.write_json(points_dir / p.folder / "summary.json", summary)
    return summaries


def _run_batch(todo: list[Point], points_dir: Path, on_result: Callable[[Point, dict], None], **_) -> None:
    for members in batches(todo):
        for p, summary in zip(members, run_batch(members, points_dir), strict=True):
            on_result(p, summary)


# --------------------------------------------------------------------------
# The sweep


def _progress_line(point: Point, total: int, summary: Mapping[str, Any], note: str) -> str:
    status = summary.get("status", "?")
    parts = [f"[{point.index + 1}/{total}] {point.label}: {note or status}"]
    if summary.get("runup_m") is not None:
        parts.append(f"R = {summary['runup_m']:.4f} m, R/h0 = {summary['runup_over_h0']:.3f}")
        if summary.get("runup_ratio") is not None:
            parts.append(f"R/Rs = {summary['runup_ratio']:.3f}")
    if summary.get("wall_time_s") is not None:
        parts.append(f"{summary['wall_time_s']:.1f} s")
    return ", ".join(parts)


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    backend: str = "local",
    scheduler: str | None = None,
    workers: int = 2,
    retry_failed: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> SweepResult:
    """Run every point of ``sweep`` not already done into ``out`` (module docstring for the layout).

    ``backend`` ``local`` runs the points in turn in this process; ``dask`` submits each to a
    dask.distributed scheduler at ``scheduler``, or to a local cluster of ``workers`` processes when None;
    ``batch`` runs the points that differ only in traced controls as vmapped fixed-step batches in this
    process (module docstring: for a GPU; rows from fixed-step runs, no ``particles.h5``).
    Progress lines (one per point, then a summary) go to ``stream`` (default stderr) when ``progress``.
    An interrupt leaves the table of the points finished so far; a rerun resumes.
    """
    if backend not in BACKENDS:
        raise SweepError(f"backend = {backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend == "dask":
        _dask()
    elif scheduler is not None:
        raise SweepError(f"scheduler = {scheduler!r}: only for backend 'dask'")
    if workers < 1:
        raise SweepError(f"workers = {workers}: must be >= 1")
    stream = stream or sys.stderr
    out = Path(out)
    points_dir = out / "points"
    points_dir.mkdir(parents=True, exist_ok=True)
    total = len(sweep.points)
    counts = {"reused": 0, "ran": 0}

    def say(line: str) -> None:
        if progress:
            print(line, file=stream, flush=True)

    rows = [row_of(p, {"status": "pending"}) for p in sweep.points]
    todo = []
    for p in sweep.points:
        _adopt(points_dir, p)
        stored = stored_summary(p, points_dir / p.folder)
        unfinished = stored is not None and stored.get("status") in ("running", "interrupted")
        if stored is None or unfinished or (retry_failed and stored.get("status") != "ok"):
            todo.append(p)
            continue
        rows[p.index] = row_of(p, stored)
        counts["reused"] += 1
        done = stored.get("status") == "ok"
        note = "skipped (done)" if done else f"{stored.get('status')} (kept; retry_failed / --retry-failed reruns it)"
        say(_progress_line(p, total, stored, note))
    write_table(out, sweep, rows)

    def on_result(point: Point, summary: dict) -> None:
        rows[point.index] = row_of(point, summary)
        counts["ran"] += 1
        write_table(out, sweep, rows)
        say(_progress_line(point, total, summary, ""))

    if todo:
        runner = {"local": _run_local, "dask": _run_dask, "batch": _run_batch}[backend]
        runner(todo, points_dir, on_result, scheduler=scheduler, workers=workers)
    fitted = fit_groups(rows, sweep.group_by) if fit_rows(rows) else []
    fits = [fit_entry(*f) for f in fitted]
    if fits:
        io.write_json(out / "fit.json", {"group_by": list(sweep.group_by), "groups": fits})
        plot_fits(out / "fit.png", fitted)
    n_failed = sum(r["status"].startswith("failed") for r in rows)
    say(
        f"sweep: {total} points, {total - n_failed} ok, {n_failed} failed ({counts['ran']} run, "
        f"{counts['reused']} reused); table in {out / 'results.csv'}" + (f", fit in {out / 'fit.json'}" if fits else "")
    )
    return SweepResult(rows, fits, out)
