"""Tests of the scene schema: loading, validation messages, overrides, round trip."""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from isph_jax.scene import (
    FAMILIES,
    Family,
    Field,
    Scene,
    SceneError,
    builtin_scenes,
    describe_fields,
    length,
    load_scene,
    parse_set_options,
    scene_to_toml,
)


def error_of(source: Any, overrides: dict[str, Any] | None = None) -> SceneError:
    """The SceneError raised by loading ``source`` with ``overrides``."""
    with pytest.raises(SceneError) as info:
        load_scene(source, overrides)
    return info.value


def with_section(family: str, section: str, **values: Any) -> dict[str, Any]:
    """A dict scene of ``family`` giving ``values`` in ``section``."""
    return {"scene": family, section: values}


# --------------------------------------------------------------------------
# Built-ins and defaults


def test_builtin_scenes_listed_with_descriptions() -> None:
    scenes = builtin_scenes()
    assert set(scenes) == {
        "still-water",
        "sloshing-tank",
        "dam-break",
        "poiseuille",
        "steep-solid",
        "steep-solid-coarse",
        "mild-solid",
        "solitary-flat",
        "steep-porous-beach",
        "mild-porous-beach",
        "steep-porous-layer",
        "mild-porous-layer",
        "porous-still-water",
        "porous-dam-break",
        "porous-channel",
    }
    assert all(isinstance(d, str) and d and "\n" not in d for d in scenes.values())


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_every_builtin_loads(name: str) -> None:
    scene = load_scene(name)
    assert scene.family in FAMILIES
    assert scene.name == name
    assert scene.description == builtin_scenes()[name]
    assert scene.dtype == "float64"


def test_family_defaults_apply() -> None:
    dam = load_scene("dam-break")
    assert dam.numerics.dp == 0.0073
    assert dam.numerics.dt_max == 2.5e-4
    assert dam.run.t_end == 0.4 and dam.run.output_interval == 0.01
    assert dam.physics.turbulence is True
    assert dam.geometry.column_width == 0.146

    still = load_scene({"scene": "still-water"})
    assert still.physics.turbulence is False
    assert still.run.output_interval == 0.1
    assert still.geometry.water_depth == 0.4

    pois = load_scene("poiseuille")
    assert pois.physics.gravity == (1.0e-4, 0.0)
    assert pois.numerics.dp == 2.5e-5
    assert pois.numerics.dt_max == 1.0e-4
    assert pois.geometry.channel_length == 4.0e-4
    # A common default no family overrides.
    assert pois.numerics.ppe_maxiter == 1000 and isinstance(pois.numerics.ppe_maxiter, int)


def test_builtin_files_only_hold_non_default_values() -> None:
    from importlib import resources

    # A built-in named after its family shows the family defaults; variants (other names) may set fields.
    for name in builtin_scenes():
        text = (resources.files("isph_jax.scene") / "builtin" / f"{name}.toml").read_text()
        raw = tomllib.loads(text)
        if raw["scene"] == name:
            assert set(raw) <= {"scene", "description"}


def test_scene_is_immutable_with_attribute_and_item_access() -> None:
    scene = load_scene("dam-break")
    assert scene.numerics["dp"] == scene.numerics.dp
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.name = "x"  # type: ignore[misc]
    with pytest.raises(AttributeError):
        scene.numerics.dp = 0.1
    with pytest.raises(TypeError):
        scene.numerics["dp"] = 0.1  # type: ignore[index]
    with pytest.raises(AttributeError, match="no field 'dpp'"):
        _ = scene.numerics.dpp


def test_to_dict_fills_every_field() -> None:
    scene = load_scene({"scene": "still-water"})
    d = scene.to_dict()
    assert list(d) == ["scene", "name", "dtype", "description", "geometry", "physics", "numerics", "run"]
    rows = describe_fields("still-water")
    for dotted, _type, default, _allowed, _doc in rows:
        section, _, key = dotted.rpartition(".")
        value = d[section][key] if section else d[key]
        assert value == (list(default) if isinstance(default, tuple) else default)
    assert d["physics"]["gravity"] == [0.0, -9.81]


