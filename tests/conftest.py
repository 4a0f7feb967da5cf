"""Fixtures shared by several test modules."""

import pytest

from isph_jax import simulate
from isph_jax.scene import load_scene

SHORT_FLUME = {"dp": 0.04, "run.t_end": 1.2, "run.output_interval": 0.1, "run.checkpoint_interval": 0.0}
"""The default steep solid beach, coarse and short: the wave reaches the toe and starts up the slope."""


@pytest.fixture(scope="session")
def flume_run(tmp_path_factory):
    """Output directory of an uninterrupted run of :data:`SHORT_FLUME` (runup and gauge tables included)."""
    out = tmp_path_factory.mktemp("flume") / "run"
    simulate.run(load_scene("steep-solid-coarse", SHORT_FLUME), out=out, keep_frames=False)
    return out
