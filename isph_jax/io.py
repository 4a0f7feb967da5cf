"""Run output: HDF5 frames, the summary, and reading a run back.

Layout of an output directory ``DIR``:

- ``DIR/particles.h5``: root attribute ``scene`` (the resolved scene as TOML)
  and a group ``/frames/NNNNNN`` per output frame with attribute ``time`` and
  datasets ``position [n,2]``, ``velocity [n,2]``, ``pressure [n]``,
  ``kind [n]`` int8 (0 fluid, 1 wall, 2 dummy, 3 porous),
  ``free_surface [n]`` and, in scenes with a porous medium, ``porosity [n]``
  (the apparent porosity Nw_i, 1 in clear water and for the boundary).
- ``DIR/frames/NNNNNN.h5``: the data of each frame. ``/frames/NNNNNN`` in
  ``particles.h5`` is an HDF5 external link to it, which h5py and h5dump
  follow transparently. ``free_surface`` is stored as uint8 (0/1), which
  every HDF5 reader understands (h5py's bool is an HDF5 enum);
  :meth:`RunOutput.frame` returns it as bool.
- ``DIR/particles.xdmf``: XDMF 3 describing every frame as a polyvertex
  grid (2-D geometry ``XY``) over the frame files' datasets, a temporal
  collection that ParaView (``Xdmf3ReaderS``) opens as a time series with
  pressure, velocity, kind, the free-surface flag and the porosity; no data
  is copied.
- ``DIR/summary.json``; for flumes ``DIR/runup.csv`` (time, runup) and
  ``DIR/gauges.csv`` (time, surface elevation at each gauge).

Every file is written to a temporary name and renamed into place
(``os.replace`` is atomic), and ``particles.h5`` is rewritten after each
frame. An interrupted or killed run therefore never leaves a half-written
file: the frames written before the interruption stay readable.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)

FRAME_FIELDS = ("position", "velocity", "pressure", "kind", "free_surface")


@contextmanager
def atomic_path(path: Path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes the file private (0600); give it the mode an open() would have.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def frame_name(index: int) -> str:
    return f"{index:06d}"


class RunWriter:
    """Writes the frames and summary of one run into ``directory``."""

    def __init__(self, directory: str | Path, scene_toml: str):
        self.directory = Path(directory)
        (self.directory / "frames").mkdir(parents=True, exist_ok=True)
        self.scene_toml = scene_toml
        self.frames: list[tuple[str, float, dict]] = []

    @classmethod
    def reopen(cls, directory: str | Path, scene_toml: str, last: int) -> RunWriter:
        """The writer of an interrupted run in ``directory``, keeping frames ``0..last``.

        Later frame files (written after the checkpoint the run resumes from)
        and temporary files left by a killed write are removed; the index and
        the XDMF are rewritten.
        """
        writer = cls(directory, scene_toml)
        frames_dir = writer.directory / "frames"
        for stale in list(frames_dir.glob(".*.tmp")) + list(writer.directory.glob(".*.tmp")):
            stale.unlink()
        for path in sorted(frames_dir.glob("*.h5")):
            if not path.stem.isdigit() or int(path.stem) > last:
                path.unlink()
                continue
            with h5py.File(path, "r") as f:
                shapes = {key: (f[key].shape, f[key].dtype) for key in f}
                writer.frames.append((path.stem, float(f.attrs["time"]), shapes))
        if [name for name, _, _ in writer.frames] != [frame_name(i) for i in range(last + 1)]:
            raise FileNotFoundError(f"{frames_dir}: frames 0..{last} of the checkpoint are not all there")
        writer._write_index()
        writer._write_xdmf()
        return writer

    def write_frame(self, index: int, frame) -> None:
        """Write one frame (an object with ``time`` and the fields of :data:`FRAME_FIELDS`)."""
        name = frame_name(index)
        arrays = {key: np.asarray(getattr(frame, key)) for key in FRAME_FIELDS}
        if getattr(frame, "porosity", None) is not None:
            arrays["porosity"] = np.asarray(frame.porosity)
        arrays["free_surface"] = arrays["free_surface"].astype(np.uint8)
        with atomic_path(self.directory / "frames" / f"{name}.h5") as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["time"] = float(frame.time)
                for key, value in arrays.items():
                    f.create_dataset(key, data=value)
        shapes = {key: (value.shape, value.dtype) for key, value in arrays.items()}
        self.frames = [fr for fr in self.frames if fr[0] != name] + [(name, float(frame.time), shapes)]
        self._write_index()
        self._write_xdmf()

    def _write_index(self) -> None:
        with atomic_path(self.directory / "particles.h5") as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["scene"] = self.scene_toml
                group = f.create_group("frames")
                for name, _, _ in self.frames:
                    group[name] = h5py.ExternalLink(f"frames/{name}.h5", "/")

    def _write_xdmf(self) -> None:
        with atomic_path(self.directory / "particles.xdmf") as tmp:
            tmp.write_text(xdmf_text(self.frames))

    def write_summary(self, summary: dict) -> None:
        write_json(self.directory / "summary.json", summary)


XDMF_ATTRIBUTES = (
    ("pressure", "Scalar"),
    ("velocity", "Vector"),
    ("kind", "Scalar"),
    ("free_surface", "Scalar"),
    ("porosity", "Scalar"),
)
"""Frame datasets described as XDMF attributes where the frame has them (position is the geometry)."""


def _xdmf_item(path: str, shape: tuple[int, ...], dtype: np.dtype) -> str:
    kind = {"f": "Float", "i": "Int", "u": "UInt"}[dtype.kind]
    if dtype.itemsize == 1:
        kind = "Char" if dtype.kind == "i" else "UChar"
    dims = " ".join(str(d) for d in shape)
    return (
        f'<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="{dtype.itemsize}" Format="HDF">{path}</DataItem>'
    )


def xdmf_text(frames) -> str:
    """XDMF 3 of ``frames`` (``(name, time, {field: (shape, dtype)})``): a temporal collection of polyvertex grids."""
    lines = [
        '<?xml version="1.0" ?>',
        '<Xdmf Version="3.0">',
        "  <Domain>",
        '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">',
    ]
    for name, time, shapes in frames:
        source = f"frames/{name}.h5"
        n = shapes["position"][0][0]
        lines += [
            f'      <Grid Name="frame {name}" GridType="Uniform">',
            f'        <Time Value="{time:.17g}"/>',
            f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>',
            '        <Geometry GeometryType="XY">',
            "          " + _xdmf_item(f"{source}:/position", *shapes["position"]),
            "        </Geometry>",
        ]
        for key, kind in XDMF_ATTRIBUTES:
            if key not in shapes:
                continue
            lines += [
                f'        <Attribute Name="{key}" AttributeType="{kind}" Center="Node">',
                "          " + _xdmf_item(f"{source}:/{key}", *shapes[key]),
                "        </Attribute>",
            ]
        lines.append("      </Grid>")
    lines += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
    return "\n".join(lines)


@dataclass
class RunOutput:
    """A finished (or interrupted) run read back from its directory."""

    directory: Path
    scene_toml: str
    summary: dict
    times: np.ndarray
    names: list[str]

    def __len__(self) -> int:
        return len(self.names)

    def frame(self, i: int) -> dict:
        """Fields of frame ``i`` (negative counts from the end) as numpy arrays, plus ``time``."""
        name = self.names[i]
        with h5py.File(self.directory / "particles.h5", "r") as f:
            g = f["frames"][name]
            out = {key: g[key][...] for key in FRAME_FIELDS}
            out["free_surface"] = out["free_surface"].astype(bool)
            if "porosity" in g:
                out["porosity"] = g["porosity"][...]
            out["time"] = float(g.attrs["time"])
        return out

    @property
    def scene(self):
        """The resolved scene the run used."""
        import tomllib

        from .scene import load_scene

        return load_scene(tomllib.loads(self.scene_toml))


def read_run(directory: str | Path) -> RunOutput:
    """Open the output of a run: scene, summary and an index of its frames."""
    directory = Path(directory)
    with h5py.File(directory / "particles.h5", "r") as f:
        scene_toml = str(f.attrs["scene"])
        names = sorted(f["frames"].keys())
        times = np.array([float(f["frames"][n].attrs["time"]) for n in names])
    summary_path = directory / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return RunOutput(directory, scene_toml, summary, times, names)


def write_csv(path: Path, header: list[str], rows) -> None:
    """Write a CSV table atomically (numbers with 9 significant digits, ``nan`` for missing)."""
    lines = [",".join(header)] + [",".join(f"{float(v):.9g}" for v in row) for row in rows]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