def test_describe_fields_rows() -> None:
    rows = {r[0]: r for r in describe_fields("dam-break")}
    assert rows["numerics.dp"][1:4] == ("float", 0.0073, "> 0 [m]")
    assert rows["numerics.theta"][3] == "in [0.8, 1.0)"
    assert rows["physics.turbulence"][1] == "bool"
    assert "geometry.column_width" in rows and "geometry.water_depth" not in rows
    assert all(r[4] for r in rows.values())


# --------------------------------------------------------------------------
# Round trip and files


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_toml_round_trip(name: str, tmp_path: Path) -> None:
    scene = load_scene(
        name,
        {"dp": 0.005 if name != "poiseuille" else 2.0e-5, "dtype": "float32", "name": "my run", "gravity": [0.1, -3]},
    )
    text = scene_to_toml(scene)
    assert list(tomllib.loads(text)) == [
        "scene",
        "name",
        "dtype",
        "description",
        "geometry",
        *(["wave"] if scene.wave else []),
        *(["porous"] if scene.porous else []),
        "physics",
        "numerics",
        "run",
    ]
    assert load_scene(tomllib.loads(text)) == scene
    path = tmp_path / "scene.toml"
    path.write_text(text)
    assert load_scene(path) == scene
    assert load_scene(scene.to_dict()) == scene


def test_toml_file_on_disk_loads(tmp_path: Path) -> None:
    path = tmp_path / "tank.toml"
    path.write_text('scene = "still-water"\nname = "deep tank"\n[geometry]\nwater_depth = 0.5\n[numerics]\ndp = 0.02\n')
    for source in (path, str(path)):
        scene = load_scene(source)
        assert scene.name == "deep tank"
        assert scene.geometry.water_depth == 0.5
        assert scene.numerics.dp == 0.02
        assert scene.description == FAMILIES["still-water"].description
    # A file without the .toml suffix loads too when it exists.
    bare = tmp_path / "tank"
    bare.write_text(path.read_text())
    assert load_scene(str(bare)) == load_scene(path)


def test_bad_files_are_scene_errors(tmp_path: Path) -> None:
    assert "cannot read scene file" in str(error_of(tmp_path / "missing.toml"))
    broken = tmp_path / "broken.toml"
    broken.write_text("scene = \n")
    assert "is not valid TOML" in str(error_of(broken))
    assert "unknown scene 'dam-brake' (did you mean 'dam-break'?)" in str(error_of("dam-brake"))


