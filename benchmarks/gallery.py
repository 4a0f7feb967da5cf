"""Make the README's gallery: figures of small runs, drawn with ``isph_jax.plot``.

Runs (into ``--work``, default ``runs/gallery``; reused when already finished there):

- ``dam-break``: the default column (dp = 0.0073 m) to 0.4 s;
- ``steep-solid``: H/h0 = 0.163 on the 1:2.08 solid beach, dp = 0.02 m, wave started from its profile;
- ``steep-porous-beach``: the same wave on the permeable beach (Kp = 3.02e-7 m^2, Nw = 0.49);
- ``mild-porous-layer``: the porous layer over the 1:20 slope, its initial particles (no time stepping).

and writes PNGs to ``docs/gallery/`` (``--out``). About 10 minutes on two CPU cores.

Run::

    python benchmarks/gallery.py
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from isph_jax import load_scene, plot, simulate
from isph_jax.io import RunWriter
from isph_jax.scene import scene_to_toml, smoothing_length
from isph_jax.scene.build import build_layout
from isph_jax.state import Kind

ROOT = Path(__file__).resolve().parents[1]
PROFILE = {"wave.generation": "profile", "wave.crest_x": 1.7, "wave.tail_length": 0.4, "wave.gauges": [1.8, 2.0]}
RUNS = {
    "dam-break": ("dam-break", {"run.t_end": 0.4, "run.output_interval": 0.02}),
    "steep-solid": ("steep-solid", {"numerics.dp": 0.02, **PROFILE, "run.t_end": 1.2, "run.output_interval": 0.02}),
    "steep-porous-beach": (
        "steep-porous-beach",
        {"numerics.dp": 0.02, **PROFILE, "run.t_end": 1.2, "run.output_interval": 0.02},
    ),
}


def finished(directory: Path) -> bool:
    summary = directory / "summary.json"
    return summary.exists() and json.loads(summary.read_text()).get("status") == "ok"


def run(work: Path, name: str) -> Path:
    family, overrides = RUNS[name]
    out = work / name
    scene = load_scene(family, overrides)
    stored = out / "scene.txt"
    if finished(out) and stored.exists() and stored.read_text() == scene_to_toml(scene):
        print(f"{name}: reusing {out}")
        return out
    print(f"{name}: running into {out}", flush=True)
    simulate.run(scene, out=out, keep_frames=False, progress=True)
    stored.write_text(scene_to_toml(scene))
    return out


def initial_frame(work: Path, family: str, overrides: dict) -> Path:
    """A run directory whose one frame is the scene's initial layout (to draw geometry without stepping)."""
    scene = load_scene(family, overrides)
    layout = build_layout(scene)
    medium = simulate.host_medium(scene, simulate.medium_of(scene, layout))
    fluid = layout.kind == Kind.FLUID
    out = work / f"{family}-initial"
    writer = RunWriter(out, scene_to_toml(scene))
    writer.write_frame(
        0,
        simulate.Frame(
            0.0,
            layout.position,
            layout.velocity,
            layout.pressure,
            layout.kind.astype(np.int8),
            np.zeros(len(fluid), bool),
            None if medium is None else np.where(fluid, medium.porosity(layout.position), 1.0),
        ),
    )
    writer.write_summary({"scene": scene.name, "h": smoothing_length(scene)})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", type=Path, default=ROOT / "runs" / "gallery")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "gallery")
    p.add_argument("--dpi", type=int, default=110)
    args = p.parse_args()
    out, dpi = args.out, args.dpi

    dam = run(args.work, "dam-break")
    plot.save(plot.frame_figure(dam, time=0.16, field="speed"), out / "dam-break-speed.png", dpi=dpi)
    plot.save(plot.frame_figure(dam, time=0.3, field="pressure"), out / "dam-break-pressure.png", dpi=dpi)

    solid = run(args.work, "steep-solid")
    t_max = json.loads((solid / "summary.json").read_text())["runup_time_s"]
    plot.save(plot.frame_figure(solid, time=t_max, field="speed"), out / "steep-solid-runup.png", dpi=dpi)
    plot.save(plot.runup_figure(solid), out / "steep-solid-runup-series.png", dpi=dpi)
    plot.save(plot.gauges_figure(solid), out / "steep-solid-gauges.png", dpi=dpi)

    porous = run(args.work, "steep-porous-beach")
    t_max = json.loads((porous / "summary.json").read_text())["runup_time_s"]
    plot.save(plot.frame_figure(porous, time=t_max, field="porosity"), out / "porous-beach-porosity.png", dpi=dpi)
    plot.save(plot.frame_figure(porous, time=t_max, field="pressure"), out / "porous-beach-pressure.png", dpi=dpi)

    layer = initial_frame(args.work, "mild-porous-layer", {"numerics.dp": 0.02})
    plot.save(plot.frame_figure(layer, field="porosity", zoom="all"), out / "mild-porous-layer.png", dpi=dpi)
    for path in sorted(out.glob("*.png")):
        print(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)


if __name__ == "__main__":
    main()
