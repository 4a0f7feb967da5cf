"""Figures of runs and sweeps (matplotlib, no global pyplot state).

Every function returns a :class:`matplotlib.figure.Figure` (which a notebook
displays) and :func:`save` writes one to PNG, PDF or SVG atomically:

- :func:`frame_figure`: the particles of one frame coloured by ``pressure``
  [Pa], ``speed`` (velocity magnitude) [m/s], ``porosity`` (Nw) or ``kind``,
  with the boundary particles, the outline of the porous regions and the
  still-water line, equal aspect and, for flumes, zoomed to the beach;
- :func:`runup_figure`: the runup time series with its maximum and the runup
  laws' predictions; :func:`gauges_figure`: the wave gauges' series;
- :func:`sweep_figure`: runup against permeability (log axes) for a sweep
  directory, with the solid-slope runup as reference;
  :func:`fits_figure`: R/Rs against Kp/h0^2 with the fitted laws;
- :func:`animate`: an animated GIF of a run's frames.
"""

from __future__ import annotations

import csv
import functools
import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .io import RunOutput, atomic_path, read_run
from .runup import LAW_NAMES
from .state import Kind

FIELDS = {
    "pressure": ("pressure [Pa]", "viridis"),
    "speed": ("velocity magnitude [m/s]", "plasma"),
    "porosity": ("apparent porosity Nw [-]", "cividis"),
    "kind": ("particle kind", "tab10"),
}
"""Fields a frame can be coloured by: colour-bar label (with units) and colour map."""
ZOOMS = ("auto", "beach", "water", "all")
FORMATS = ("png", "pdf", "svg")


class PlotError(ValueError):
    """A plot that cannot be drawn from the given output (names the option, its value and what is allowed)."""


def _figure(size=(9.0, 4.0)) -> Figure:
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf or svg), atomically."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise PlotError(f"output {path}: format {fmt!r} is not one of {', '.join(FORMATS)} (gif: animations only)")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight")
    return path


def _run(run: RunOutput | str | Path) -> RunOutput:
    return run if isinstance(run, RunOutput) else read_run(run)


@functools.lru_cache(maxsize=8)
def _geometry(scene_toml: str):
    """The scene and its initial layout (host arrays: outline of the porous regions, beach, still depth)."""
    import tomllib

    from .scene import load_scene
    from .scene.build import build_layout

    scene = load_scene(tomllib.loads(scene_toml))
    return scene, build_layout(scene)


def _still_level(layout) -> float | None:
    if layout.still_depth is not None:
        return layout.still_depth
    return (layout.built or {}).get("water_depth")


def frame_index(run: RunOutput, frame: int | None = None, time: float | None = None) -> int:
    """The index of ``frame`` (negative from the end; default the last) or of the frame nearest ``time`` [s]."""
    n = len(run)
    if time is not None:
        if frame is not None:
            raise PlotError("give a frame or a time, not both")
        return int(np.argmin(np.abs(run.times - time)))
    i = -1 if frame is None else int(frame)
    if not -n <= i < n:
        raise PlotError(
            f"frame = {i}: the run in {run.directory} has {n} frames (0..{n - 1}, or negative from the end)"
        )
    return i % n


def _limits(zoom: str, frame: dict, layout, h: float):
    """``((x0, x1), (z0, z1))`` of the view."""
    pos, fluid = frame["position"], frame["kind"] == Kind.FLUID
    (bx0, bx1), (bz0, bz1) = layout.bounds
    if zoom == "auto":
        zoom = "beach" if layout.beach is not None else "all"
    if zoom == "all":
        # Every particle (the container and the water), not the search grid's headroom above it.
        (x0, z0), (x1, z1) = pos.min(axis=0), pos.max(axis=0)
        pad = 2.0 * h
        return (float(x0) - pad, float(x1) + pad), (float(z0) - pad, float(z1) + pad)
    water = pos[fluid]
    if zoom == "beach":
        beach = layout.beach
        if beach is None:
            raise PlotError("zoom = 'beach': this scene has no beach; choose auto, water or all")
        x0 = max(bx0, beach.toe_x - 2.0 * beach.still_depth)
        x1 = min(bx1, max(float(water[:, 0].max()), beach.toe_x + beach.slope_cot * 2.0 * beach.still_depth))
        water = water[water[:, 0] >= x0]
    else:
        x0, x1 = float(water[:, 0].min()), float(water[:, 0].max())
    z1 = float(water[:, 1].max()) if len(water) else bz1
    pad = 4.0 * h
    return (x0 - pad, x1 + pad), (max(bz0, -pad), z1 + pad)