# --------------------------------------------------------------------------
# Malformed input: each message names the field, the value and what is allowed


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        (with_section("dam-break", "numerics", dp=-0.01), "numerics.dp = -0.01: must be > 0 [m]"),
        (with_section("dam-break", "run", t_end=0.0), "run.t_end = 0.0: must be > 0 [s]"),
        (with_section("dam-break", "numerics", theta=1.0), "numerics.theta = 1.0: must be in [0.8, 1.0)"),
        (with_section("dam-break", "numerics", cfl=0), "numerics.cfl = 0: must be in (0, 1]"),
        (with_section("dam-break", "numerics", ppe_maxiter=0), "numerics.ppe_maxiter = 0: must be >= 1"),
        (with_section("dam-break", "numerics", dp="0.01"), "numerics.dp = '0.01': expected a number [m]"),
        (
            with_section("dam-break", "physics", turbulence=1.0),
            "physics.turbulence = 1.0: expected a boolean (true/false)",
        ),
        (
            with_section("dam-break", "physics", turbulence="yes"),
            "physics.turbulence = 'yes': expected a boolean (true/false)",
        ),
        (
            with_section("dam-break", "physics", density=True),
            "physics.density = true: expected a number, not a boolean [kg/m^3]",
        ),
        (with_section("dam-break", "numerics", ppe_maxiter=10.5), "numerics.ppe_maxiter = 10.5: expected an integer"),
        (
            with_section("dam-break", "physics", gravity=[0.0, -9.81, 0.0]),
            "physics.gravity = [0.0, -9.81, 0.0]: expected a 2-vector of numbers, got 3 components",
        ),
        (
            with_section("dam-break", "physics", gravity=[0.0, float("nan")]),
            "physics.gravity = [0.0, nan]: expected a 2-vector of finite numbers",
        ),
        (
            with_section("dam-break", "physics", viscosity=float("inf")),
            "physics.viscosity = inf: must be a finite number [m^2/s]",
        ),
        ({"scene": "dam-break", "dtype": "float16"}, 'dtype = \'float16\': must be one of "float64" | "float32"'),
        (
            with_section("dam-break", "numerics", dpp=0.01),
            (
                "unknown key 'numerics.dpp' (did you mean 'numerics.dp'?); "
                "allowed keys in [numerics]: cfl, chunk_steps, dp, dt_init,"
            ),
        ),
        (
            {"scene": "dam-break", "numeric": {"dp": 0.01}},
            (
                "unknown section [numeric] (did you mean [numerics]?); "
                "allowed sections: [geometry], [wave], [porous], [physics], [numerics], [run]"
            ),
        ),
        ({"scene": "dam-break", "dp": 0.01}, "unknown key 'dp' (did you mean 'numerics.dp'?); allowed top-level keys:"),
        ({"scene": "dam-break", "physics": 3}, "physics = 3: expected a table [physics]"),
        (
            {"scene": "dambreak"},
            (
                "unknown scene family 'dambreak' (did you mean 'dam-break'?); "
                "built-in families: dam-break, mild-porous-beach, mild-porous-layer, mild-solid, poiseuille, "
                "porous-channel, porous-dam-break, porous-still-water, sloshing-tank, solitary-flat, "
                "steep-porous-beach, steep-porous-layer, steep-solid, still-water"
            ),
        ),
        ({"name": "x"}, "missing key 'scene'"),
        (
            with_section("still-water", "geometry", water_depth=0.7),
            ("geometry.water_depth = 0.7 is above geometry.tank_height = 0.6: the water must fit in the tank"),
        ),
        (
            with_section("dam-break", "geometry", column_width=0.6),
            (
                "geometry.column_width = 0.6 is not below geometry.tank_length = 0.584: "
                "the column must be narrower than the tank"
            ),
        ),
        (
            with_section("dam-break", "geometry", column_height=0.6),
            "geometry.column_height = 0.6 is above geometry.tank_height = 0.584",
        ),
        (
            with_section("dam-break", "numerics", dt_min=1e-2),
            ("numerics.dt_min = 0.01 is above numerics.dt_max = 0.00025: need dt_min <= dt_init <= dt_max"),
        ),
        (
            with_section("dam-break", "numerics", dt_init=1e-2),
            "numerics.dt_init = 0.01 is above numerics.dt_max = 0.00025",
        ),
        (
            with_section("dam-break", "numerics", ppe_tol=1e-3),
            "numerics.ppe_tol = 0.001 is above numerics.ppe_max_residual = 0.0001",
        ),
        (with_section("dam-break", "run", output_interval=1.0), "run.output_interval = 1.0 is above run.t_end = 0.4"),
        (
            with_section("still-water", "geometry", tank_length=0.015),
            (
                "geometry.tank_length = 0.015 is below 2 * numerics.dp = 0.02 (numerics.dp = 0.01): "
                "the geometry must be at least 2 particles across"
            ),
        ),
        (
            with_section("poiseuille", "geometry", channel_height=1.5e-4),
            ("geometry.channel_height = 0.00015 is below 8 * numerics.dp = 0.0002 (numerics.dp = 2.5e-05)"),
        ),
        (
            with_section("poiseuille", "geometry", channel_length=1.0e-4),
            (
                "geometry.channel_length = 0.0001 is below 4 * numerics.h_over_dp * numerics.dp = "
                "0.00012 (numerics.h_over_dp = 1.2, numerics.dp = 2.5e-05): "
                "the periodic length must hold at least two kernel supports"
            ),
        ),
    ],
)
def test_malformed_input_message(source: dict[str, Any], expected: str) -> None:
    assert expected in str(error_of(source))


