"""How fast the solver carries waves: solitary waves from the paddle and from the profile, and a sloshing
mode started in fresh water and in water that has stood.

1. Solitary waves (``solitary-flat``, h0 = 0.21 m, ``--height`` H/h0, a ``--flume`` m long flume at
   spacing ``--dp``), once from the paddle and once from the first-order profile (crest at
   ``--crest`` m at t = 0). Per gauge: the crest of the gauge series (highest sample refined by a
   parabola, ``isph_jax.runup.crest_of``) and a least-squares ``A sech^2(k (t - t0))`` fitted to the
   samples above half the crest within 0.6 s of it; between neighbouring gauges the celerity from the
   fitted crest times over ``sqrt(g (h0 + H))``.
2. The first sloshing mode (``sloshing-tank``, ``--tank-length`` m long, amplitude ``--amplitude``)
   started at t = 0 in the tank as built, and, unless ``--stand 0``, started again in the same water
   after it has stood ``--stand`` s at rest (the mode's velocity field set on the stood particle
   positions): the first half period (between the first two zeros of the mode's velocity) over linear
   theory's.

Run::

    python benchmarks/wave_celerity.py [--dp 0.02] [--height 0.2] [--flume 8] [--stand 2.5] [--no-solitary]
        [--tank-length 1] [--amplitude 0.006]

Writes ``benchmarks/results/wave_celerity.json``.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from _common import RESULTS_DIR, environment, table, write_json
from scipy.optimize import curve_fit

import isph_jax
from isph_jax import sloshing, wavemaker
from isph_jax.runup import crest_of
from isph_jax.simulate import compiled_advance, prepare
from isph_jax.state import Kind, describe_flags

G = 9.81
H0 = 0.21


def fitted_crest(times, eta) -> tuple[float, float]:
    """``(t0, A)`` of ``A sech^2(k (t - t0))`` fitted to the samples above half the crest within 0.6 s of it."""
    t_c, e_c = crest_of(times, eta)
    near = (eta > 0.5 * e_c) & (np.abs(times - t_c) < 0.6)
    (amplitude, _, t0), _ = curve_fit(
        lambda t, a, k, t0: a / np.cosh(k * (t - t0)) ** 2, times[near], eta[near], p0=[e_c, 3.0, t_c]
    )
    return float(t0), float(amplitude)


def solitary_case(generation: str, args) -> dict:
    H = args.height * H0
    c_ref = float(wavemaker.celerity(H, H0, G))
    gauges = [float(x) for x in args.gauges.split(",")] if args.gauges else None
    if gauges is None:
        first = 1.5 if generation == "paddle" else args.crest + 1.5
        gauges = list(np.round(np.arange(first, args.flume - 1.49, 0.75), 3))
    if generation == "paddle":
        t_end = float(wavemaker.start_delay(H, H0, G)) + gauges[-1] / c_ref + 0.7
        extra = {}
    else:
        t_end = (gauges[-1] - args.crest) / c_ref + 0.7
        extra = {"crest_x": args.crest}
    scene = isph_jax.load_scene(
        "solitary-flat",
        dp=args.dp,
        height_ratio=args.height,
        flume_length=args.flume,
        generation=generation,
        gauges=gauges,
        t_end=round(t_end, 2),
        output_interval=0.01,
        **extra,
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = isph_jax.run(scene, out=Path(tmp) / "run", keep_frames=False)
        wall = time.perf_counter() - t0
        series = np.loadtxt(Path(tmp) / "run" / "gauges.csv", delimiter=",", skiprows=1, ndmin=2)
    times = series[:, 0]
    rows = []
    for j, x in enumerate(gauges):
        t_c, e_c = crest_of(times, series[:, j + 1])
        t_f, a_f = fitted_crest(times, series[:, j + 1])
        rows.append({"x_m": x, "crest_time_s": t_c, "crest_over_H": e_c / H, "fit_time_s": t_f, "fit_over_H": a_f / H})
    for a, b in itertools.pairwise(rows):
        b["celerity_from_previous"] = (b["x_m"] - a["x_m"]) / (b["fit_time_s"] - a["fit_time_s"]) / c_ref
    s = result.summary
    return {
        "generation": generation,
        "status": s["status"],
        "n_fluid": s["n_fluid"],
        "steps": s["steps"],
        "wall_s": wall,
        "max_ppe_residual": s["max_ppe_residual"],
        "celerity_reference_m_s": c_ref,
        "gauges": rows,
    }


def sloshing_case(args) -> dict:
    """The mode's first half period over linear theory's, fresh and after the water has stood."""
    scene = isph_jax.load_scene("sloshing-tank", dp=args.dp, tank_length=args.tank_length, amplitude=args.amplitude)
    sim = prepare(scene)
    length, depth = sim.layout.built["tank_length"], scene.geometry.water_depth
    fluid = np.asarray(sim.particles.kind) == Kind.FLUID
    period = 2.0 * np.pi / sloshing.frequency(length, depth, G)

    def advance_to(state, t_stop):
        stop = jnp.asarray(t_stop, jnp.float64)
        advance, _ = compiled_advance(sim.config, state, sim.particles, sim.params, stop, 200)
        while float(stop - state.time) > 1e-12:
            state, stats = advance(state, sim.particles, sim.params, stop, 200)
            if int(stats.flags):
                raise RuntimeError(
                    f"sloshing run stopped at t = {float(state.time):.4f} s: {describe_flags(stats.flags)}"
                )
        return state

    def half_period(state):
        t0, t, samples = float(state.time), float(state.time), []
        while t < t0 + 0.85 * period:
            p, u = np.asarray(state.position)[fluid], np.asarray(state.velocity)[fluid]
            samples.append((t - t0, sloshing.modal_velocity(p, u, length, depth)))
            t += 0.01
            state = advance_to(state, t)
        first, second = sloshing.zeros(*np.array(samples).T)[:2]
        return float((second - first) / (0.5 * period))

    t0 = time.perf_counter()
    fresh = half_period(sim.state)
    out = {
        "dp": args.dp,
        "h_over_dp": scene.numerics.h_over_dp,
        "tank_length_m": length,
        "depth_m": depth,
        "kh": float(sloshing.wavenumber(length) * depth),
        "amplitude_m": args.amplitude,
        "linear_period_s": period,
        "half_period_fresh_over_linear": fresh,
    }
    if args.stand <= 0:
        return out | {"wall_s": time.perf_counter() - t0}
    at_rest = sim.state._replace(velocity=jnp.where(jnp.asarray(fluid)[:, None], 0.0, sim.state.velocity))
    stood = advance_to(at_rest, args.stand)
    p = np.asarray(stood.position)
    still_speed = float(np.abs(np.asarray(stood.velocity)[fluid]).max())
    u = np.zeros_like(p)
    u[fluid] = sloshing.initial_velocity(p[fluid], length, depth, scene.geometry.amplitude, G)
    again = half_period(stood._replace(velocity=jnp.asarray(u, stood.velocity.dtype)))
    return out | {
        "stand_s": args.stand,
        "half_period_stood_over_linear": again,
        "largest_speed_of_stood_water_m_s": still_speed,
        "wall_s": time.perf_counter() - t0,
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dp", type=float, default=0.02)
    p.add_argument("--height", type=float, default=0.2, help="H/h0 of the solitary waves")
    p.add_argument("--flume", type=float, default=8.0, help="flume length [m]")
    p.add_argument("--crest", type=float, default=1.0, help="crest of the profile start at t = 0 [m]")
    p.add_argument("--gauges", default="", help="gauge positions [m] (default: every 0.75 m from 1.5 m past the start)")
    p.add_argument("--stand", type=float, default=2.5, help="seconds the sloshing tank's water stands first (0: skip)")
    p.add_argument("--tank-length", type=float, default=1.0, help="sloshing tank length [m] (water 0.21 m deep)")
    p.add_argument("--amplitude", type=float, default=0.006, help="sloshing mode amplitude [m]")
    p.add_argument("--solitary", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--out", type=Path, default=RESULTS_DIR / "wave_celerity.json")
    args = p.parse_args(argv)
    out = {"settings": vars(args) | {"out": str(args.out)}, "environment": environment()}
    if args.solitary:
        out["solitary"] = []
        for generation in ("paddle", "profile"):
            case = solitary_case(generation, args)
            out["solitary"].append(case)
            write_json(args.out, out)
            print(
                f"\n{generation}: {case['n_fluid']} fluid, {case['steps']} steps, {case['wall_s']:.0f} s, {case['status']}"
            )
            print(
                table(
                    ["x m", "crest t s", "crest / H", "fit t0 s", "fit / H", "c / sqrt(g (h0 + H)) from previous"],
                    [
                        [
                            r["x_m"],
                            f"{r['crest_time_s']:.4f}",
                            f"{r['crest_over_H']:.3f}",
                            f"{r['fit_time_s']:.4f}",
                            f"{r['fit_over_H']:.3f}",
                            f"{r['celerity_from_previous']:.4f}" if "celerity_from_previous" in r else "-",
                        ]
                        for r in case["gauges"]
                    ],
                )
            )
    slosh = sloshing_case(args)
    out["sloshing"] = slosh
    write_json(args.out, out)
    line = (
        f"\nsloshing ({slosh['tank_length_m']:.3g} m tank, kh = {slosh['kh']:.3f}, {1e3 * args.amplitude:g} mm, "
        f"dp {slosh['dp']:g} m, h = {slosh['h_over_dp']:g} dp): first half period / linear "
        f"{slosh['half_period_fresh_over_linear']:.4f} fresh"
    )
    if "stand_s" in slosh:
        line += (
            f", {slosh['half_period_stood_over_linear']:.4f} after {slosh['stand_s']:g} s at rest "
            f"(largest speed then {slosh['largest_speed_of_stood_water_m_s']:.1e} m/s)"
        )
    print(line + f" ({slosh['wall_s']:.0f} s)")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
