"""Command line: ``isph-jax scenes | show | run | sweep | plot``, a thin layer over the Python API."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_SCENE = "steep-solid-coarse"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="isph-jax", description="Incompressible SPH on JAX.")
    sub = p.add_subparsers(dest="command")
    sub.add_parser("scenes", help="list the built-in scenes")
    show = sub.add_parser("show", help="print a resolved scene (all defaults filled) as TOML")
    show.add_argument("scene", help="built-in scene name or path to a scene TOML file")
    show.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a field")
    run = sub.add_parser("run", help="run a scene")
    run.add_argument(
        "scene",
        nargs="?",
        default=None,
        help=f"built-in name or TOML file (default {DEFAULT_SCENE}; with --resume, the checkpoint's scene)",
    )
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a field")
    run.add_argument("--out", type=Path, default=None, help="output directory (default runs/<scene name>)")
    run.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the run in DIR from its checkpoint (after Ctrl-C, a kill, or to extend a finished run "
        "with --set run.t_end=...)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    plot = sub.add_parser(
        "plot",
        help="figures of a run or sweep directory: a frame, the runup or gauge series, a sweep, an animated GIF",
    )
    plot.add_argument("directory", type=Path, help="output directory of isph-jax run or isph-jax sweep")
    plot.add_argument(
        "--what",
        choices=("frame", "runup", "gauges", "sweep", "animation"),
        default=None,
        help="what to draw (default: sweep for a sweep directory, else frame)",
    )
    plot.add_argument(
        "--field", choices=("pressure", "speed", "porosity", "kind"), default="pressure", help="colour of particles"
    )
    when = plot.add_mutually_exclusive_group()
    when.add_argument("--frame", type=int, default=None, help="frame index (negative from the end; default last)")
    when.add_argument("--time", type=float, default=None, help="the frame nearest this time [s]")
    plot.add_argument(
        "--zoom",
        choices=("auto", "beach", "water", "all"),
        default="auto",
        help="view of a frame (default auto: the beach of a flume, else the whole domain)",
    )
    plot.add_argument(
        "--output",
        "-o",
        type=Path,
        default=None,
        help="file to write: .png, .pdf or .svg; .gif for an animation "
        "(default DIR/plots/<what>.png, .gif for an animation)",
    )
    plot.add_argument("--dpi", type=int, default=150, help="resolution of raster output (default 150)")
    plot.add_argument("--fps", type=int, default=10, help="frames per second of an animation (default 10)")
    sweep = sub.add_parser("sweep", help="run a sweep file: a grid of scene overrides, resumable, with a fitted law")
    sweep.add_argument("sweep", type=Path, help="sweep TOML file")
    sweep.add_argument("--out", type=Path, required=True, help="output directory (rerun into it to resume)")
    sweep.add_argument(
        "--backend",
        choices=("local", "dask", "batch"),
        default="local",
        help="where points run (default local): local, in turn (adaptive steps); dask, a task per point; batch, "
        "points differing only in porous.permeability, numerics.theta or a paddle wave's wave.height_ratio as one "
        "vmapped fixed-step program per batch, for a GPU (on a CPU usually slower than local); its rows come from "
        "fixed-step runs with the runup sampled every step, and no particles.h5 is written",
    )
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address (default: a local cluster)")
    sweep.add_argument("--workers", type=int, default=2, help="workers of the local dask cluster (default 2)")
    sweep.add_argument("--retry-failed", action="store_true", help="rerun points whose stored run failed")
    sweep.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def sweep_main(args: argparse.Namespace) -> int:
    """``isph-jax sweep``: 2 on an invalid sweep or options, 1 if any point failed, 130 on an interrupt."""
    from .sweep import SweepError, format_fits, format_table, load_sweep, run_sweep

    try:
        sweep = load_sweep(args.sweep)
        result = run_sweep(
            sweep,
            args.out,
            backend=args.backend,
            scheduler=args.scheduler,
            workers=args.workers,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
        )
    except SweepError as err:
        print(f"isph-jax: invalid sweep:\n{err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"isph-jax: interrupted; finished points are kept in {args.out}: rerun to resume", file=sys.stderr)
        return 130
    print(format_table(result.rows, sweep.grid))
    if result.fits:
        print(format_fits(result.fits))
    return 1 if result.failed else 0


def plot_main(args: argparse.Namespace) -> int:
    """``isph-jax plot``: writes one figure and prints its path; 2 if it cannot be drawn from DIR."""
    from . import plot

    directory = args.directory
    what = args.what or ("sweep" if (directory / "results.json").exists() else "frame")
    try:
        if what != "sweep" and not (directory / "particles.h5").exists():
            raise plot.PlotError(f"{directory}: no particles.h5 (is it the output directory of isph-jax run?)")
        if what == "animation":
            path = args.output or directory / "plots" / f"animation-{args.field}.gif"
            plot.animate(directory, path, field=args.field, zoom=args.zoom, fps=args.fps, dpi=min(args.dpi, 100))
        else:
            if what == "frame":
                run = plot.read_run(directory)
                i = plot.frame_index(run, args.frame, args.time)
                fig = plot.frame_figure(run, i, field=args.field, zoom=args.zoom)
                default = f"frame-{i:06d}-{args.field}.png"
            else:
                fig = {"runup": plot.runup_figure, "gauges": plot.gauges_figure, "sweep": plot.sweep_figure}[what](
                    directory
                )
                default = f"{what}.png"
            path = plot.save(fig, args.output or directory / "plots" / default, dpi=args.dpi)
    except plot.PlotError as err:
        print(f"isph-jax plot: {err}", file=sys.stderr)
        return 2
    print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    from .checkpoint import CheckpointError
    from .scene import SceneError, builtin_scenes, load_scene, parse_set_options, scene_to_toml

    args = _parser().parse_args(argv)
    command = args.command or "run"
    if args.command is None:
        args = _parser().parse_args(["run", *(argv if argv is not None else sys.argv[1:])])
    if command == "sweep":
        return sweep_main(args)
    if command == "plot":
        return plot_main(args)
    try:
        if command == "scenes":
            for name, description in sorted(builtin_scenes().items()):
                print(f"{name:24s} {description}")
            return 0
        if command == "run" and args.resume is not None:
            scene = resumed_scene(args)
        else:
            scene = load_scene(args.scene or DEFAULT_SCENE, parse_set_options(args.set))
    except SceneError as err:
        print(f"isph-jax: invalid scene:\n{err}", file=sys.stderr)
        return 2
    except CheckpointError as err:
        print(f"isph-jax: {err}", file=sys.stderr)
        return 2
    if command == "show":
        print(scene_to_toml(scene), end="")
        return 0

    from .simulate import RunInterrupted, SimulationError, run

    out = args.resume or args.out or Path("runs") / scene.name
    if not args.quiet:
        verb = "resuming" if args.resume else "running"
        print(f"{verb} {scene.name} -> {out}", file=sys.stderr)
    try:
        result = run(scene, out=out, progress=not args.quiet, keep_frames=False, resume=args.resume is not None)
    except SimulationError as err:
        print(f"isph-jax: {err}", file=sys.stderr)
        return 1
    except CheckpointError as err:
        print(f"isph-jax: {err}", file=sys.stderr)
        return 2
    except RunInterrupted as err:
        print(f"isph-jax: interrupted by {err}", file=sys.stderr)
        return 128 + err.signal
    s = result.summary
    print(
        f"{scene.name}: {s['n_fluid']} fluid + {s['n_boundary']} boundary particles, {s['steps']} steps to "
        f"t = {s['t_end']:g} s in {s['wall_time_s']:.1f} s (compile {s['compile_time_s']:.1f} s), "
        f"max PPE residual {s['max_ppe_residual']:.2e}; output in {out}"
    )
    report = wave_report(s)
    if report:
        print(report)
    return 0


def resumed_scene(args: argparse.Namespace):
    """The scene of ``run --resume DIR``: the checkpoint's, with ``--set`` applied (or SCENE, if given)."""
    import tomllib

    from .checkpoint import CheckpointError, load
    from .scene import load_scene, parse_set_options

    if args.out is not None and args.out.resolve() != args.resume.resolve():
        raise CheckpointError(f"--out {args.out} and --resume {args.resume} differ: a run resumes in its own directory")
    source = args.scene if args.scene is not None else tomllib.loads(load(args.resume).scene_toml)
    return load_scene(source, parse_set_options(args.set))