def test_several_errors_reported_at_once() -> None:
    err = error_of(
        {
            "scene": "dam-break",
            "physics": {"turbulence": "yes"},
            "numerics": {"dp": -0.01, "theta": 1.0, "dpp": 1},
            "run": {"t_end": 0},
        }
    )
    assert len(err.problems) == 5
    assert str(err) == "\n".join(err.problems)
    for text in (
        "physics.turbulence = 'yes'",
        "numerics.dp = -0.01",
        "numerics.theta = 1.0",
        "unknown key 'numerics.dpp'",
        "run.t_end = 0: must be > 0 [s]",
    ):
        assert text in str(err)


def test_exact_bounds_are_accepted() -> None:
    scene = load_scene(
        "dam-break",
        {"theta": 0.8, "h_over_dp": 2.0, "gamma": 0, "cfl": 1, "column_height": 0.584, "output_interval": 0.4},
    )
    assert scene.numerics.theta == 0.8 and scene.numerics.gamma == 0.0
    assert isinstance(scene.numerics.cfl, float)
    # channel_length == 4 * h_over_dp * dp exactly, up to rounding.
    assert load_scene("poiseuille", {"channel_length": 4 * 1.2 * 2.5e-5})


# --------------------------------------------------------------------------
# Overrides


def test_overrides_dotted_bare_and_keyword() -> None:
    scene = load_scene("dam-break", {"numerics.dp": 0.005, "t_end": 0.2}, viscosity=2e-6)
    assert scene.numerics.dp == 0.005
    assert scene.run.t_end == 0.2
    assert scene.physics.viscosity == 2e-6
    # The source file values stay where not overridden.
    assert scene.run.output_interval == 0.01


def test_cli_string_overrides_parsed_by_type() -> None:
    overrides = parse_set_options(
        [
            "dp=0.005",
            "numerics.theta = 0.98",
            "turbulence=false",
            "gravity=[0, -1.5]",
            "ppe_maxiter=50",
            "dtype=float32",
            "name=a = b",
            "density=998",
        ]
    )
    assert overrides["name"] == "a = b"
    scene = load_scene("dam-break", overrides)
    assert scene.numerics.dp == 0.005
    assert scene.numerics.theta == 0.98
    assert scene.physics.turbulence is False
    assert scene.physics.gravity == (0.0, -1.5)
    assert scene.numerics.ppe_maxiter == 50 and isinstance(scene.numerics.ppe_maxiter, int)
    assert scene.dtype == "float32"
    assert scene.name == "a = b"
    assert scene.physics.density == 998.0 and isinstance(scene.physics.density, float)
    assert load_scene("dam-break", {"gravity": "0,-1.5"}).physics.gravity == (0.0, -1.5)
    assert load_scene("dam-break", {"turbulence": "True"}).physics.turbulence is True


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"dp": "abc"}, "numerics.dp = 'abc': expected a number [m]"),
        ({"dp": "-0.01"}, "numerics.dp = -0.01: must be > 0 [m]"),
        ({"turbulence": "yes"}, "physics.turbulence = 'yes': expected a boolean (true/false)"),
        ({"ppe_maxiter": "1.5"}, "numerics.ppe_maxiter = '1.5': expected an integer"),
        ({"gravity": "0,1,2"}, "physics.gravity = [0.0, 1.0, 2.0]: expected a 2-vector"),
        ({"density": True}, "physics.density = true: expected a number, not a boolean"),
        ({"dpp": 0.01}, "unknown key 'dpp' (did you mean 'dp'?)"),
        ({"numerics.dpp": 0.01}, "unknown key 'numerics.dpp' (did you mean 'numerics.dp'?)"),
        ({"numeric.dp": 0.01}, "unknown section [numeric] in override key 'numeric.dp' (did you mean [numerics]?)"),
        (
            {"geometry.water_depth": 0.1},
            ("unknown key 'geometry.water_depth'; allowed keys in [geometry]: column_height, column_width,"),
        ),
        ({"dp": 0.01, "numerics.dp": 0.02}, "numerics.dp is overridden twice, as 'dp' and 'numerics.dp'"),
    ],
)
def test_bad_override_message(overrides: dict[str, Any], expected: str) -> None:
    assert expected in str(error_of("dam-break", overrides))


