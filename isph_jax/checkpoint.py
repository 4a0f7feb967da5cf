"""Checkpoints of a run: everything the driver needs to continue exactly where it stopped.

``DIR/checkpoint.h5`` holds the particle state (every :class:`~isph_jax.state.State`
field, in the run's precision), the driver's counters (:class:`Tally`, the
number of frames written, the next output time, the neighbour capacities it
grew to), the resolved scene as TOML and a digest of the static particle data.
It is written atomically, like every output file, so a run killed while
writing one keeps the previous checkpoint.

A resumed run rebuilds the static particles from the scene, checks them
against the digest, puts the stored state back and continues: the same
compiled chunks see the same inputs, so its frames equal those of an
uninterrupted run bit for bit (on the same machine and jax version).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from .io import atomic_path
from .state import Particles, State

FILE = "checkpoint.h5"
FORMAT = 1


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be resumed: absent, unreadable, or from another scene."""


@dataclass
class Tally:
    """The driver's running totals (what ``summary.json`` reports about the steps taken)."""

    steps: int = 0
    max_residual: float = 0.0
    sum_residual: float = 0.0
    min_dt: float = math.inf
    max_dt: float = 0.0
    reallocations: int = 0
    compile_time: float = 0.0
    wall_before: float = 0.0
    """Wall seconds of the earlier sessions of a resumed run."""
    resumes: int = 0

    def add(self, stats) -> None:
        """Add a chunk's :class:`~isph_jax.simulate.ChunkStats` (already on the host)."""
        n = int(stats.steps)
        self.steps += n
        if n:
            self.max_residual = max(self.max_residual, float(stats.max_residual))
            self.sum_residual += float(stats.sum_residual)
            self.min_dt = min(self.min_dt, float(stats.min_dt))
            self.max_dt = max(self.max_dt, float(stats.max_dt))


@dataclass
class Checkpoint:
    """A run stopped between two device calls."""

    scene_toml: str
    state: State
    tally: Tally
    frames: int
    """Index of the last frame written (frames 0..frames exist)."""
    next_output: float
    row_capacity: int
    capacity: int
    particles_digest: str


def particles_digest(particles: Particles) -> str:
    """SHA-256 of the static particle arrays (kinds, mirrors, normals, rest positions, medium)."""
    h = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves(particles):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def exists(directory: str | Path) -> bool:
    return (Path(directory) / FILE).is_file()


def save(directory: str | Path, checkpoint: Checkpoint) -> Path:
    """Write ``directory/checkpoint.h5`` atomically and return its path."""
    path = Path(directory) / FILE
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["scene"] = checkpoint.scene_toml
            f.attrs["frames"] = checkpoint.frames
            f.attrs["next_output"] = checkpoint.next_output
            f.attrs["row_capacity"] = checkpoint.row_capacity
            f.attrs["capacity"] = checkpoint.capacity
            f.attrs["particles_digest"] = checkpoint.particles_digest
            tally = f.create_group("tally")
            for key, value in dataclasses.asdict(checkpoint.tally).items():
                tally.attrs[key] = value
            state = f.create_group("state")
            for key, value in checkpoint.state._asdict().items():
                state.create_dataset(key, data=np.asarray(value))
    return path


def load(directory: str | Path) -> Checkpoint:
    """Read ``directory/checkpoint.h5``; raises :class:`CheckpointError` if it is absent or unreadable."""
    path = Path(directory) / FILE
    if not path.is_file():
        raise CheckpointError(f"no checkpoint in {directory}: {FILE} not found (was the run started with this --out?)")
    try:
        with h5py.File(path, "r") as f:
            if int(f.attrs["format"]) != FORMAT:
                raise CheckpointError(
                    f"{path}: checkpoint format {int(f.attrs['format'])}, this version reads {FORMAT}"
                )
            fields = {key: jnp.asarray(f["state"][key][...]) for key in State._fields}
            tally = Tally(**{key: _plain(f["tally"].attrs[key]) for key in f["tally"].attrs})
            return Checkpoint(
                scene_toml=str(f.attrs["scene"]),
                state=State(**fields),
                tally=tally,
                frames=int(f.attrs["frames"]),
                next_output=float(f.attrs["next_output"]),
                row_capacity=int(f.attrs["row_capacity"]),
                capacity=int(f.attrs["capacity"]),
                particles_digest=str(f.attrs["particles_digest"]),
            )
    except (OSError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path} is not a readable checkpoint: {err}") from err


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value
