"""Cost of one ISPH step, broken into its stages, against the particle count.

The particle sets are still-water tanks (``load_scene("still-water", ...)``
with the tank length ``L = aspect * D`` and the water depth ``D`` chosen to
give about ``n`` fluid particles at spacing ``--dp``, tank height ``1.5 D``),
made ready with ``isph_jax.prepare``. The SPS turbulence term is switched on
by default (the still-water family has it off) so that the predictor includes
every term of a wave run; ``--no-turbulence`` leaves it off.

The jitted step of ``isph_jax.step.make_step`` is first run for
``--warmup-steps`` steps to get a realistic state (non-zero velocities, a
pressure field from the solver as the CG initial guess). From that state the
stages of the step are timed as separate jitted functions, built from the
same physics functions that ``step.py`` calls, in the same order (each stage
is given the arrays the previous one produced, so the sum of the stages also
pays for materialising arrays that XLA may fuse inside the full step):

- ``neighbours``: ``neighbours.update`` (cell list, dense lists);
- ``medium``: the per-particle porosity and lattice factors (constants here:
  still water has no porous medium);
- ``predictor``: pair geometry at ``r``, laminar viscosity, SPS turbulence,
  gravity, ``u*`` and ``r*``;
- ``ppe setup``: pair geometry at ``r*``, summation density, free-surface
  detection, velocity divergence, hybrid source, Laplacian coefficients and
  the dummy offsets;
- ``ppe solve``: ``pressure.solve_pressure`` (matrix-free Jacobi-preconditioned
  CG, previous pressure as initial guess) and the dummy pressures; the true
  relative residual ``||b - A P|| / ||b||`` it reached is reported
  (``jax.scipy.sparse.linalg.cg`` does not return its iteration count);
- ``corrector``: pressure acceleration, position/velocity update, next dt;

and the full jitted step. Each time is the median of ``--repeats`` calls after
a warm-up call (``block_until_ready``).

Run::

    python benchmarks/step_cost.py [--sizes 5k,20k,50k,100k,200k] [--dtypes float64,float32]

Writes ``benchmarks/results/step_cost.json``.
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
from _common import RESULTS_DIR, block, environment, parse_dtypes, parse_sizes, table, time_calls, write_json

from isph_jax import load_scene, neighbours, prepare
from isph_jax.physics.porosity import local_medium
from isph_jax.state import describe_flags
from isph_jax.step import StepConfig, corrector, make_step, predictor, pressure_solve, pressure_system

STAGES = ("neighbours", "medium", "predictor", "ppe_setup", "ppe_solve", "corrector")


def make_stages(config: StepConfig) -> dict:
    """The stages that ``step.make_step(config)`` composes, each jitted on its own."""
    return {
        "neighbours": jax.jit(lambda r: neighbours.update(r, config.neighbours)),
        "medium": jax.jit(lambda r, particles, params: local_medium(None, r, params, None, particles.fluid)),
        "predictor": jax.jit(functools.partial(predictor, config)),
        "ppe_setup": jax.jit(functools.partial(pressure_system, config)),
        "ppe_solve": jax.jit(functools.partial(pressure_solve, config)),
        "corrector": jax.jit(corrector),
    }


def still_water_scene(n_target: int, dtype: str, args: argparse.Namespace):
    """A still-water scene with about ``n_target`` fluid particles."""
    depth = args.dp * math.sqrt(n_target / args.aspect)
    overrides = {
        "geometry.tank_length": args.aspect * depth,
        "geometry.water_depth": depth,
        "geometry.tank_height": depth * 1.5,
        "dp": args.dp,
        "dtype": dtype,
        "turbulence": args.turbulence,
    }
    return load_scene("still-water", overrides)


def bench(n_target: int, dtype: str, args: argparse.Namespace) -> dict:
    sim = prepare(still_water_scene(n_target, dtype, args))
    config, particles, params, state = sim.config, sim.particles, sim.params, sim.state
    step = jax.jit(make_step(config))

    # A realistic state: a few real steps from the initial (hydrostatic) one.
    t0 = time.perf_counter()
    flags = 0
    for _ in range(args.warmup_steps):
        state, info = step(state, particles, params, state.dt)
        flags |= int(info.flags)
    block(state)
    warmup_s = time.perf_counter() - t0
    if flags & 1:
        raise RuntimeError(f"neighbour overflow during the warm-up steps at n = {n_target}")

    st = make_stages(config)
    r, u, dt = state.position, state.velocity, state.dt
    idx, _, _ = st["neighbours"](r)
    t = state.time
    local = st["medium"](r, particles, params)
    u_star, r_star, acc, body_accel, _ = st["predictor"](r, u, idx, local, particles, params, t, dt)
    p_prev = state.pressure
    system = st["ppe_setup"](r_star, u_star, idx, local, particles, params, dt, body_accel, p_prev)
    p, residual = st["ppe_solve"](system, state.pressure, r_star, particles, params, body_accel)
    block(p)

    calls = {
        "neighbours": lambda: block(st["neighbours"](r)),
        "medium": lambda: block(st["medium"](r, particles, params)),
        "predictor": lambda: block(st["predictor"](r, u, idx, local, particles, params, t, dt)),
        "ppe_setup": lambda: block(
            st["ppe_setup"](r_star, u_star, idx, local, particles, params, dt, body_accel, p_prev)
        ),
        "ppe_solve": lambda: block(st["ppe_solve"](system, state.pressure, r_star, particles, params, body_accel)),
        "corrector": lambda: block(st["corrector"](system, p, r, u, u_star, r_star, acc, local, particles, params, dt)),
        "step": lambda: block(step(state, particles, params, dt)),
    }
    times = {name: time_calls(fn, repeats=args.repeats) for name, fn in calls.items()}
    _, info = step(state, particles, params, dt)
    n_unknown = int(jnp.sum(system.unknown))
    return {
        "n_target": n_target,
        "dtype": dtype,
        "n_fluid": sim.layout.n_fluid,
        "n_total": len(sim.layout.kind),
        "n_unknown": n_unknown,
        "tank_length_m": sim.scene.geometry.tank_length,
        "water_depth_m": sim.scene.geometry.water_depth,
        "dp": sim.scene.numerics.dp,
        "capacity": config.neighbours.capacity,
        "turbulence": config.turbulence,
        "ppe_tol": sim.scene.numerics.ppe_tol,
        "ppe_maxiter": config.ppe_maxiter,
        "warmup_steps": args.warmup_steps,
        "warmup_s": warmup_s,
        "warmup_flags": describe_flags(flags),
        "dt": float(dt),
        "ppe_residual_stage": float(residual),
        "ppe_residual_step": float(info.residual),
        "step_flags": describe_flags(int(info.flags)),
        "times": times,
        "stage_sum_ms": sum(times[s]["median_ms"] for s in STAGES),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=parse_sizes, default=parse_sizes("5k,20k,50k"), help="fluid particle counts")
    parser.add_argument("--dtypes", default="float64,float32", help="comma-separated: float64,float32")
    parser.add_argument("--dp", type=float, default=0.01, help="particle spacing [m]")
    parser.add_argument("--aspect", type=float, default=4.0, help="tank length / water depth")
    parser.add_argument("--turbulence", action=argparse.BooleanOptionalAction, default=True, help="SPS term")
    parser.add_argument("--warmup-steps", type=int, default=5, help="real steps before timing")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (median reported)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "step_cost.json")
    args = parser.parse_args(argv)
    dtypes = parse_dtypes(parser, args.dtypes)
    if args.repeats < 1 or args.warmup_steps < 1:
        parser.error("--repeats and --warmup-steps must be at least 1")

    results = []
    for dtype in dtypes:
        for n in args.sizes:
            r = bench(n, dtype, args)
            results.append(r)
            print(
                f"{dtype} n_fluid = {r['n_fluid']}: step {r['times']['step']['median_ms']:.1f} ms, "
                f"PPE residual {r['ppe_residual_step']:.2e}, flags: {r['step_flags']}",
                flush=True,
            )

    headers = [
        "dtype",
        "n_fluid",
        "n_total",
        "neigh ms",
        "medium ms",
        "pred ms",
        "ppe setup ms",
        "cg solve ms",
        "corr ms",
    ]
    headers += ["sum ms", "step ms", "cg %", "residual", "us/particle"]
    rows = []
    for r in results:
        t = {k: v["median_ms"] for k, v in r["times"].items()}
        rows.append(
            [
                r["dtype"],
                r["n_fluid"],
                r["n_total"],
                *(t[s] for s in STAGES),
                r["stage_sum_ms"],
                t["step"],
                100.0 * t["ppe_solve"] / r["stage_sum_ms"],
                f"{r['ppe_residual_step']:.2e}",
                1e3 * t["step"] / r["n_total"],
            ]
        )
    print()
    print(
        f"Step cost, still water (dp = {args.dp} m, L = {args.aspect:g} D, turbulence "
        f"{'on' if args.turbulence else 'off'}), median of {args.repeats} calls after {args.warmup_steps} real steps"
    )
    print("(cg % = share of the CG solve in the sum of the stages; residual = true relative PPE residual of the step)")
    print(table(headers, rows))
    write_json(
        args.out,
        {
            "benchmark": "step_cost",
            "environment": environment(),
            "settings": {
                "scene": "still-water",
                "dp": args.dp,
                "aspect": args.aspect,
                "turbulence": args.turbulence,
                "warmup_steps": args.warmup_steps,
                "repeats": args.repeats,
            },
            "results": results,
        },
    )
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
