"""Scene schema: the typed, validated description of one simulation.

A scene is plain data: a family (``scene = "dam-break"``), a few top-level
labels, and its sections -- ``[geometry]``, ``[wave]`` and ``[porous]``
(family-specific; the last two only for families with a wave or a porous
medium), ``[physics]``, ``[numerics]`` and ``[run]`` (common to all families).  Scenes are read from
TOML, from a dict of the same shape, or from a built-in scene file, and are
validated completely by :func:`load_scene` before any compute runs: every
type and range problem is collected and reported at once in one
:class:`SceneError`, then the cross-field checks run on the typed values.

Families live in the :data:`FAMILIES` registry.  Adding one needs no change
to this module::

    FAMILIES["steep-solid"] = Family(
        description="...",
        geometry=(length("block_width", 0.1, "width of the block"), ...),
        defaults={"numerics.dp": 0.005},
        check=my_cross_checks,   # Scene -> iterable of problem lines
    )
"""

from __future__ import annotations

import difflib
import math
import numbers
import os
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import tomli_w

Kind = Literal["float", "int", "bool", "vec2", "floats", "str", "choice"]
"""Value kinds: finite float, integer, boolean, 2-vector of finite floats,
list of finite floats (possibly empty), free string, and a string from a
fixed set of choices."""

SECTIONS: tuple[str, ...] = ("geometry", "wave", "porous", "physics", "numerics", "run")
"""Section names, in the order they are written out. ``[geometry]``,
``[wave]`` and ``[porous]`` hold the family's own fields (``[wave]`` and
``[porous]`` are empty, and not written out, for families without a wave or
a porous medium)."""

FAMILY_SECTIONS: tuple[str, ...] = ("geometry", "wave", "porous")
"""The sections whose fields a family declares."""

OPTIONAL_SECTIONS: tuple[str, ...] = ("wave", "porous")

DTYPES: tuple[str, ...] = ("float64", "float32")


class SceneError(ValueError):
    """An invalid scene.

    ``str(error)`` holds one line per problem; each line names the dotted
    field, the value given and what is allowed.  ``error.problems`` holds
    the same lines as a tuple.
    """

    def __init__(self, problems: str | Iterable[str]) -> None:
        lines = (problems,) if isinstance(problems, str) else tuple(problems)
        super().__init__("\n".join(lines))
        self.problems: tuple[str, ...] = lines


