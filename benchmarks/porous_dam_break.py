"""Dam break through a porous dam against the measured free surfaces of Liu et al. (1999).

Runs the built-in ``porous-dam-break`` scene (a 0.24 m column released into a
crushed-rock dam, Nw = 0.49, D50 = 15.9 mm, so Kp = 7.6e-7 m^2 by
Kozeny-Carman) at ``--dp`` (default 0.005 m) to 2.2 s, or reads a finished run
with ``--from DIR``, and compares the simulated free surface with each
measured profile in ``shared/validation/porous_dam_break`` (t = 0.2 .. 2.2 s):
at every measured x the simulated surface is where the volume-weighted kernel
fill of all particles falls below 1/2 going up from the bed
(:func:`isph_jax.runup.gauge_elevations`, porosity-aware). Prints the RMS and
largest error per time, relative to the initial column height 0.24 m, and
writes ``benchmarks/results/porous_dam_break.json`` (and ``.png`` with
matplotlib installed).

Run::

    python benchmarks/porous_dam_break.py [--dp 0.005] [--from RUN_DIR] [--out RUN_DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import isph_jax
from isph_jax.kernels import lattice_kernel_sum
from isph_jax.runup import gauge_elevations
from isph_jax.scene import smoothing_length
from isph_jax.simulate import host_medium, prepare
from isph_jax.state import Kind

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "validation" / "porous_dam_break"
RESULTS = Path(__file__).resolve().parent / "results"
COLUMN = 0.24
"""Initial column height [m]: the errors are reported relative to it."""


def measured_profiles(data: Path = DATA) -> dict[float, np.ndarray]:
    """``{t: [m, 2] (x, y)}`` of the measured free surfaces (t >= 0.2 s)."""
    out = {}
    for path in sorted(data.glob("liu1999_free_surface_t*.dat")):
        t = float(path.stem.split("_t")[1].rstrip("s"))
        if t > 0:
            out[t] = np.loadtxt(path, comments="#")
    return out


def compare(run_dir: Path, data: Path = DATA) -> list[dict]:
    """Per measured time: RMS and largest |simulated - measured| surface elevation [m] and / 0.24 m."""
    run = isph_jax.read_run(run_dir)
    scene = run.scene
    sim = prepare(scene)
    medium = host_medium(scene, sim.particles.medium)
    h, dp = smoothing_length(scene), scene.numerics.dp
    lsum = lattice_kernel_sum(dp / h, scene.numerics.lattice)
    rows = []
    for t, xy in measured_profiles(data).items():
        k = int(np.argmin(np.abs(run.times - t)))
        if abs(run.times[k] - t) > 1e-6:
            continue
        frame = run.frame(k)
        inside = (xy[:, 0] > 0.0) & (xy[:, 0] < scene.geometry.tank_length)
        x, y = xy[inside, 0], xy[inside, 1]
        fluid = frame["kind"] == Kind.FLUID
        eta = gauge_elevations(frame["position"], x, lambda _: 0.0, dp, h, lsum, 0.0, 1.0, fluid, medium)
        sim_y = np.where(np.isnan(eta), 0.0, eta)  # a dry bed reads 0
        err = sim_y - y
        rows.append(
            {
                "time_s": t,
                "points": len(x),
                "rms_m": float(np.sqrt(np.mean(err**2))),
                "max_m": float(np.max(np.abs(err))),
                "rms_over_column": float(np.sqrt(np.mean(err**2)) / COLUMN),
                "x": x.tolist(),
                "measured": y.tolist(),
                "simulated": sim_y.tolist(),
            }
        )
    return rows


def plot(rows: list[dict], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, axes = plt.subplots(len(rows), 1, figsize=(7, 1.6 * len(rows)), sharex=True)
    for ax, row in zip(np.atleast_1d(axes), rows, strict=True):
        ax.plot(row["x"], row["measured"], "k.", ms=3, label="Liu et al. 1999")
        ax.plot(row["x"], row["simulated"], "C0-", label="isph-jax")
        ax.axvspan(0.30, 0.59, color="0.9")
        ax.set_ylim(0, 0.3)
        ax.text(0.01, 0.8, f"t = {row['time_s']:.1f} s, RMS {row['rms_m'] * 100:.1f} cm", transform=ax.transAxes)
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("x [m] (grey: porous dam)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dp", type=float, default=0.005)
    ap.add_argument("--from", dest="source", type=Path, help="compare a finished run instead of running one")
    ap.add_argument(
        "--out", type=Path, default=Path("runs/porous-dam-break"), help="run directory (default %(default)s)"
    )
    args = ap.parse_args(argv)
    run_dir = args.source
    summary = None
    if run_dir is None:
        scene = isph_jax.load_scene("porous-dam-break", {"dp": args.dp})
        summary = isph_jax.run(scene, out=args.out, progress=True, keep_frames=False).summary
        run_dir = args.out
    rows = compare(run_dir)
    print(f"{'t [s]':>6s} {'RMS [m]':>8s} {'max [m]':>8s} {'RMS/0.24 m':>11s}")
    for r in rows:
        print(f"{r['time_s']:6.1f} {r['rms_m']:8.4f} {r['max_m']:8.4f} {r['rms_over_column']:11.3f}")
    summary = summary or isph_jax.read_run(run_dir).summary
    RESULTS.mkdir(exist_ok=True)
    record = {"dp": summary.get("dp"), "wall_time_s": summary.get("wall_time_s"), "n_fluid": summary.get("n_fluid")}
    record |= {"steps": summary.get("steps"), "max_ppe_residual": summary.get("max_ppe_residual"), "times": rows}
    (RESULTS / "porous_dam_break.json").write_text(json.dumps(record, indent=1))
    plot(rows, RESULTS / "porous_dam_break.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