def _marker_area(ax, fig: Figure, xlim, dp: float) -> float:
    """Scatter marker area [pt^2] of a disc about ``dp`` across at the axes' scale."""
    width_in = ax.get_position().width * fig.get_figwidth()
    points_per_m = 72.0 * width_in / (xlim[1] - xlim[0])
    return max((0.95 * dp * points_per_m) ** 2, 0.3)


def frame_figure(
    run: RunOutput | str | Path,
    frame: int | None = None,
    time: float | None = None,
    field: str = "pressure",
    zoom: str = "auto",
    vmax: float | None = None,
    fig: Figure | None = None,
    limits=None,
) -> Figure:
    """One frame's particles coloured by ``field`` (see :data:`FIELDS`).

    ``zoom``: ``auto`` (the beach for flumes, else every particle),
    ``beach``, ``water`` (the fluid's bounding box) or ``all`` (every particle). ``vmax``
    fixes the colour scale's top and ``limits`` ``((x0, x1), (z0, z1))`` the
    view (an animation keeps both over its frames).
    """
    run = _run(run)
    if field not in FIELDS:
        raise PlotError(f"field = {field!r} is not one of {', '.join(FIELDS)}")
    if zoom not in ZOOMS:
        raise PlotError(f"zoom = {zoom!r} is not one of {', '.join(ZOOMS)}")
    i = frame_index(run, frame, time)
    data = run.frame(i)
    if field == "porosity" and "porosity" not in data:
        raise PlotError(
            f"field = 'porosity': the run in {run.directory} has no porous medium; choose pressure, speed or kind"
        )
    scene, layout = _geometry(run.scene_toml)
    dp, h = scene.numerics.dp, float(run.summary.get("h", scene.numerics.h_over_dp * scene.numerics.dp))
    xlim, zlim = limits if limits is not None else _limits(zoom, data, layout, h)
    stretch = vertical_exaggeration(xlim, zlim)
    if fig is None:
        fig = _figure((9.0, float(np.clip(9.0 * stretch * np.ptp(zlim) / np.ptp(xlim) + 1.4, 2.6, 7.0))))
    fig.clear()
    ax = fig.add_subplot()
    ax.set_xlim(*xlim)
    ax.set_ylim(*zlim)
    ax.set_aspect(stretch)
    size = _marker_area(ax, fig, xlim, dp)

    kind, pos = data["kind"], data["position"]
    fluid = kind == Kind.FLUID
    ax.scatter(*pos[kind == Kind.DUMMY].T, s=size, c="0.8", linewidths=0, label="dummy")
    ax.scatter(*pos[kind == Kind.WALL].T, s=size, c="0.35", linewidths=0, label="wall")
    label, cmap = FIELDS[field]
    if field == "kind":
        ax.scatter(*pos[fluid].T, s=size, c="tab:blue", linewidths=0, label="fluid")
        surface = fluid & data["free_surface"]
        ax.scatter(*pos[surface].T, s=size, c="tab:orange", linewidths=0, label="free surface")
        ax.legend(loc="upper left", fontsize=8, markerscale=max(1.0, 3.0 / np.sqrt(size)))
    else:
        values = {
            "pressure": data["pressure"],
            "speed": np.linalg.norm(data["velocity"], axis=1),
            "porosity": data.get("porosity"),
        }[field][fluid]
        top = vmax if vmax is not None else (float(values.max()) if len(values) else 1.0)
        low = float(values.min()) if field == "porosity" and len(values) else 0.0
        points = ax.scatter(*pos[fluid].T, s=size, c=values, cmap=cmap, vmin=low, vmax=max(top, low + 1e-12))
        points.set_linewidths(0)
        from mpl_toolkits.axes_grid1 import make_axes_locatable

        bar = make_axes_locatable(ax).append_axes("right", size="2.5%", pad=0.08)
        fig.colorbar(points, cax=bar, label=label)
    if layout.porous is not None:
        for k, poly in enumerate(layout.porous.polygons):
            closed = np.vstack([poly, poly[:1]])
            ax.plot(*closed.T, "-", color="saddlebrown", lw=1.2, label="porous medium" if k == 0 else None)
    level = _still_level(layout)
    if level is not None:
        ax.axhline(level, color="tab:blue", ls="--", lw=0.8, alpha=0.7)
        ax.annotate("SWL", (xlim[0], level), xytext=(3, 2), textcoords="offset points", fontsize=7, color="tab:blue")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    note = f"   (vertical scale x{stretch:g})" if stretch != 1 else ""
    ax.set_title(f"{scene.name}   t = {data['time']:.3f} s{note}", fontsize=10)
    return fig