def wave_report(s: dict) -> str:
    """The runup next to the laws and the gauge maxima, from a run summary (empty without a wave)."""
    from .runup import LAW_NAMES

    if "H" not in s:
        return ""
    lines = []
    h0 = s["h0"]
    if s.get("runup_m") is not None:
        regime = "breaking" if s["breaking_expected"] else "non-breaking"
        lines.append(
            f"runup R = {s['runup_m']:.4f} m, R/h0 = {s['runup_over_h0']:.3f} at t = {s['runup_time_s']:.2f} s "
            f"(H/h0 = {s['H_over_h0']:.3f} on a 1:{s['slope_cot']:g} slope; {regime} expected, threshold "
            f"H/h0 = {s['breaking_threshold_H_over_h0']:.3f})"
        )
        if s.get("runup_at_beach_end"):
            lines.append(
                "  warning: the water reached the end of the beach face; the runup may be higher than measured "
                "(lengthen geometry.flume_length)"
            )
        if "permeability" in s:
            lines.append(
                f"permeable: Kp = {s['permeability']:.3g} m^2, Nw = {s['porosity']:g}"
                + (f", layer offset Lb = {s['layer_offset']:g} m" if "layer_offset" in s else "")
                + (
                    f"; R/Rs = {s['runup_ratio']:.3f} against Rs/h0 = {s['solid_runup_over_h0']:.3f} "
                    f"({LAW_NAMES.get(s['runup_ratio_reference'], s['runup_ratio_reference'])})"
                    if "runup_ratio" in s
                    else ""
                )
            )
            lines.append("  the laws below are for the same slope when solid:")

        def law_rows(laws: dict) -> list[str]:
            return [
                f"  {LAW_NAMES.get(key, key):34s} {value:7.3f} {value * h0:8.4f} {s['runup_over_h0'] / value:14.3f}"
                for key, value in laws.items()
            ]

        lines.append(f"  {'law':34s} {'R/h0':>7s} {'R [m]':>8s} {'simulated/law':>14s}")
        lines += law_rows(s["laws_runup_over_h0"])
        if s.get("laws_at_incident_height_over_h0"):
            H_in = s["incident_height_m"]
            lines.append(
                f"  at the incident height measured at x = {s['incident_gauge_x_m']:g} m, H/h0 = {H_in / h0:.3f} "
                f"({H_in / s['H']:.3f} of the H asked for):"
            )
            lines += law_rows(s["laws_at_incident_height_over_h0"])
    elif "slope_cot" in s:
        lines.append("runup: no water reached the beach face")
    for g in s.get("gauges", []):
        if g["eta_max_m"] is None:
            lines.append(f"gauge x = {g['x_m']:g} m: dry")
        else:
            lines.append(
                f"gauge x = {g['x_m']:g} m: max elevation {g['eta_max_m']:.4f} m at t = {g['time_s']:.2f} s "
                f"({g['eta_max_m'] / s['H']:.3f} H)"
                + (
                    f"; incident crest {g['incident_eta_m']:.4f} m at t = {g['incident_time_s']:.2f} s "
                    f"({g['incident_eta_m'] / s['H']:.3f} H)"
                    if "incident_eta_m" in g
                    else ""
                )
            )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
