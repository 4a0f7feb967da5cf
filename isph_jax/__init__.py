"""isph-jax: a differentiable incompressible SPH solver for wave runup on solid and porous beaches.

Importing the package enables float64 in JAX (``jax_enable_x64``): float64 is
the default precision of every scene, and float32 scenes still keep time in
float64.

Quick use::

    import isph_jax as isph
    scene = isph.load_scene("dam-break", dp=0.01, t_end=0.3)
    result = isph.run(scene, out="runs/dam-break")
    run = isph.read_run("runs/dam-break")
    isph.resume("runs/dam-break", {"run.t_end": 0.5})  # continue from its checkpoint
"""

import jax

jax.config.update("jax_enable_x64", True)

from .checkpoint import CheckpointError  # noqa: E402
from .io import RunOutput, read_run  # noqa: E402
from .scene import Scene, SceneError, builtin_scenes, load_scene, scene_to_toml  # noqa: E402
from .simulate import Frame, RunInterrupted, RunResult, SimulationError, prepare, resume, run  # noqa: E402
from .state import Kind  # noqa: E402

__all__ = [
    "CheckpointError",
    "Frame",
    "Kind",
    "RunInterrupted",
    "RunOutput",
    "RunResult",
    "Scene",
    "SceneError",
    "SimulationError",
    "builtin_scenes",
    "load_scene",
    "prepare",
    "read_run",
    "resume",
    "run",
    "scene_to_toml",
]