def vertical_exaggeration(xlim, zlim, widest: float = 6.0) -> float:
    """1 (equal aspect) unless the view is more than ``widest`` times wider than tall (a mild slope):
    then the whole number that makes it about 3 times wider than tall."""
    ratio = np.ptp(xlim) / np.ptp(zlim)
    return 1.0 if ratio <= widest else float(max(2, round(ratio / 3.0)))


def _series_figure(run, name: str, why: str):
    """``(run, header, table, fig, ax)`` for a figure of ``DIR/<name>.csv``; ``why``: why a run may lack it."""
    run = _run(run)
    path = run.directory / f"{name}.csv"
    if not path.exists():
        raise PlotError(f"what = {name!r}: {run.directory} has no {name}.csv ({why})")
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    table = np.array([[float(v) for v in r] for r in rows[1:]], float).reshape(-1, len(rows[0]))
    fig = _figure((8.0, 4.0))
    return run, rows[0], table, fig, fig.add_subplot()


def runup_figure(run: RunOutput | str | Path) -> Figure:
    """Runup elevation against time, its maximum, and the solid-slope laws for the run's wave and slope."""
    run, _, table, fig, ax = _series_figure(run, "runup", "only flume scenes with a beach have one")
    s = run.summary
    ax.plot(table[:, 0], table[:, 1], "-", color="k", lw=1.2, label="simulated runup")
    h0 = s.get("h0")
    if s.get("runup_m") is not None:
        ax.plot([s["runup_time_s"]], [s["runup_m"]], "o", color="k")
        ax.annotate(
            f"R = {s['runup_m']:.4f} m (R/h0 = {s['runup_over_h0']:.3f})",
            (s["runup_time_s"], s["runup_m"]),
            xytext=(-6, -14),
            textcoords="offset points",
            ha="right",
            fontsize=8,
        )
    for k, (key, value) in enumerate((s.get("laws_runup_over_h0") or {}).items()):
        ax.axhline(value * h0, ls="--", lw=0.9, color=f"C{k}", label=f"{LAW_NAMES.get(key, key)}: {value:.3f} h0")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("runup (elevation above still water) [m]")
    title = f"{s.get('scene', '')}: H/h0 = {s['H_over_h0']:.3f}" if "H_over_h0" in s else s.get("scene", "")
    if "slope_cot" in s:
        title += f", slope 1:{s['slope_cot']:g}"
    if "permeability" in s:
        title += f", Kp = {s['permeability']:.3g} m$^2$ (laws: solid slope)"
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    return fig