@dataclass(frozen=True)
class Range:
    """An interval of allowed numbers; a ``None`` bound is unbounded.

    ``lo_open`` / ``hi_open`` make the bound exclusive.  ``str()`` gives the
    human form used in messages: ``> 0``, ``>= 0``, ``in [0.8, 1.0)``.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, x: float) -> bool:
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        return self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)

    def __str__(self) -> str:
        if self.lo is not None and self.hi is not None:
            left = "(" if self.lo_open else "["
            right = ")" if self.hi_open else "]"
            return f"in {left}{self.lo}, {self.hi}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi}"
        return "any finite number"


POSITIVE = Range(0, lo_open=True)
NON_NEGATIVE = Range(0)
UNIT_OPEN_CLOSED = Range(0, 1, lo_open=True)


@dataclass(frozen=True)
class Field:
    """One scene field: its name, kind, default, documentation and limits.

    ``bounds`` applies to ``float`` and ``int`` fields (and to every element
    of ``floats`` fields), ``choices`` to
    ``choice`` fields.  A ``span`` (a geometry length made by :func:`length`)
    must span at least two particles (``>= 2 * numerics.dp``).
    """

    name: str
    kind: Kind
    default: Any
    doc: str
    unit: str = ""
    bounds: Range | None = None
    choices: tuple[str, ...] = ()
    span: bool = False

    def allowed(self) -> str:
        """The allowed values in words, as used in messages and docs."""
        unit = f" [{self.unit}]" if self.unit else ""
        if self.kind in ("float", "int"):
            return f"{self.bounds or Range()}{unit}"
        if self.kind == "vec2":
            return f"2 finite numbers{unit}"
        if self.kind == "floats":
            return f"a list of numbers, each {self.bounds or Range()}{unit}"
        if self.kind == "bool":
            return "true | false"
        if self.kind == "choice":
            return " | ".join(f'"{c}"' for c in self.choices)
        return "any string"


def length(name: str, default: float, doc: str) -> Field:
    """A positive length field in metres (the usual geometry field)."""
    return Field(name, "float", default, doc, unit="m", bounds=POSITIVE, span=True)


# Top-level fields.  The defaults of ``scene``, ``name`` and ``description``
# come from the family (its registry key and description).
TOP_FIELDS: tuple[Field, ...] = (
    Field("scene", "str", None, "scene family; one of FAMILIES"),
    Field("name", "str", None, "free-text label; defaults to the family name"),
    Field("dtype", "choice", "float64", "floating-point precision", choices=DTYPES),
    Field("description", "str", None, "one-line description; defaults to the family's"),
)

COMMON_FIELDS: Mapping[str, tuple[Field, ...]] = MappingProxyType(
    {
        "physics": (
            Field("gravity", "vec2", (0.0, -9.81), "body acceleration (gravity or driving force)", unit="m/s^2"),
            Field("density", "float", 1000.0, "reference fluid density", unit="kg/m^3", bounds=POSITIVE),
            Field("viscosity", "float", 1.0e-6, "kinematic viscosity", unit="m^2/s", bounds=NON_NEGATIVE),
            Field("turbulence", "bool", True, "SPS Smagorinsky turbulence model on/off"),
            Field("smagorinsky", "float", 0.1, "Smagorinsky constant Cs", bounds=Range(0, 1)),
        ),
        "numerics": (
            Field("dp", "float", 0.01, "initial particle spacing", unit="m", bounds=POSITIVE),
            Field(
                "h_over_dp",
                "float",
                1.2,
                "smoothing length over particle spacing (in porous scenes h = h_over_dp dp / sqrt(Nw)); "
                "the clear-water wave families default to 1.4 (schema.WAVE_H_OVER_DP)",
                bounds=Range(1.0, 2.0),
            ),
            Field(
                "lattice",
                "choice",
                "hexagonal",
                "initial particle arrangement, particle area dp^2 either way "
                "(square is not a stable start at h = 1.2 dp, see kernels.lattice_pressure_stiffness)",
                choices=("hexagonal", "square"),
            ),
            Field(
                "lattice_correction",
                "bool",
                True,
                "divide gradient and Laplacian sums by their values on the undisturbed lattice "
                "(exact for linear/quadratic fields there; false = the plain formulas)",
            ),
            Field("gamma", "float", 0.97, "hybrid PPE source weight", bounds=Range(0, 1)),
            Field("theta", "float", 0.97, "free-surface detection threshold", bounds=Range(0.8, 1.0, hi_open=True)),
            Field(
                "moment_threshold",
                "float",
                0.6,
                "a fluid particle whose support's smallest moment (1 in full water, 1/2 in the top row of a flat "
                "surface, 0.93 one row down) is below this is also free surface, whatever its density: a clumped "
                "droplet, a bunched sheet of swash one particle thick (see physics.free_surface.support_moment); "
                "0 = density criterion only",
                bounds=Range(0, 1),
            ),
            Field(
                "surface_suction",
                "bool",
                False,
                "keep negative pressures in rows whose support reaches the free surface "
                "(false: set to 0, as tensile suction from the cut support; see step.pressure_solve)",
            ),
            Field("cfl", "float", 0.2, "CFL (advective) time-step factor", bounds=UNIT_OPEN_CLOSED),
            Field("force_factor", "float", 0.25, "body-force time-step factor", bounds=UNIT_OPEN_CLOSED),
            Field("viscous_factor", "float", 0.125, "viscous time-step factor", bounds=UNIT_OPEN_CLOSED),
            Field("dt_init", "float", 1.0e-4, "initial time step", unit="s", bounds=POSITIVE),
            Field(
                "dt_max",
                "float",
                2.5e-4,
                "largest time step (above 1e-3 s the still water's pressure can oscillate: docs/known-limitations.md)",
                unit="s",
                bounds=POSITIVE,
            ),
            Field("dt_min", "float", 1.0e-7, "smallest time step before the run fails", unit="s", bounds=POSITIVE),
            Field(
                "ppe_tol", "float", 1.0e-6, "pressure Poisson CG relative tolerance", bounds=Range(0, 0.1, lo_open=True)
            ),
            Field(
                "ppe_max_residual",
                "float",
                1.0e-4,
                "largest accepted true relative residual of the pressure solve",
                bounds=UNIT_OPEN_CLOSED,
            ),
            Field("ppe_maxiter", "int", 1000, "CG iteration limit", bounds=Range(1)),
            Field(
                "neighbour_capacity",
                "int",
                0,
                "neighbours stored per particle; 0 = choose automatically",
                bounds=Range(0),
            ),
            Field("chunk_steps", "int", 200, "most time steps per device call", bounds=Range(1)),
        ),
        "run": (
            Field("t_end", "float", 1.0, "simulated end time", unit="s", bounds=POSITIVE),
            Field("output_interval", "float", 0.05, "time between outputs", unit="s", bounds=POSITIVE),
            Field(
                "checkpoint_interval",
                "float",
                300.0,
                "wall-clock time between checkpoints of a run with an output directory (0: after every "
                "device call); a checkpoint is also written at the end and on SIGINT/SIGTERM",
                unit="s",
                bounds=NON_NEGATIVE,
            ),
        ),
    }
)

_DEFAULTABLE = {"dtype"} | {f"{s}.{f.name}" for s, fs in COMMON_FIELDS.items() for f in fs}


@dataclass(frozen=True, eq=False)
class Family:
    """A scene family: its geometry fields, default changes and cross-checks.

    ``geometry``, ``wave`` and ``porous`` declare the family's ``[geometry]``,
    ``[wave]`` and ``[porous]`` fields (with their defaults).  ``defaults`` maps dotted common field names (``"numerics.dp"``,
    ``"dtype"``) to this family's default.  ``check`` receives a scene whose
    fields are all typed and in range and yields one line per cross-field
    problem; the common cross-checks run in addition.  Register a family as
    ``FAMILIES["name"] = Family(...)``.
    """

    description: str
    geometry: tuple[Field, ...]
    defaults: Mapping[str, Any] = field(default_factory=dict)
    check: Callable[[Scene], Iterable[str]] | None = None
    wave: tuple[Field, ...] = ()
    porous: tuple[Field, ...] = ()

    def __post_init__(self) -> None:
        for section in FAMILY_SECTIONS:
            names = [f.name for f in getattr(self, section)]
            if len(set(names)) != len(names):
                raise ValueError(f"duplicate {section} field names in {names}")
        unknown = sorted(set(self.defaults) - _DEFAULTABLE)
        if unknown:
            raise ValueError(f"family defaults for unknown fields: {', '.join(unknown)}")
        object.__setattr__(self, "defaults", MappingProxyType(dict(self.defaults)))

    def fields(self, section: str) -> tuple[Field, ...]:
        """The fields of ``section`` (one of :data:`SECTIONS`) for this family."""
        if section in FAMILY_SECTIONS:
            return getattr(self, section)
        return COMMON_FIELDS[section]


class Section(Mapping[str, Any]):
    """Immutable, read-only values of one scene section.

    Values are reached as attributes (``scene.numerics.dp``) or items
    (``scene.numerics["dp"]``); 2-vectors are tuples.  Sections compare
    equal when their values are equal.
    """

    __slots__ = ("_name", "_values")

    def __init__(self, name: str, values: Mapping[str, Any]) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", MappingProxyType(dict(values)))

    def __getattr__(self, key: str) -> Any:
        if key.startswith("_"):
            raise AttributeError(key)
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"[{self._name}] has no field {key!r}") from None

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"scene section [{self._name}] is immutable; use Scene.replace")

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __hash__(self) -> int:
        return hash((self._name, tuple(self._values.items())))

    def __reduce__(self) -> tuple[type[Section], tuple[str, dict[str, Any]]]:
        return (Section, (self._name, dict(self._values)))

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self._values.items())
        return f"Section({self._name!r}, {body})"


@dataclass(frozen=True)
class Scene:
    """A complete, validated scene; build it with :func:`load_scene`.

    ``family`` is the key of the scene's family in :data:`FAMILIES` (the
    TOML ``scene`` key).  Every field of every section is filled.
    """

    family: str
    name: str
    dtype: str
    description: str
    geometry: Section
    wave: Section
    porous: Section
    physics: Section
    numerics: Section
    run: Section

    def to_dict(self) -> dict[str, Any]:
        """A plain nested dict with every field filled (2-vectors as lists),
        of the shape :func:`load_scene` accepts."""
        out: dict[str, Any] = {
            "scene": self.family,
            "name": self.name,
            "dtype": self.dtype,
            "description": self.description,
        }
        for section in SECTIONS:
            values = getattr(self, section)
            if values or section not in OPTIONAL_SECTIONS:
                out[section] = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
        return out

    def replace(self, **overrides: Any) -> Scene:
        """A new validated scene with bare-named fields changed (``dp=0.005``)."""
        return load_scene(self, overrides)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scene:
        """A new validated scene with fields changed; keys as in :func:`load_scene`."""
        return load_scene(self, overrides)


def smoothing_length(scene: Scene) -> float:
    """``h = h_over_dp dp``, divided by ``sqrt(Nw)`` in the whole domain when the scene has a porous medium.

    PHYSICS.md section 1: inside the medium particles are ``dp / sqrt(Nw)``
    apart, and h keeps ``h_over_dp`` spacings there.
    """
    n = scene.numerics
    h = n.h_over_dp * n.dp
    return h / math.sqrt(scene.porous.porosity) if scene.porous else h


# --------------------------------------------------------------------------
# Value checking


class _Problem(Exception):
    """One problem found while checking; the argument is the message text."""


def _fmt(value: Any) -> str:
    """A value as shown in messages: TOML-like booleans and lists, else repr."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, numbers.Integral):
        return repr(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    return repr(value)


def _num(x: float) -> str:
    """A derived number (a product of fields) for messages."""
    return f"{x:.6g}"


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check(f: Field, value: Any) -> Any:
    """``value`` converted to the canonical type of ``f``; raise _Problem if it does not fit."""
    unit = f" [{f.unit}]" if f.unit else ""
    if f.kind in ("float", "int"):
        if isinstance(value, bool):
            raise _Problem(f"expected a{'n integer' if f.kind == 'int' else ' number'}, not a boolean{unit}")
        if f.kind == "int":
            if not isinstance(value, numbers.Integral):
                raise _Problem(f"expected an integer{unit}")
            number: float = int(value)
        else:
            if not _is_number(value):
                raise _Problem(f"expected a number{unit}")
            number = float(value)
            if not math.isfinite(number):
                raise _Problem(f"must be a finite number{unit}")
        if f.bounds is not None and number not in f.bounds:
            raise _Problem(f"must be {f.bounds}{unit}")
        return number
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise _Problem("expected a boolean (true/false)")
        return value
    if f.kind == "vec2":
        example = "e.g. [0.0, -9.81]"
        if not isinstance(value, (list, tuple)):
            raise _Problem(f"expected a 2-vector of numbers, {example}{unit}")
        if len(value) != 2:
            raise _Problem(f"expected a 2-vector of numbers, got {len(value)} components, {example}{unit}")
        if not all(_is_number(v) and math.isfinite(v) for v in value):
            raise _Problem(f"expected a 2-vector of finite numbers, {example}{unit}")
        return (float(value[0]), float(value[1]))
    if f.kind == "floats":
        if not isinstance(value, (list, tuple)) or not all(_is_number(v) and math.isfinite(v) for v in value):
            raise _Problem(f"expected a list of finite numbers, e.g. [1.0, 2.5]{unit}")
        bad = [v for v in value if f.bounds is not None and v not in f.bounds]
        if bad:
            raise _Problem(f"every element must be {f.bounds}{unit}; {_fmt(bad)} is not")
        return tuple(float(v) for v in value)
    if not isinstance(value, str):
        raise _Problem("expected a string")
    if f.kind == "choice" and value not in f.choices:
        raise _Problem(f"must be one of {f.allowed()}")
    return value


def _parse_text(f: Field, text: str) -> Any:
    """A CLI string parsed by the kind of ``f``; unparseable text is returned
    unchanged so that :func:`_check` reports it with the field's usual message."""
    s = text.strip()
    try:
        if f.kind == "float":
            return float(s)
        if f.kind == "int":
            return int(s)
        if f.kind in ("vec2", "floats"):
            if s[:1] in "[(" and s[-1:] in "])":
                s = s[1:-1]
            return [float(part) for part in s.split(",") if part.strip() or f.kind == "vec2"]
    except ValueError:
        return text
    if f.kind == "bool" and s.lower() in ("true", "false"):
        return s.lower() == "true"
    return text


# --------------------------------------------------------------------------
# Key lookup and suggestions


def _hint(key: str, candidates: Iterable[str], show: Callable[[str], str] = repr) -> str:
    """`` (did you mean X?)`` for the closest candidate, or ''."""
    match = difflib.get_close_matches(key, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {show(match[0])}?)" if match else ""


def _section_list() -> str:
    return ", ".join(f"[{s}]" for s in SECTIONS)


def _unknown_section_key(section: str, key: str, family: Family) -> str:
    names = sorted(f.name for f in family.fields(section))
    if not names:
        return f"unknown key '{section}.{key}': this scene family has no [{section}] fields"
    hint = _hint(key, names, lambda m: f"'{section}.{m}'")
    return f"unknown key '{section}.{key}'{hint}; allowed keys in [{section}]: {', '.join(names)}"


def _unknown_section(name: str, where: str = "") -> str:
    hint = _hint(name, SECTIONS, lambda m: f"[{m}]")
    return f"unknown section [{name}]{where}{hint}; allowed sections: {_section_list()}"


def _families_list() -> str:
    return ", ".join(sorted(FAMILIES))


def _field_index(family: Family) -> dict[str, Field]:
    """Every field of a scene of ``family`` by dotted name (top-level: bare)."""
    index = {f.name: f for f in TOP_FIELDS}
    for section in SECTIONS:
        index.update({f"{section}.{f.name}": f for f in family.fields(section)})
    return index


def _defaults(name: str, family: Family) -> dict[str, Any]:
    """Effective default of every field of a scene of family ``name``, by dotted name."""
    out: dict[str, Any] = {"scene": name, "name": name, "dtype": "float64", "description": family.description}
    for section in SECTIONS:
        out.update({f"{section}.{f.name}": f.default for f in family.fields(section)})
    out.update(family.defaults)
    return out


def _resolve_key(key: str, family: Family, index: Mapping[str, Field], by_bare: Mapping[str, list[str]]) -> str:
    """The dotted field name an override key refers to; raise _Problem if none or several."""
    if "." in key:
        section, _, name = key.partition(".")
        if key in index:
            return key
        if section not in SECTIONS:
            raise _Problem(_unknown_section(section, f" in override key {key!r}"))
        raise _Problem(_unknown_section_key(section, name, family))
    matches = by_bare.get(key, [])
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise _Problem(f"ambiguous key {key!r}: it names {', '.join(sorted(matches))}; use the dotted name")
    hint = _hint(key, list(by_bare) + list(index))
    raise _Problem(
        f"unknown key {key!r}{hint}: not a field of this scene; "
        "give a field name such as 'dp' or a dotted name such as 'numerics.dp'"
    )


def _resolve_overrides(pairs: Iterable[tuple[str, Any]], family: Family) -> tuple[dict[str, Any], list[str]]:
    """Override values by dotted field name (CLI strings parsed), and the problems found."""
    index = _field_index(family)
    by_bare: dict[str, list[str]] = {}
    for dotted in index:
        by_bare.setdefault(dotted.rpartition(".")[2], []).append(dotted)
    resolved: dict[str, Any] = {}
    given_as: dict[str, str] = {}
    problems: list[str] = []
    for key, value in pairs:
        try:
            dotted = _resolve_key(key, family, index, by_bare)
        except _Problem as p:
            problems.append(str(p))
            continue
        if dotted in given_as:
            problems.append(f"{dotted} is overridden twice, as {given_as[dotted]!r} and {key!r}")
            continue
        f = index[dotted]
        if isinstance(value, str) and f.kind not in ("str", "choice"):
            value = _parse_text(f, value)
        resolved[dotted] = value
        given_as[dotted] = key
    return resolved, problems


# --------------------------------------------------------------------------
# Sources


def _builtin_dir() -> Traversable:
    return resources.files(__package__) / "builtin"


def _builtin_names() -> list[str]:
    return sorted(p.name[: -len(".toml")] for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def _parse_toml(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{label} is not valid TOML: {e}") from None


def _read_source(source: str | os.PathLike[str] | Mapping[str, Any] | Scene) -> Mapping[str, Any]:
    """The raw nested mapping of a scene source (see :func:`load_scene`)."""
    if isinstance(source, Scene):
        return source.to_dict()
    if isinstance(source, Mapping):
        return source
    if isinstance(source, str) and not (source.endswith(".toml") or os.path.isfile(source)):
        if source in _builtin_names():
            text = (_builtin_dir() / f"{source}.toml").read_text(encoding="utf-8")
            return _parse_toml(text, f"built-in scene {source!r}")
        raise SceneError(
            f"unknown scene {source!r}{_hint(source, _builtin_names())}: "
            f"neither a built-in scene ({', '.join(_builtin_names())}) "
            "nor a scene file"
        )
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise SceneError(f"cannot read scene file '{path}': {e.strerror or e}") from None
        return _parse_toml(text, f"scene file '{path}'")
    raise SceneError(f"scene source {source!r}: expected a built-in scene name, a TOML file path, a dict or a Scene")


# --------------------------------------------------------------------------
# Loading


def _family_of(raw: Mapping[str, Any], overrides: Mapping[str, Any]) -> tuple[str, Family]:
    """The family named by the ``scene`` override or key; raise SceneError if invalid."""
    name = overrides.get("scene", raw.get("scene"))
    families = f"built-in families: {_families_list()}"
    if name is None:
        raise SceneError(f"missing key 'scene' (the scene family); {families}")
    if not isinstance(name, str):
        raise SceneError(f"scene = {_fmt(name)}: expected a string naming the family; {families}")
    if name not in FAMILIES:
        raise SceneError(f"unknown scene family {name!r}{_hint(name, FAMILIES)}; {families}")
    return name, FAMILIES[name]


def _top_level_problems(raw: Mapping[str, Any]) -> Iterator[str]:
    """Unknown top-level keys and sections, and sections that are not tables."""
    top = [f.name for f in TOP_FIELDS]
    for key, value in raw.items():
        if key in SECTIONS:
            if not isinstance(value, Mapping):
                yield f"{key} = {_fmt(value)}: expected a table [{key}]"
        elif isinstance(value, Mapping):
            yield _unknown_section(key)
        elif key not in top:
            owner = [s for s, fs in COMMON_FIELDS.items() if key in {f.name for f in fs}]
            hint = f" (did you mean '{owner[0]}.{key}'?)" if owner else _hint(key, top)
            yield (
                f"unknown key {key!r}{hint}; allowed top-level keys: "
                f"{', '.join(sorted(top))}; sections: {_section_list()}"
            )


def _build(raw: Mapping[str, Any], pairs: list[tuple[str, Any]]) -> Scene:
    """Validate ``raw`` with override ``pairs`` into a Scene, or raise SceneError."""
    name, family = _family_of(raw, dict(pairs))
    resolved, problems = _resolve_overrides(pairs, family)
    problems += _top_level_problems(raw)
    defaults = _defaults(name, family)
    index = _field_index(family)

    def value_of(dotted: str, container: Any, key: str) -> Any:
        """The checked value of a field: override, else given, else default."""
        if dotted in resolved:
            given = resolved[dotted]
        elif isinstance(container, Mapping) and key in container:
            given = container[key]
        else:
            given = defaults[dotted]
        try:
            return _check(index[dotted], given)
        except _Problem as p:
            problems.append(f"{dotted} = {_fmt(given)}: {p}")
            return None

    top = {f.name: value_of(f.name, raw, f.name) for f in TOP_FIELDS}
    sections: dict[str, Section] = {}
    for section in SECTIONS:
        given = raw.get(section, {})
        known = {f.name for f in family.fields(section)}
        if isinstance(given, Mapping):
            problems += [_unknown_section_key(section, k, family) for k in given if k not in known]
        sections[section] = Section(
            section, {f.name: value_of(f"{section}.{f.name}", given, f.name) for f in family.fields(section)}
        )
    if problems:
        raise SceneError(problems)

    scene = Scene(family=name, name=top["name"], dtype=top["dtype"], description=top["description"], **sections)
    problems = list(_common_checks(scene, family))
    if family.check is not None:
        problems += family.check(scene)
    if problems:
        raise SceneError(problems)
    return scene


def load_scene(
    source: str | os.PathLike[str] | Mapping[str, Any] | Scene, overrides: Mapping[str, Any] | None = None, **kw: Any
) -> Scene:
    """Load and completely validate a scene.

    ``source`` is a built-in scene name (see :func:`builtin_scenes`), a path
    to a TOML file (a ``Path``, or a string that ends in ``.toml`` or names an
    existing file), a dict of the TOML shape, or a Scene.  ``overrides``
    maps dotted ``section.field`` names (``"numerics.dp"``, top-level
    ``"dtype"``) or bare field names unique across sections (``"dp"``) to
    values; ``**kw`` are more overrides with bare names.  Values may be typed
    or CLI strings, parsed by the field's kind (``"0.01"``, ``"true"``,
    ``"[0, -9.81]"`` or ``"0,-9.81"``).  Ints are accepted for float fields,
    booleans are never accepted for numbers.

    Returns a Scene with every field filled (explicit value, else family
    default, else common default).  Raises SceneError naming every problem.
    """
    pairs = list((overrides or {}).items()) + list(kw.items())
    return _build(_read_source(source), pairs)


def parse_set_options(items: Iterable[str]) -> dict[str, str]:
    """CLI ``--set key=value`` items as an overrides dict of strings.

    ``["dp=0.01", "numerics.theta=0.98"]`` gives
    ``{"dp": "0.01", "numerics.theta": "0.98"}``; values are parsed later by
    :func:`load_scene`.  Raises SceneError for an item without ``=``, with an
    empty key, or with a key given twice.
    """
    out: dict[str, str] = {}
    problems: list[str] = []
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            problems.append(f"--set {item!r}: expected key=value, e.g. numerics.dp=0.01")
        elif key in out:
            problems.append(f"--set {key}: given twice ({out[key]!r} and {value.strip()!r})")
        else:
            out[key] = value.strip()
    if problems:
        raise SceneError(problems)
    return out


def scene_to_toml(scene: Scene) -> str:
    """The scene as TOML text with every field filled, top-level keys first and
    sections in :data:`SECTIONS` order; ``load_scene`` of it gives an equal scene."""
    return tomli_w.dumps(scene.to_dict())


def builtin_scenes() -> dict[str, str]:
    """Built-in scene name -> its one-line description, sorted by name."""
    return {name: load_scene(name).description for name in _builtin_names()}


def describe_fields(family: str) -> list[tuple[str, str, Any, str, str]]:
    """Rows ``(dotted_name, type, default, allowed, doc)`` for every field of a
    scene of ``family``, with that family's defaults, for documentation."""
    name, fam = _family_of({"scene": family}, {})
    types = {
        "float": "float",
        "int": "int",
        "bool": "bool",
        "vec2": "[float, float]",
        "floats": "[float, ...]",
        "str": "string",
        "choice": "string",
    }
    defaults = _defaults(name, fam)
    rows = []
    for dotted, f in _field_index(fam).items():
        allowed = " | ".join(sorted(FAMILIES)) if dotted == "scene" else f.allowed()
        rows.append((dotted, types[f.kind], defaults[dotted], allowed, f.doc))
    return rows


# --------------------------------------------------------------------------
# Cross-checks


def _short(value: float, required: float) -> bool:
    """``value < required`` beyond rounding (for derived products of fields)."""
    return value < required * (1.0 - 1e-9)


def _not_above(lo_name: str, lo: float, hi_name: str, hi: float, why: str) -> Iterator[str]:
    if lo > hi:
        yield f"{lo_name} = {_fmt(lo)} is above {hi_name} = {_fmt(hi)}: {why}"


def _common_checks(scene: Scene, family: Family) -> Iterator[str]:
    """Cross-field checks every family shares."""
    n = scene.numerics
    order = "need dt_min <= dt_init <= dt_max"
    yield from _not_above("numerics.dt_min", n.dt_min, "numerics.dt_init", n.dt_init, order)
    yield from _not_above("numerics.dt_init", n.dt_init, "numerics.dt_max", n.dt_max, order)
    yield from _not_above("numerics.dt_min", n.dt_min, "numerics.dt_max", n.dt_max, order)
    yield from _not_above(
        "numerics.ppe_tol",
        n.ppe_tol,
        "numerics.ppe_max_residual",
        n.ppe_max_residual,
        "the accepted residual cannot be tighter than the CG tolerance",
    )
    yield from _not_above(
        "run.output_interval",
        scene.run.output_interval,
        "run.t_end",
        scene.run.t_end,
        "at least one output must fall within the run",
    )
    for f in family.geometry:
        value = scene.geometry[f.name]
        if f.span and _short(value, 2 * n.dp):
            yield (
                f"geometry.{f.name} = {_fmt(value)} is below 2 * numerics.dp = "
                f"{_num(2 * n.dp)} (numerics.dp = {_fmt(n.dp)}): "
                "the geometry must be at least 2 particles across"
            )


def _still_water_checks(scene: Scene) -> Iterator[str]:
    g = scene.geometry
    yield from _not_above(
        "geometry.water_depth", g.water_depth, "geometry.tank_height", g.tank_height, "the water must fit in the tank"
    )


def _sloshing_checks(scene: Scene) -> Iterator[str]:
    yield from _still_water_checks(scene)
    g = scene.geometry
    if g.amplitude > 0.1 * g.water_depth:
        yield (
            f"geometry.amplitude = {_fmt(g.amplitude)} is above 0.1 * geometry.water_depth = "
            f"{_num(0.1 * g.water_depth)} (geometry.water_depth = {_fmt(g.water_depth)}): "
            "the start is the linear mode, which needs a small amplitude"
        )
    if g.water_depth + g.amplitude > g.tank_height:
        yield (
            f"geometry.water_depth + geometry.amplitude = {_num(g.water_depth + g.amplitude)} is above "
            f"geometry.tank_height = {_fmt(g.tank_height)}: the crest must stay in the tank"
        )


def _dam_break_checks(scene: Scene) -> Iterator[str]:
    g = scene.geometry
    if g.column_width >= g.tank_length:
        yield (
            f"geometry.column_width = {_fmt(g.column_width)} is not below "
            f"geometry.tank_length = {_fmt(g.tank_length)}: "
            "the column must be narrower than the tank"
        )
    yield from _not_above(
        "geometry.column_height",
        g.column_height,
        "geometry.tank_height",
        g.tank_height,
        "the column must fit in the tank",
    )


def _poiseuille_checks(scene: Scene) -> Iterator[str]:
    g, n = scene.geometry, scene.numerics
    if _short(g.channel_height, 8 * n.dp):
        yield (
            f"geometry.channel_height = {_fmt(g.channel_height)} is below 8 * numerics.dp = "
            f"{_num(8 * n.dp)} (numerics.dp = {_fmt(n.dp)}): "
            "the channel must be at least 8 particles across"
        )
    support2 = 4 * n.h_over_dp * n.dp
    if _short(g.channel_length, support2):
        yield (
            f"geometry.channel_length = {_fmt(g.channel_length)} is below "
            f"4 * numerics.h_over_dp * numerics.dp = {_num(support2)} "
            f"(numerics.h_over_dp = {_fmt(n.h_over_dp)}, numerics.dp = {_fmt(n.dp)}): "
            "the periodic length must hold at least two kernel supports"
        )


def _wave_fields(height_ratio: float, gauges: tuple[float, ...]) -> tuple[Field, ...]:
    """The ``[wave]`` section of the flume families (PHYSICS.md section 7)."""
    return (
        Field(
            "height_ratio",
            "float",
            height_ratio,
            "solitary wave height over still depth, H/h0 (a solitary wave cannot exceed about 0.8)",
            bounds=Range(0, 0.8, lo_open=True),
        ),
        Field(
            "generation",
            "choice",
            "paddle",
            "paddle: a piston wavemaker at x = 0 makes the wave; "
            "profile: start from the first-order solitary wave (no paddle, shorter run)",
            choices=("paddle", "profile"),
        ),
        Field(
            "paddle_motion",
            "choice",
            "exact",
            "paddle trajectory: the implicit Rayleigh relation solved by Newton, or its explicit linearisation",
            choices=("exact", "linear"),
        ),
        Field(
            "crest_x",
            "float",
            0.0,
            "profile start: x of the crest at t = 0; 0 = the front falls to 1 % of H at the toe "
            "(flat flume: the crest one tail length from x = 0)",
            unit="m",
            bounds=Range(),
        ),
        Field(
            "tail_length",
            "float",
            0.0,
            "profile start: water kept behind the crest (the flume starts there); 0 = to 1 % of H",
            unit="m",
            bounds=NON_NEGATIVE,
        ),
        Field("gauges", "floats", gauges, "x positions of the wave gauges (surface elevation series)", unit="m"),
    )


def _flume_fields(flat_length: float | None, slope_cot: float | None, flume_length: float) -> tuple[Field, ...]:
    fields = [length("still_depth", 0.21, "still-water depth h0")]
    if flat_length is not None:
        fields += [
            length(
                "flat_length", flat_length, "flat bed from the paddle's rest position (x = 0) to the toe of the slope"
            ),
            Field("slope_cot", "float", slope_cot, "beach slope 1:s, s = cot phi", bounds=Range(0.5, 100.0)),
        ]
    doc = "x of the end of the flume (the beach runs up to it)" if flat_length is not None else "length of the flume"
    fields.append(length("flume_length", flume_length, doc))
    return tuple(fields)


def _flume_checks(scene: Scene) -> Iterator[str]:
    """Cross-checks of the flume families: the paddle stays on the flat bed, gauges lie in the water."""
    from .. import wavemaker
    from .build import flume_extent

    g, w = scene.geometry, scene.wave
    h0 = g.still_depth
    H = w.height_ratio * h0
    h = smoothing_length(scene)
    sloped = "slope_cot" in g
    end = g.flume_length
    if sloped:
        if g.flat_length >= end:
            yield (
                f"geometry.flat_length = {_fmt(g.flat_length)} is not below geometry.flume_length = "
                f"{_fmt(end)}: the slope must start inside the flume"
            )
            return
        if (end - g.flat_length) / g.slope_cot <= h0:
            yield (
                f"geometry.flume_length = {_fmt(end)}: the slope 1:{_num(g.slope_cot)} from x = "
                f"{_num(g.flat_length)} ends {_num((end - g.flat_length) / g.slope_cot)} m high, "
                f"not above the still water (geometry.still_depth = {_fmt(h0)}); lengthen the flume"
            )
    reach = g.flat_length if sloped else end
    x_left, crest = flume_extent(scene)
    if w.generation == "paddle":
        stroke = float(wavemaker.stroke(H, h0))
        if stroke + 2 * h > reach:
            where = "geometry.flat_length" if sloped else "geometry.flume_length"
            yield (
                f"{where} = {_fmt(reach)}: the paddle stroke S = 4 sqrt(H (H + h0) / 3) = {_num(stroke)} m "
                f"for wave.height_ratio = {_fmt(w.height_ratio)} (plus 2h = {_num(2 * h)} m) must fit on the flat bed"
            )
        lo = stroke + 2 * h
        lo_text = f"the paddle's travel plus 2h, {_num(lo)} m"
    else:
        if crest >= reach:
            yield (
                f"wave.crest_x = {_fmt(w.crest_x)}: the crest (at x = {_num(crest)} m) must start on the flat "
                f"bed, below {_num(reach)} m"
            )
        lo = x_left + 2 * h
        lo_text = f"the flume start plus 2h, {_num(lo)} m"
    hi = end - 2 * h
    bad = [x for x in w.gauges if not lo < x < hi]
    if bad:
        yield (
            f"wave.gauges = {_fmt(list(w.gauges))}: {_fmt(bad)} outside the water; gauges must lie between "
            f"{lo_text}, and the flume end minus 2h, {_num(hi)} m"
        )


PERMEABILITY_RANGE = Range(1.0e-12, 1.0e-2)
"""Permeabilities a scene accepts [m^2]; the study spans 1.21e-10 .. 1.21e-4."""

STUDY_PERMEABILITIES = (
    1.21e-10,
    1.88e-10,
    7.54e-10,
    1.21e-9,
    3.02e-9,
    3.02e-7,
    1.21e-6,
    2.71e-6,
    4.82e-6,
    7.54e-6,
    3.02e-5,
    1.21e-4,
)
"""The permeability series of the study [m^2] (PHYSICS.md section 9)."""


def _porous_fields(permeability: float, grain_diameter: float = 0.0, flume: bool = False) -> tuple[Field, ...]:
    """The ``[porous]`` section (PHYSICS.md sections 3, 4): one medium for all porous regions of a scene."""
    fields = [
        Field(
            "porosity",
            "float",
            0.49,
            "porosity Nw of the medium (its pore volume fraction); sets h = h_over_dp dp / sqrt(Nw) everywhere",
            bounds=Range(0.2, 0.95),
        ),
        Field(
            "permeability",
            "float",
            permeability,
            "intrinsic permeability Kp of the Ergun resistance; 0 = from porous.grain_diameter",
            unit="m^2",
            bounds=NON_NEGATIVE,
        ),
        Field(
            "grain_diameter",
            "float",
            grain_diameter,
            "grain diameter D, giving Kp = D^2 Nw^3 / (150 (1 - Nw)^2) (Kozeny-Carman); 0 = use porous.permeability",
            unit="m",
            bounds=NON_NEGATIVE,
        ),
        Field(
            "drag_weight",
            "choice",
            "interior",
            "where the Ergun drag acts: local = with the local Nw_i wherever Nw_i < 1; "
            "indicator = also scaled by s = (1 - Nw_i)/(1 - Nw), fading through the surface layer; "
            "interior = only where the particle centre is in the medium (s > 1/2), smoothstep to full at s = 1",
            choices=("local", "indicator", "interior"),
        ),
    ]
    if flume:
        fields.append(
            Field(
                "solid_runup_over_h0",
                "float",
                0.0,
                "runup Rs/h0 of the same wave on the same slope when solid, for runup_ratio = R/Rs; "
                "0 = the runup law's prediction",
                bounds=NON_NEGATIVE,
            )
        )
    return tuple(fields)


def permeability_of(scene: Scene) -> float:
    """The scene's intrinsic permeability Kp [m^2] (given, or from the grain diameter)."""
    from ..physics.porosity import kozeny_carman

    p = scene.porous
    return p.permeability if p.permeability > 0 else float(kozeny_carman(p.grain_diameter, p.porosity))


def _porous_checks(scene: Scene) -> Iterator[str]:
    p = scene.porous
    if not p:
        return
    if (p.permeability > 0) == (p.grain_diameter > 0):
        yield (
            f"porous.permeability = {_fmt(p.permeability)} and porous.grain_diameter = {_fmt(p.grain_diameter)}: "
            "give exactly one of them (the other 0)"
        )
        return
    kp = permeability_of(scene)
    if kp not in PERMEABILITY_RANGE:
        given = (
            f"porous.permeability = {_fmt(p.permeability)}"
            if p.permeability > 0
            else f"porous.grain_diameter = {_fmt(p.grain_diameter)} gives Kp = {_num(kp)} m^2 (Kozeny-Carman) and"
        )
        yield f"{given} is outside {PERMEABILITY_RANGE} [m^2]"


def _with_porous_checks(check: Callable[[Scene], Iterable[str]] | None) -> Callable[[Scene], Iterator[str]]:
    def checks(scene: Scene) -> Iterator[str]:
        yield from _porous_checks(scene)
        if check is not None:
            yield from check(scene)

    return checks


def _layer_offset(default: float) -> Field:
    return length(
        "layer_offset",
        default,
        "horizontal offset Lb of the solid slope's toe behind the layer's toe (thickness normal to the slope "
        "T = Lb sin phi); a solid toe at or beyond the flume end leaves the whole beach porous",
    )


WAVE_H_OVER_DP = 1.4
"""``numerics.h_over_dp`` of the clear-water wave families (flumes without a porous medium, the sloshing tank).

PHYSICS.md section 1 puts h at 1.2 dp. Under a pressure P the symmetric
pressure gradient gives the hexagonal lattice a shear modulus G
(:func:`isph_jax.kernels.lattice_shear_modulus`): 0.059 P at 1.2 dp, 0.011 P
at 1.4 dp. In a wave that stiffness adds to gravity: at 1.2 dp the velocity of the
sloshing tank's first mode passes zero 5.2 % early and the paddle's solitary wave arrives
0.945 H high, the paddle pushing water that carries its waves too fast; at
1.4 dp the mode keeps its period to 0.1 % and the wave arrives at 0.99 H.
It costs nothing: a support of 2h holds the same 19 neighbours of the
hexagonal lattice (nearest neighbours 1.075 dp apart) at 1.2 and 1.4 dp, the next ring
lying at 2.84 dp. Porous families keep the section's ``h = 1.2 dp / sqrt(Nw)`` (1.71 dp at
Nw = 0.49, where G = 0.015 P); the dam break, still water and Poiseuille keep
1.2 dp, no wave period entering them (the dam-break front moves by 0.1 - 0.2
points at 1.43 dp).
"""


def _flume_family(description: str, geometry, wave, t_end: float, output_interval: float, porous=()) -> Family:
    """A flume family: dp = 0.01 m, dt_max = 1e-3 s (the CFL limit governs the waves), the flume cross-checks;
    h = :data:`WAVE_H_OVER_DP` dp without a porous medium."""
    return Family(
        description=description,
        geometry=geometry,
        wave=wave,
        porous=porous,
        defaults={
            "numerics.dp": 0.01,
            "numerics.dt_max": 1.0e-3,
            "run.t_end": t_end,
            "run.output_interval": output_interval,
        }
        | ({} if porous else {"numerics.h_over_dp": WAVE_H_OVER_DP}),
        check=_with_porous_checks(_flume_checks) if porous else _flume_checks,
    )


def _porous_tank_checks(scene: Scene) -> Iterator[str]:
    g = scene.geometry
    yield from _porous_checks(scene)
    if g.block_start + g.block_width > g.tank_length:
        yield (
            f"geometry.block_start + geometry.block_width = {_num(g.block_start + g.block_width)} m is beyond "
            f"geometry.tank_length = {_fmt(g.tank_length)}: the block must lie in the tank"
        )
    top = g.column_height if "column_height" in g else g.water_depth
    for name, value in (("geometry.block_height", g.block_height), (_water_name(g), top)):
        if value > g.tank_height:
            yield f"{name} = {_fmt(value)} is above geometry.tank_height = {_fmt(g.tank_height)}: it must fit in the tank"
    if "column_width" in g:
        if g.column_width > g.block_start:
            yield (
                f"geometry.column_width = {_fmt(g.column_width)} is beyond geometry.block_start = "
                f"{_fmt(g.block_start)}: the water column must stand in front of the porous dam"
            )
        if g.downstream_depth >= g.column_height:
            yield (
                f"geometry.downstream_depth = {_fmt(g.downstream_depth)} is not below geometry.column_height = "
                f"{_fmt(g.column_height)}"
            )


def _water_name(g) -> str:
    return "geometry.column_height" if "column_height" in g else "geometry.water_depth"


def _porous_channel_checks(scene: Scene) -> Iterator[str]:
    yield from _porous_checks(scene)
    yield from _poiseuille_checks(scene)


FAMILIES: dict[str, Family] = {
    "still-water": Family(
        description="a rectangular tank of water at rest (hydrostatic test)",
        geometry=(
            length("tank_length", 0.4, "inner length of the tank"),
            length("tank_height", 0.6, "inner height of the tank"),
            length("water_depth", 0.4, "depth of the water at rest"),
        ),
        defaults={"physics.turbulence": False, "numerics.dp": 0.01, "run.t_end": 1.0, "run.output_interval": 0.1},
        check=_still_water_checks,
    ),
    "sloshing-tank": Family(
        description="the first sloshing mode of a closed tank, started from linear potential flow (wave-period check)",
        geometry=(
            length("tank_length", 1.0, "inner length of the tank (the mode's half wavelength)"),
            length("tank_height", 0.4, "inner height of the tank"),
            length("water_depth", 0.21, "depth of the water at rest"),
            Field(
                "amplitude",
                "float",
                0.006,
                "surface amplitude of the mode (linear theory: much smaller than the depth and the tank length)",
                unit="m",
                bounds=NON_NEGATIVE,
            ),
        ),
        defaults={
            "physics.turbulence": False,
            "numerics.dp": 0.02,
            "numerics.h_over_dp": WAVE_H_OVER_DP,
            "run.t_end": 1.5,
            "run.output_interval": 0.01,
        },
        check=_sloshing_checks,
    ),
    "dam-break": Family(
        description="a water column at the left wall of a tank, released at t = 0",
        geometry=(
            length("column_width", 0.146, "width of the water column"),
            length("column_height", 0.292, "height of the water column"),
            length("tank_length", 0.584, "inner length of the tank"),
            length("tank_height", 0.584, "inner height of the tank"),
        ),
        defaults={"numerics.dp": 0.0073, "numerics.dt_max": 2.5e-4, "run.t_end": 0.4, "run.output_interval": 0.01},
        check=_dam_break_checks,
    ),
    "poiseuille": Family(
        description="a channel between two plane walls, periodic in x, driven by a body force",
        geometry=(
            length("channel_height", 1.0e-3, "distance between the walls"),
            length("channel_length", 4.0e-4, "periodic length of the channel in x"),
        ),
        defaults={
            "physics.gravity": (1.0e-4, 0.0),
            "physics.turbulence": False,
            "numerics.dp": 2.5e-5,
            "numerics.dt_max": 1.0e-4,
            "run.t_end": 1.0,
            "run.output_interval": 0.05,
        },
        check=_poiseuille_checks,
    ),
    "steep-solid": _flume_family(
        "a solitary wave running up a solid 1:2.08 beach (flat bed 2.07 m, h0 = 0.21 m)",
        _flume_fields(2.07, 2.08, 3.0),
        _wave_fields(0.163, (1.0, 1.5, 2.0)),
        t_end=4.5,
        output_interval=0.02,
    ),
    "mild-solid": _flume_family(
        "a solitary wave breaking on and running up a solid 1:20 beach (flat bed 2.0 m, h0 = 0.21 m)",
        _flume_fields(2.0, 20.0, 10.0),
        _wave_fields(0.28, (1.0, 1.5, 2.0)),
        t_end=10.0,
        output_interval=0.02,
    ),
    "solitary-flat": _flume_family(
        "a solitary wave travelling along a flat flume (propagation check)",
        _flume_fields(None, None, 6.0),
        _wave_fields(0.2, (1.5, 3.0, 4.5)),
        t_end=4.5,
        output_interval=0.01,
    ),
    "steep-porous-beach": _flume_family(
        "a solitary wave running up a permeable 1:2.08 beach: the whole triangle x >= 2.07 m porous",
        _flume_fields(2.07, 2.08, 3.0),
        _wave_fields(0.163, (1.0, 1.5, 2.0)),
        t_end=4.5,
        output_interval=0.02,
        porous=_porous_fields(3.02e-7, flume=True),
    ),
    "mild-porous-beach": _flume_family(
        "a solitary wave running up a permeable 1:20 beach: the whole triangle x >= 2.0 m porous",
        _flume_fields(2.0, 20.0, 10.0),
        _wave_fields(0.28, (1.0, 1.5, 2.0)),
        t_end=10.0,
        output_interval=0.02,
        porous=_porous_fields(3.02e-7, flume=True),
    ),
    "steep-porous-layer": _flume_family(
        "a solitary wave running up a porous layer on a solid 1:2.08 slope (layer toe at x = 2.07 m)",
        (*_flume_fields(2.07, 2.08, 3.0), _layer_offset(0.30)),
        _wave_fields(0.163, (1.0, 1.5, 2.0)),
        t_end=4.5,
        output_interval=0.02,
        porous=_porous_fields(3.02e-7, flume=True),
    ),
    "mild-porous-layer": _flume_family(
        "a solitary wave running up a porous layer on a solid 1:20 slope (layer toe at x = 2.0 m)",
        (*_flume_fields(2.0, 20.0, 10.0), _layer_offset(1.50)),
        _wave_fields(0.28, (1.0, 1.5, 2.0)),
        t_end=10.0,
        output_interval=0.02,
        porous=_porous_fields(3.02e-7, flume=True),
    ),
    "porous-still-water": Family(
        description="a tank of water at rest with a porous block standing on the bed through the surface",
        geometry=(
            length("tank_length", 0.6, "inner length of the tank"),
            length("tank_height", 0.5, "inner height of the tank"),
            length("water_depth", 0.3, "depth of the water at rest"),
            length("block_start", 0.2, "x of the block's left face"),
            length("block_width", 0.2, "width of the block"),
            length("block_height", 0.4, "height of the block above the bed"),
        ),
        porous=_porous_fields(1.21e-6),
        defaults={"physics.turbulence": False, "numerics.dp": 0.01, "run.t_end": 1.0, "run.output_interval": 0.1},
        check=_porous_tank_checks,
    ),
    "porous-dam-break": Family(
        description="dam break through a porous dam of crushed rock (Liu et al. 1999)",
        geometry=(
            length("tank_length", 0.892, "inner length of the tank"),
            length("tank_height", 0.45, "inner height of the tank"),
            length("column_width", 0.281, "width of the water column behind the gate"),
            length("column_height", 0.24, "depth of the water column"),
            Field(
                "downstream_depth",
                "float",
                0.022,
                "still water beyond the gate, in and past the dam",
                "m",
                NON_NEGATIVE,
            ),
            length("block_start", 0.30, "x of the dam's upstream face"),
            length("block_width", 0.29, "width of the dam"),
            length("block_height", 0.30, "height of the dam"),
        ),
        porous=_porous_fields(0.0, grain_diameter=0.0159),
        defaults={"numerics.dp": 0.005, "run.t_end": 2.2, "run.output_interval": 0.1},
        check=_porous_tank_checks,
    ),
    "porous-channel": Family(
        description="gravity-driven flow through a uniform porous medium between plane walls, periodic in x",
        geometry=(
            length("channel_height", 0.05, "distance between the walls"),
            length("channel_length", 0.05, "periodic length of the channel in x"),
        ),
        porous=_porous_fields(3.02e-7),
        defaults={
            "physics.gravity": (9.81, 0.0),
            "physics.turbulence": False,
            "numerics.dp": 0.0025,
            "numerics.dt_max": 2.5e-4,
            "run.t_end": 0.2,
            "run.output_interval": 0.02,
        },
        check=_porous_channel_checks,
    ),
}
"""Scene families by name; add entries to register new families."""
