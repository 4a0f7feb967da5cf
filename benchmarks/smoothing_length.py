"""Smoothing length h / dp against wave period, still-water noise and cost: the lattice's pressure stiffness.

Under a pressure P the symmetric pressure gradient gives the particle lattice a
shear modulus G (``isph_jax.kernels.lattice_shear_modulus``), as if the water
were an elastic solid; in a wave started from the undisturbed lattice that
stiffness adds to gravity and the wave runs fast: the frequency of a linear
wave is ``sqrt(1 + 2 G / P / c)`` times the right one (``c``: the corrector's
lattice gradient factor). For each ``numerics.h_over_dp`` (``--ratios``) this
prints that prediction next to what the solver does, side by side in one
process:

- ``sloshing-tank`` (1 m tank, h0 = 0.21 m, dp = 0.02 m) at each amplitude
  (``--amplitudes``): the measured frequency ratio ``(T/4) / t_zero``, where
  ``t_zero`` is the first zero of the mode's velocity and T the linear period
  of the built tank;
- ``still-water`` (0.2 m x 0.4 m deep, dp = 0.01 m, 1 s, the core test's tank):
  RMS and largest fluid speed at 1 s, and the RMS pressure error against
  ``rho g (h0 - z)`` (in rho g h0);
- ``solitary-flat`` as in the celerity test (H/h0 = 0.2 from the paddle, 4 m
  flume, dp = 0.02 m, to 3.5 s; ``--no-solitary`` skips it): the crest height at the gauges
  at 1, 1.5 and 3 m over the target H, and the celerity between 1.5 and 3 m
  against ``sqrt(g (h0 + H))``;
- cost: the neighbour-list capacity and the still-water run's steps per wall
  second (after compilation).

Run::

    python benchmarks/smoothing_length.py [--ratios 1.15,1.2,1.3,1.4] [--amplitudes 0.003,0.006] [--no-solitary]

Writes ``benchmarks/results/smoothing_length.json``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
from _common import RESULTS_DIR, environment, table, write_json

import isph_jax
from isph_jax import Kind, SimulationError, sloshing
from isph_jax.kernels import lattice_gradient_factor, lattice_shear_modulus
from isph_jax.runup import crest_of


def predicted_ratio(h_over_dp: float) -> tuple[float, float]:
    """``(G / P, predicted frequency ratio)`` on the hexagonal lattice with the lattice correction."""
    g_over_p = lattice_shear_modulus(1.0 / h_over_dp)
    return g_over_p, math.sqrt(1.0 + 2.0 * g_over_p / lattice_gradient_factor(1.0 / h_over_dp))


def sloshing_ratio(h_over_dp: float, amplitude: float) -> dict:
    scene = isph_jax.load_scene("sloshing-tank", h_over_dp=h_over_dp, amplitude=amplitude, t_end=0.5)
    try:
        result = isph_jax.run(scene, progress=False)
    except SimulationError as e:
        return {"status": str(e), "frequency_ratio": math.nan}
    built = result.summary["geometry_built"]
    length, depth = built["tank_length"], built["water_depth"]
    g = abs(scene.physics.gravity[1])
    times = [f.time for f in result.frames]
    modal = [
        sloshing.modal_velocity(f.position[f.kind == Kind.FLUID], f.velocity[f.kind == Kind.FLUID], length, depth)
        for f in result.frames
    ]
    zero = sloshing.first_zero(times, modal)
    quarter = math.pi / 2 / sloshing.frequency(length, depth, g)
    return {
        "status": "ok",
        "t_zero_s": zero,
        "quarter_period_s": quarter,
        "frequency_ratio": quarter / zero if zero else math.nan,
        "wall_time_s": result.summary["wall_time_s"],
    }


def still_water(h_over_dp: float) -> dict:
    scene = isph_jax.load_scene(
        "still-water", h_over_dp=h_over_dp, dp=0.01, tank_length=0.2, t_end=1.0, output_interval=1.0
    )
    try:
        result = isph_jax.run(scene, progress=False)
    except SimulationError as e:
        return {"status": str(e)}
    s, last = result.summary, result.frames[-1]
    fluid = last.kind == Kind.FLUID
    h0, rho, g = scene.geometry.water_depth, scene.physics.density, abs(scene.physics.gravity[1])
    speed = np.linalg.norm(last.velocity[fluid], axis=1)
    error = last.pressure[fluid] - rho * g * (h0 - last.position[fluid, 1])
    run_time = s["wall_time_s"] - s["compile_time_s"]
    return {
        "status": "ok",
        "rms_speed": float(np.sqrt(np.mean(speed**2))),
        "max_speed": float(speed.max()),
        "pressure_rms_error": float(np.sqrt(np.mean(error**2)) / (rho * g * h0)),
        "neighbour_capacity": s["neighbour_capacity"],
        "steps": s["steps"],
        "steps_per_s": s["steps"] / run_time if run_time > 0 else math.nan,
    }


SOLITARY_GAUGES = (1.0, 1.5, 3.0)


def solitary_wave(h_over_dp: float) -> dict:
    scene = isph_jax.load_scene(
        "solitary-flat",
        h_over_dp=h_over_dp,
        dp=0.02,
        flume_length=4.0,
        gauges=list(SOLITARY_GAUGES),
        t_end=3.5,
        output_interval=0.01,
    )
    with tempfile.TemporaryDirectory() as out:
        try:
            result = isph_jax.run(scene, out=out, progress=False, keep_frames=False)
        except SimulationError as e:
            return {"status": str(e)}
        series = np.loadtxt(Path(out) / "gauges.csv", delimiter=",", skiprows=1)
    s = result.summary
    H, h0, g = s["H"], s["h0"], abs(scene.physics.gravity[1])
    crests = [crest_of(series[:, 0], series[:, k + 1]) for k in range(len(SOLITARY_GAUGES))]
    (t_first, _), (t_last, _) = crests[1], crests[2]
    celerity = (SOLITARY_GAUGES[2] - SOLITARY_GAUGES[1]) / (t_last - t_first)
    return {
        "status": "ok",
        "gauges_m": list(SOLITARY_GAUGES),
        "height_over_H": [eta / H for _, eta in crests],
        "celerity_over_reference": celerity / math.sqrt(g * (h0 + H)),
        "wall_time_s": s["wall_time_s"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ratios", default="1.15,1.2,1.3,1.4", help="numerics.h_over_dp values")
    parser.add_argument("--amplitudes", default="0.003,0.006", help="sloshing amplitudes [m]")
    parser.add_argument(
        "--no-solitary", dest="solitary", action="store_false", help="skip the solitary wave (about 2 min a ratio)"
    )
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "smoothing_length.json", help="JSON file to write")
    args = parser.parse_args()
    ratios = [float(v) for v in args.ratios.split(",")]
    amplitudes = [float(v) for v in args.amplitudes.split(",")]
    rows, out = [], []
    for ratio in ratios:
        g_over_p, predicted = predicted_ratio(ratio)
        waves = {f"{a:g}": sloshing_ratio(ratio, a) for a in amplitudes}
        still = still_water(ratio)
        solitary = solitary_wave(ratio) if args.solitary else {"status": "not run"}
        out.append(
            {
                "h_over_dp": ratio,
                "shear_modulus_over_pressure": g_over_p,
                "predicted_frequency_ratio": predicted,
                "sloshing": waves,
                "still_water": still,
                "solitary_wave": solitary,
            }
        )
        rows.append(
            [
                ratio,
                g_over_p,
                predicted,
                *(w["frequency_ratio"] for w in waves.values()),
                still.get("rms_speed", math.nan),
                still.get("max_speed", math.nan),
                still.get("pressure_rms_error", math.nan),
                *solitary.get("height_over_H", [math.nan] * len(SOLITARY_GAUGES)),
                solitary.get("celerity_over_reference", math.nan),
                still.get("neighbour_capacity", "-"),
                still.get("steps_per_s", math.nan),
            ]
        )
        print(f"h/dp = {ratio:g} done", flush=True)
    headers = [
        "h/dp",
        "G/P",
        "omega ratio predicted",
        *(f"measured a = {a * 1e3:g} mm" for a in amplitudes),
        "still RMS u [m/s]",
        "still max u [m/s]",
        "still P RMS err",
        *(f"solitary H at {x:g} m" for x in SOLITARY_GAUGES),
        "solitary c / sqrt(g(h0+H))",
        "capacity",
        "steps/s",
    ]
    print(table(headers, rows))
    write_json(args.out, {"environment": environment(), "rows": out})


if __name__ == "__main__":
    main()
