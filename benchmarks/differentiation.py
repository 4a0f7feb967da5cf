"""Cost of derivatives through whole runs, and of a vmapped permeability batch, side by side in one process.

For the steep porous beach at a coarse dp (fixed-step runs of
:mod:`isph_jax.differentiable`):

- forward run, ``jax.jvp`` (d R / d ln Kp) and ``jax.grad`` (reverse, checkpointed
  chunks of ceil(sqrt(steps)) steps) of the runup: wall time (median of repeats
  after a compiling call) and the ratios jvp / forward and grad / forward;
- peak memory against steps: the temporary buffers XLA allocates for the
  compiled program (``compiled.memory_analysis().temp_size_in_bytes``) of the
  forward run, the jvp, the checkpointed grad, and the grad with one chunk of
  all steps (nothing recomputed: the plain reverse scan, memory linear in steps);
- a batch of ``--batch`` permeabilities vmapped in one program against the same
  runs one after the other.

    python benchmarks/differentiation.py [--dp 0.03] [--steps 100,200,400] [--time-steps 200] [--batch 8]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import _common
import jax
import jax.numpy as jnp
import numpy as np

import isph_jax  # noqa: F401  (float64)
from isph_jax import differentiable as D
from isph_jax.scene import load_scene
from isph_jax.scene.schema import STUDY_PERMEABILITIES


def scene_for(dp: float, dtype: str):
    # The study's steep porous beach, the wave started from its profile near the toe
    # (the flume starts 0.4 m behind the crest), so that a few hundred steps reach the beach.
    return load_scene(
        "steep-porous-beach",
        {
            "numerics.dp": dp,
            "dtype": dtype,
            "wave.generation": "profile",
            "wave.crest_x": 1.7,
            "wave.tail_length": 0.4,
            "wave.gauges": [2.0],
        },
    )


def memory_bytes(fn, *args) -> int:
    compiled = jax.jit(fn).lower(*args).compile()
    analysis = compiled.memory_analysis()
    return int(analysis.temp_size_in_bytes) if analysis is not None else -1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dp", type=float, default=0.03)
    p.add_argument("--dtype", default="float64")
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--steps", default="100,200,400", help="step counts for the memory table")
    p.add_argument("--time-steps", type=int, default=200, help="steps of the timed runs")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=_common.RESULTS_DIR / "differentiation.json")
    args = p.parse_args()

    scene = scene_for(args.dp, args.dtype)
    base = D.controls_of(scene)
    lk0 = base.log_permeability
    results: dict = {"settings": vars(args) | {"out": str(args.out)}, "environment": _common.environment()}

    def fns(run):
        def forward(lk):
            return D.simulate(run, base._replace(log_permeability=lk)).runup

        def tangent(lk):
            return jax.jvp(forward, (lk,), (jnp.ones_like(lk),))

        return forward, tangent, jax.grad(forward)

    # Timing at --time-steps.
    run = D.prepare_run(scene, t_end=args.time_steps * args.dt, dt=args.dt)
    forward, tangent, grad = fns(run)
    n = int(run.particles.kind.shape[0])
    timed = {}
    values = {}
    for name, fn in (("forward", forward), ("jvp", tangent), ("grad", grad)):
        jf = jax.jit(fn)
        values[name] = jax.tree_util.tree_map(float, _common.block(jf(lk0)))
        timed[name] = _common.time_calls(lambda jf=jf: _common.block(jf(lk0)), repeats=args.repeats, warmup=0)
    out = D.check(run, D.simulate(run, base._replace(log_permeability=lk0)))
    t_fwd = timed["forward"]["median_ms"]
    results["timing"] = {
        "particles": n,
        "steps": run.n_steps,
        "chunk": run.chunk,
        "dt": run.dt,
        "runup_m": float(out.runup),
        "max_ppe_residual": float(out.max_residual),
        "dR_dlnKp_jvp": values["jvp"][1],
        "dR_dlnKp_grad": values["grad"],
        "times": timed,
        "jvp_over_forward": timed["jvp"]["median_ms"] / t_fwd,
        "grad_over_forward": timed["grad"]["median_ms"] / t_fwd,
    }
    print(f"steep porous beach, dp = {args.dp} m, {n} particles, {run.n_steps} steps of {run.dt:.3g} s, {args.dtype}")
    print(f"  dR/dlnKp: jvp {values['jvp'][1]:.6e}, grad {values['grad']:.6e}")
    for name in ("forward", "jvp", "grad"):
        print(f"  {name:8s} {timed[name]['median_ms'] / 1e3:8.2f} s   x{timed[name]['median_ms'] / t_fwd:5.2f} forward")

    # Memory against steps.
    rows = []
    print(
        f"\n  {'steps':>6s} {'chunk':>6s} {'forward MB':>11s} {'jvp MB':>8s} {'grad MB':>8s} {'grad 1 chunk MB':>16s}"
    )
    for steps in (int(s) for s in args.steps.split(",")):
        r = D.prepare_run(scene, t_end=steps * args.dt, dt=args.dt)
        f, t, g = fns(r)
        flat = D.prepare_run(scene, t_end=r.n_steps * args.dt, dt=args.dt, chunk=r.n_steps)
        row = {
            "steps": r.n_steps,
            "chunk": r.chunk,
            "forward": memory_bytes(f, lk0),
            "jvp": memory_bytes(t, lk0),
            "grad_checkpointed": memory_bytes(g, lk0),
            "grad_one_chunk": memory_bytes(fns(flat)[2], lk0),
        }
        rows.append(row)
        mb = {k: v / 2**20 for k, v in row.items() if k not in ("steps", "chunk")}
        print(
            f"  {r.n_steps:6d} {r.chunk:6d} {mb['forward']:11.1f} {mb['jvp']:8.1f} {mb['grad_checkpointed']:8.1f} "
            f"{mb['grad_one_chunk']:16.1f}"
        )
    results["memory"] = rows

    # vmapped batch against sequential runs.
    kp = jnp.log(jnp.asarray(np.geomspace(STUDY_PERMEABILITIES[0], STUDY_PERMEABILITIES[-1], args.batch)))

    def member(lk):
        return D.simulate(run, base._replace(log_permeability=lk)).runup

    batched = jax.jit(jax.vmap(member))
    single = jax.jit(member)
    rb = np.asarray(_common.block(batched(kp)))
    rs = np.array([float(single(k)) for k in kp])
    t_batch = _common.time_calls(lambda: _common.block(batched(kp)), repeats=args.repeats, warmup=0)
    t_seq = _common.time_calls(lambda: [_common.block(single(k)) for k in kp], repeats=args.repeats, warmup=0)
    results["batch"] = {
        "size": args.batch,
        "permeability": np.exp(np.asarray(kp)).tolist(),
        "runup_batched": rb.tolist(),
        "runup_sequential": rs.tolist(),
        "max_difference_m": float(np.max(np.abs(rb - rs))),
        "batched": t_batch,
        "sequential": t_seq,
        "sequential_over_batched": t_seq["median_ms"] / t_batch["median_ms"],
    }
    print(
        f"\n  batch of {args.batch} Kp: vmapped {t_batch['median_ms'] / 1e3:.2f} s, sequential "
        f"{t_seq['median_ms'] / 1e3:.2f} s (sequential / vmapped = {t_seq['median_ms'] / t_batch['median_ms']:.2f}); "
        f"max |R_batched - R_sequential| = {results['batch']['max_difference_m']:.2e} m"
    )
    if not math.isfinite(results["batch"]["max_difference_m"]):
        raise SystemExit("non-finite runup in the batch")
    _common.write_json(args.out, results)
    print(f"\nwritten {args.out}")


if __name__ == "__main__":
    main()
