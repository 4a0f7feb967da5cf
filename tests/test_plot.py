"""Figures: every scene family draws, the figures show what they claim, the CLI writes the files.

A figure is checked for content, not pixels: the particles drawn are the
frame's particles (every fluid particle in the view is one marker, coloured
by the field's values), the colour bar names the field with its unit, the
runup curve is the run's runup.csv, and the written files decode to images
with more than a background colour in them.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread
from PIL import Image

from isph_jax import plot, simulate
from isph_jax.io import RunWriter, read_run
from isph_jax.scene import FAMILIES, load_scene, scene_to_toml
from isph_jax.scene.build import build_layout
from isph_jax.state import Kind

SMALL_SCENES = ("poiseuille", "porous-dam-break", "porous-channel")
"""Families whose geometry is too small for dp = 0.04 m: drawn at their default spacing."""


def _initial_frame_run(directory, family):
    """A run directory holding the initial layout of ``family`` as its one frame (no time stepping)."""
    scene = load_scene(family, {} if family in SMALL_SCENES else {"numerics.dp": 0.04})
    layout = build_layout(scene)
    medium = simulate.host_medium(scene, simulate.medium_of(scene, layout))
    n = len(layout.kind)
    frame = simulate.Frame(
        time=0.0,
        position=layout.position,
        velocity=layout.velocity,
        pressure=layout.pressure,
        kind=layout.kind.astype(np.int8),
        free_surface=np.zeros(n, bool),
        porosity=None if medium is None else np.where(layout.kind == Kind.FLUID, medium.porosity(layout.position), 1),
    )
    writer = RunWriter(directory, scene_to_toml(scene))
    writer.write_frame(0, frame)
    writer.write_summary({"scene": scene.name, "h": simulate.smoothing_length(scene)})
    return scene, layout


def _fluid_markers(fig):
    """The one scatter with colour values (the fluid particles) of a frame figure."""
    ax = fig.axes[0]
    coloured = [c for c in ax.collections if c.get_array() is not None]
    assert len(coloured) == 1
    return ax, coloured[0]


def _visible(points, ax):
    (x0, x1), (z0, z1) = ax.get_xlim(), ax.get_ylim()
    return (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= z0) & (points[:, 1] <= z1)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_every_family_draws_its_frame(tmp_path, family):
    _, layout = _initial_frame_run(tmp_path, family)
    porous = layout.porous is not None
    fields = ("pressure", "speed", "kind") + (("porosity",) if porous else ())
    fluid = layout.kind == Kind.FLUID
    for field in fields:
        fig = plot.frame_figure(tmp_path, field=field)
        if field != "kind":
            ax, markers = _fluid_markers(fig)
            shown = markers.get_offsets()
            np.testing.assert_array_equal(shown, layout.position[fluid])
            # The view contains the water the zoom is about (all of it, or the part on the beach).
            inside = _visible(layout.position[fluid], ax)
            assert inside.mean() > (0.2 if layout.beach is not None else 0.999)
            label = markers.colorbar.ax.get_ylabel()
            assert label == plot.FIELDS[field][0] and label.endswith("]")  # named, with its unit
            if field == "pressure":
                np.testing.assert_array_equal(markers.get_array(), layout.pressure[fluid])
        path = plot.save(fig, tmp_path / f"{field}.png", dpi=60)
        image = imread(path)
        assert image.shape[0] > 50 and image.shape[1] > 50
        assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 20
    ax = plot.frame_figure(tmp_path).axes[0]
    if porous:
        # The outline of each porous region is drawn as a closed line.
        outlines = [ln for ln in ax.lines if np.array_equal(ln.get_xydata()[0], ln.get_xydata()[-1])]
        assert len(outlines) == len(layout.porous.polygons)
    level = layout.still_depth or (layout.built or {}).get("water_depth")
    if level:
        assert any(np.allclose(ln.get_ydata(), level) for ln in ax.lines)


def test_porosity_of_a_solid_scene_is_refused(tmp_path):
    _initial_frame_run(tmp_path, "dam-break")
    with pytest.raises(plot.PlotError, match=r"field = 'porosity'.*no porous medium"):
        plot.frame_figure(tmp_path, field="porosity")
    with pytest.raises(plot.PlotError, match=r"frame = 5: .* has 1 frames"):
        plot.frame_figure(tmp_path, frame=5)
    with pytest.raises(plot.PlotError, match=r"zoom = 'beach'.*no beach"):
        plot.frame_figure(tmp_path, zoom="beach")


def test_runup_and_gauge_series_are_the_run_tables(flume_run):
    summary = json.loads((flume_run / "summary.json").read_text())
    table = np.loadtxt(flume_run / "runup.csv", delimiter=",", skiprows=1)
    ax = plot.runup_figure(flume_run).axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_xydata(), table)
    # A dashed line per runup law at its prediction.
    for value in summary["laws_runup_over_h0"].values():
        assert any(np.allclose(ln.get_ydata(), value * summary["h0"]) for ln in ax.lines)
    gauges = np.loadtxt(flume_run / "gauges.csv", delimiter=",", skiprows=1)
    ax = plot.gauges_figure(flume_run).axes[0]
    for k in range(gauges.shape[1] - 1):
        np.testing.assert_array_equal(ax.lines[k].get_ydata(), gauges[:, k + 1])


def test_animation_has_a_frame_per_output(flume_run, tmp_path):
    path = plot.animate(flume_run, tmp_path / "run.gif", field="speed", dpi=40)
    with Image.open(path) as gif:
        assert gif.n_frames == len(read_run(flume_run))
        sizes = set()
        for i in range(gif.n_frames):
            gif.seek(i)
            sizes.add(gif.size)
        assert len(sizes) == 1


def test_sweep_figure_draws_each_group(tmp_path):
    rows = [
        {
            "porous.permeability": kp,
            "wave.height_ratio": eps,
            "status": "ok",
            "permeability": kp,
            "runup_over_h0": r,
            "solid_runup_over_h0": rs,
        }
        for eps, rs in ((0.163, 0.44), (0.25, 0.6))
        for kp, r in ((1e-10, 0.2), (1e-7, 0.25), (1e-4, 0.3))
    ]
    rows.append({**rows[0], "status": "failed: x", "runup_over_h0": None})
    grid = {"porous.permeability": [1e-10, 1e-7, 1e-4], "wave.height_ratio": [0.163, 0.25]}
    (tmp_path / "results.json").write_text(json.dumps({"grid": grid, "rows": rows}))
    ax = plot.sweep_figure(tmp_path).axes[0]
    assert ax.get_xscale() == "log"
    curves = [ln for ln in ax.lines if len(ln.get_xdata()) == 3]
    assert len(curves) == 2
    np.testing.assert_array_equal(curves[0].get_xdata(), [1e-10, 1e-7, 1e-4])
    assert {0.44, 0.6} <= {float(ln.get_ydata()[0]) for ln in ax.lines if len(ln.get_xdata()) == 2}


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "isph_jax.cli", *args], capture_output=True, text=True)


def test_cli_writes_png_pdf_and_gif(flume_run, tmp_path):
    for what, name in (("frame", "f.png"), ("runup", "r.pdf"), ("gauges", "g.svg"), ("animation", "a.gif")):
        out = tmp_path / name
        proc = _cli("plot", str(flume_run), "--what", what, "--output", str(out), "--dpi", "50")
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == str(out) and out.stat().st_size > 1000
    assert (tmp_path / "r.pdf").read_bytes().startswith(b"%PDF")
    proc = _cli("plot", str(flume_run), "--output", str(tmp_path / "x.jpg"))
    assert proc.returncode == 2 and "format 'jpg'" in proc.stderr
    proc = _cli("plot", str(tmp_path), "--what", "runup")
    assert proc.returncode == 2 and "no particles.h5" in proc.stderr
