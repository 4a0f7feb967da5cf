"""Scene description: typed TOML scenes validated before any compute.

See :mod:`isph_jax.scene.schema` for the format and the family registry.
"""

from .schema import (
    FAMILIES,
    Family,
    Field,
    Range,
    Scene,
    SceneError,
    Section,
    builtin_scenes,
    describe_fields,
    length,
    load_scene,
    parse_set_options,
    scene_to_toml,
    smoothing_length,
)

__all__ = [
    "FAMILIES",
    "Family",
    "Field",
    "Range",
    "Scene",
    "SceneError",
    "Section",
    "builtin_scenes",
    "describe_fields",
    "length",
    "load_scene",
    "parse_set_options",
    "scene_to_toml",
    "smoothing_length",
]