def gauges_figure(run: RunOutput | str | Path) -> Figure:
    """Surface elevation against time at each wave gauge, with the target wave height."""
    run, header, table, fig, ax = _series_figure(run, "gauges", "the scene has no wave.gauges")
    for k, name in enumerate(header[1:]):
        ax.plot(table[:, 0], table[:, k + 1], "-", lw=1.0, label=name.replace("eta_m_at_", "gauge ") + " m")
    if "H" in run.summary:
        ax.axhline(run.summary["H"], color="k", ls="--", lw=0.8, label=f"target H = {run.summary['H']:.4f} m")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("surface elevation $\\eta$ [m]")
    ax.set_title(f"{run.summary.get('scene', '')}: wave gauges", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def sweep_figure(directory: str | Path) -> Figure:
    """Runup R/h0 of a sweep's finished points against a grid key, a line per group of the other grid keys.

    The x axis is the permeability Kp (log scale) when the grid varies it, else
    the first grid key; the solid-slope runup Rs/h0 of a group is drawn dashed
    where the points have one.
    """
    directory = Path(directory)
    path = directory / "results.json"
    if not path.exists():
        raise PlotError(f"what = 'sweep': {directory} has no results.json (is it a sweep output directory?)")
    data = json.loads(path.read_text())
    grid = list(data.get("grid") or {})
    if not grid:
        raise PlotError(f"what = 'sweep': the sweep in {directory} has no grid to plot against")
    x_key = "porous.permeability" if "porous.permeability" in grid else grid[0]
    rows = [r for r in data["rows"] if r.get("status") == "ok" and r.get("runup_over_h0") is not None]
    if not rows:
        raise PlotError(f"what = 'sweep': no point of {directory} has finished with a runup yet")
    keys = [k for k in grid if k != x_key]
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(k)) for k in keys), []).append(r)
    fig = _figure((7.5, 4.5))
    ax = fig.add_subplot()
    for k, (values, members) in enumerate(sorted(groups.items())):
        members.sort(key=lambda r: r[x_key])
        label = ", ".join(f"{key.rpartition('.')[2]} = {v}" for key, v in zip(keys, values, strict=True)) or "runs"
        ax.plot([r[x_key] for r in members], [r["runup_over_h0"] for r in members], "o-", color=f"C{k}", label=label)
        for value in sorted({r["solid_runup_over_h0"] for r in members if r.get("solid_runup_over_h0") is not None}):
            ax.axhline(value, color=f"C{k}", ls="--", lw=0.9, label=f"solid slope Rs/h0 = {value:.3f}")
    if x_key == "porous.permeability":
        ax.set_xscale("log")
        ax.set_xlabel("permeability Kp [m$^2$]")
    else:
        ax.set_xlabel(x_key)
    ax.set_ylabel("runup R / h0")
    ax.set_title(f"{directory.name}: runup against {x_key.rpartition('.')[2]}", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    return fig


def fits_figure(fitted, inputs, label) -> Figure:
    """Log-log R/Rs against Kp/h0^2 per group with the fitted law.

    ``fitted``: ``(group values, member rows, law or message)`` per group as
    :func:`isph_jax.sweep.fit_groups` gives them; ``inputs(members)`` returns
    ``(Kp, R, Rs, h0)`` arrays of a group's rows, ``label(values)`` a group's legend text.
    """
    from matplotlib.ticker import FormatStrFormatter

    fig = _figure((7.0, 4.5))
    ax = fig.add_subplot()
    for k, (values, members, law) in enumerate(fitted):
        kp, _, rs, h0 = (np.asarray(a, float) for a in inputs(members))
        x = kp / h0**2
        ax.loglog(x, [m["runup_ratio"] for m in members], "o", color=f"C{k}", label=label(values))
        if not isinstance(law, str):
            line = np.geomspace(x.min(), x.max(), 100)
            h, s = np.full_like(line, h0.mean()), np.full_like(line, rs.mean())
            fit = f"R/Rs = {law.k1:.3g} (Kp/h0^2)^{law.k2:.3g}"
            ax.loglog(line, np.asarray(law.predict(line * h**2, s, h)) / s, "-", color=f"C{k}", label=fit)
    ax.set_xlabel("Kp / h0$^2$")
    ax.set_ylabel("R / Rs")
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_title("Permeable runup: sweep points and fitted law")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def animate(
    run: RunOutput | str | Path,
    path: str | Path,
    field: str = "pressure",
    zoom: str = "auto",
    fps: int = 10,
    dpi: int = 100,
) -> Path:
    """Write every frame of ``run`` as an animated GIF at ``path`` (one colour scale over the run)."""
    from matplotlib.animation import PillowWriter

    run = _run(run)
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise PlotError(f"output {path}: an animation is written as .gif")
    scene, layout = _geometry(run.scene_toml)
    h = float(run.summary.get("h", scene.numerics.h_over_dp * scene.numerics.dp))
    views, tops = [], []
    for i in range(len(run)):
        data = run.frame(i)
        views.append(_limits(zoom, data, layout, h))
        fluid = data["kind"] == Kind.FLUID
        if field == "pressure":
            tops.append(float(data["pressure"][fluid].max()))
        elif field == "speed":
            tops.append(float(np.linalg.norm(data["velocity"][fluid], axis=1).max()))
    xs, zs = [v[0] for v in views], [v[1] for v in views]
    limits = ((min(a for a, _ in xs), max(b for _, b in xs)), (min(a for a, _ in zs), max(b for _, b in zs)))
    vmax = max(tops) if tops else None
    fig = _figure()
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp:
        gif = tmp.with_suffix(".gif")
        with writer.saving(fig, str(gif), dpi):
            for i in range(len(run)):
                frame_figure(run, i, field=field, zoom=zoom, vmax=vmax, fig=fig, limits=limits)
                writer.grab_frame()
        gif.replace(tmp)
    return path