@pytest.fixture
def probe_family() -> Iterator[str]:
    """A family registered at test time whose geometry has a field named ``dp``."""

    def no_deeper_than_tank(scene: Scene) -> Iterator[str]:
        if scene.geometry.depth > scene.geometry.tank:
            yield "geometry.depth is above geometry.tank"

    FAMILIES["probe-tank"] = Family(
        description="test family",
        geometry=(
            length("tank", 0.5, "tank size"),
            length("depth", 0.2, "probe depth"),
            Field("dp", "int", 3, "probe count", bounds=None),
        ),
        defaults={"numerics.dp": 0.02, "dtype": "float32"},
        check=no_deeper_than_tank,
    )
    yield "probe-tank"
    del FAMILIES["probe-tank"]


def test_added_family_works_without_engine_changes(probe_family: str) -> None:
    scene = load_scene({"scene": probe_family})
    assert scene.numerics.dp == 0.02 and scene.dtype == "float32"
    assert scene.geometry.dp == 3
    assert "probe-tank" in str(error_of({"scene": "nope"}))
    assert "geometry.depth is above geometry.tank" in str(error_of({"scene": probe_family}, {"depth": 0.9}))
    # The length check applies to fields in metres only (geometry.dp is a count).
    assert "geometry.depth = 0.03 is below 2 * numerics.dp" in str(error_of({"scene": probe_family}, {"depth": 0.03}))


def test_ambiguous_bare_override(probe_family: str) -> None:
    msg = str(error_of({"scene": probe_family}, {"dp": 0.01}))
    assert "ambiguous key 'dp': it names geometry.dp, numerics.dp; use the dotted name" in msg
    scene = load_scene({"scene": probe_family}, {"numerics.dp": 0.01, "geometry.dp": 4})
    assert (scene.numerics.dp, scene.geometry.dp) == (0.01, 4)


def test_family_rejects_defaults_for_unknown_fields() -> None:
    with pytest.raises(ValueError, match=r"numerics\.dpp"):
        Family(description="x", geometry=(), defaults={"numerics.dpp": 1.0})


def test_replace_and_with_overrides_validate() -> None:
    scene = load_scene("still-water")
    deeper = scene.replace(water_depth=0.5, dp=0.005)
    assert deeper.geometry.water_depth == 0.5 and deeper.numerics.dp == 0.005
    assert scene.geometry.water_depth == 0.4
    assert scene.with_overrides({"geometry.water_depth": 0.5, "dp": 0.005}) == deeper
    with pytest.raises(SceneError, match="the water must fit in the tank"):
        scene.replace(water_depth=0.7)
    assert load_scene(scene) == scene


def test_parse_set_options_errors() -> None:
    with pytest.raises(SceneError, match=r"--set 'dp0\.01': expected key=value"):
        parse_set_options(["dp0.01"])
    with pytest.raises(SceneError, match="given twice"):
        parse_set_options(["dp=1", "dp=2"])
    assert parse_set_options([]) == {}
