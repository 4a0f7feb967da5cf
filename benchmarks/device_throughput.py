"""Throughput of a whole run of the steep porous beach at the study's spacing, on whatever device JAX has.

Made for one GPU (install ``jax[cuda12]`` into the environment), runs on a CPU
too (use a coarser ``--dp`` there). For each precision the steep permeable
beach (``steep-porous-beach``: H/h0 = 0.163, Kp and Nw of the scene, the wave
started from its profile before the toe unless ``--generation paddle``) runs
``--t-end`` simulated seconds through :func:`isph_jax.simulate.run`, adaptive
time steps, no output files. Reported: particles, steps, compile time, run
time (wall minus compile), steps/s, particle-steps/s (steps times all
particles, fluid and boundary, per second), mean and largest PPE residual and
the device's name. The precisions run side by side in one process, so their
ratio is measured on the same device at the same time.

Run::

    python benchmarks/device_throughput.py [--dp 0.005] [--t-end 0.3] [--dtypes float32,float64]

Writes ``benchmarks/results/device_throughput.json`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import _common
import jax

from isph_jax import load_scene, simulate


def measure(dp: float, dtype: str, t_end: float, generation: str, kp: float | None) -> dict:
    overrides = {"numerics.dp": dp, "dtype": dtype, "wave.generation": generation, "run.t_end": t_end}
    if generation == "profile":
        overrides |= {"wave.crest_x": 1.7, "wave.tail_length": 0.4, "wave.gauges": [2.0]}
    if kp is not None:
        overrides["porous.permeability"] = kp
    scene = load_scene("steep-porous-beach", overrides)
    s = simulate.run(scene, keep_frames=False).summary
    n = s["n_fluid"] + s["n_boundary"]
    run_s = s["wall_time_s"] - s["compile_time_s"]
    return {
        "dp": dp,
        "dtype": dtype,
        "generation": generation,
        "t_end": t_end,
        "permeability": s["permeability"],
        "n_fluid": s["n_fluid"],
        "n_boundary": s["n_boundary"],
        "steps": s["steps"],
        "compile_s": s["compile_time_s"],
        "run_s": run_s,
        "steps_per_s": s["steps"] / run_s,
        "particle_steps_per_s": s["steps"] * n / run_s,
        "mean_ppe_residual": s["mean_ppe_residual"],
        "max_ppe_residual": s["max_ppe_residual"],
        "status": s["status"],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dp", type=float, default=0.005, help="particle spacing [m] (default 0.005, the study's)")
    p.add_argument("--t-end", type=float, default=0.3, help="simulated seconds per run (default 0.3)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--generation", choices=("profile", "paddle"), default="profile")
    p.add_argument("--kp", type=float, default=None, help="permeability [m^2] (default: the scene's)")
    p.add_argument("--out", type=Path, default=_common.RESULTS_DIR / "device_throughput.json")
    args = p.parse_args()
    dtypes = _common.parse_dtypes(p, args.dtypes)
    device = jax.devices()[0]
    print(f"device: {device} ({getattr(device, 'device_kind', device.platform)})", flush=True)
    rows = [measure(args.dp, d, args.t_end, args.generation, args.kp) for d in dtypes]
    headers = ["dtype", "particles", "steps", "compile s", "run s", "steps/s", "particle-steps/s", "max PPE res"]
    print(
        _common.table(
            headers,
            [
                [
                    r["dtype"],
                    r["n_fluid"] + r["n_boundary"],
                    r["steps"],
                    r["compile_s"],
                    r["run_s"],
                    r["steps_per_s"],
                    f"{r['particle_steps_per_s']:.3g}",
                    f"{r['max_ppe_residual']:.1e}",
                ]
                for r in rows
            ],
        )
    )
    if len(rows) == 2:
        print(f"{rows[0]['dtype']} / {rows[1]['dtype']} steps/s: {rows[0]['steps_per_s'] / rows[1]['steps_per_s']:.2f}")
    env = _common.environment() | {"device_kind": getattr(device, "device_kind", device.platform)}
    _common.write_json(args.out, {"settings": vars(args) | {"out": str(args.out)}, "environment": env, "runs": rows})
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
