"""The configuration schema: one pydantic model per table, TOML in and out.

Validation, defaults, the key tables of docs/configuration.md and the JSON
Schema (``stsmc-pin schema``) all come from these models and from the kinds
of the registries (:mod:`stsmc_pin.registry`): ``[reference]``,
``[controller]`` and ``[disturbance]`` take the keys of their kind's record,
``[faults]`` the keys of every fault kind.

Where a key is declared:

- ``[robot]``: :class:`RobotTable`; ``[plant]``: :class:`PlantTable`;
  ``[simulation]``: :class:`SimulationTable` (here);
- ``[reference]`` (formerly ``[trajectory]``, still read with a warning):
  the record of its kind in
  :data:`~stsmc_pin.reference.REFERENCES` (plus ``kind``);
- ``[controller]``: :class:`ControllerCommon` (``kind``, ``preset``,
  ``model_friction``) plus the record of its kind in
  :data:`~stsmc_pin.control.CONTROLLERS`;
- ``[disturbance]``: the record of its kind in
  :data:`~stsmc_pin.disturbance.DISTURBANCES`;
- ``[faults]``: the records of :data:`~stsmc_pin.faults.FAULTS`.

A key's type carries its checks (:mod:`stsmc_pin.fields`), so a bad value is
refused with a line naming it, e.g.
``reference.amplitude: expected a number or 6 numbers, got 3``; checks that
need the robot (joint limits, frames, files) are made when the run is built
(:mod:`stsmc_pin.config.experiment`).
"""

from __future__ import annotations

import math
import re
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
import tomli_w
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    create_model,
    model_validator,
)
from typing_extensions import Self, TypeVar

from stsmc_pin.control import CONTROLLERS, PRESETS
from stsmc_pin.disturbance import DISTURBANCES
from stsmc_pin.errors import ConfigError, RenamedKeyWarning
from stsmc_pin.faults import FAULTS
from stsmc_pin.fields import (
    Flag,
    NonNegative,
    Params,
    PerJoint,
    PerJointPositive,
    Positive,
    PositiveCount,
    Text,
    Texts,
    check_number,
    choice_field,
    describe,
    fail,
    joint_values,
    problems,
)
from stsmc_pin.reference import REFERENCES, ReferenceParams
from stsmc_pin.registry import Registry

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ParamsT = TypeVar("ParamsT", bound=BaseModel)

#: Tables of a configuration, in file order.
SECTIONS = ("robot", "plant", "reference", "controller", "disturbance", "simulation", "faults")
#: Former table names, to the current ones (read with a :class:`RenamedKeyWarning`).
RENAMED_TABLES = {"trajectory": "reference"}
#: Default duration [s] and control rate [Hz].
DEFAULT_DURATION = 5.0
DEFAULT_RATE = 1000.0
#: Default local error bound of the plant's adaptive integration [rad and rad/s]
#: (``[simulation] plant_tolerance``; docs/performance.md shows what it costs).
DEFAULT_PLANT_TOLERANCE = 1e-9
#: Smallest ``plant_tolerance`` accepted [rad and rad/s]: below it the rounding
#: of the steps themselves (about 1e-16 of the state per step) exceeds it.
MIN_PLANT_TOLERANCE = 1e-14
#: Most control samples a run may log (duration x rate); 1e7 is about 2.8 h at 1 kHz.
MAX_SAMPLES = 10_000_000
#: Most RK4 sub-steps per control period (a 0.1 us plant step at 1 kHz).
MAX_SUBSTEPS = 10_000
#: Most RK4 plant steps of a run (duration x rate x substeps): about 10 min of
#: compiled integration of a 7-joint arm.
MAX_PLANT_STEPS = 1_000_000_000
#: Deepest nesting of tables and lists accepted in a configuration.
MAX_NESTING = 16


# ------------------------------------------------------------------ tables


def _xacro_args(value: object) -> dict[str, str]:
    if not isinstance(value, dict) or not all(
        isinstance(v, str | int | float | bool) for v in value.values()
    ):
        fail(
            'expected a table of argument values, e.g. { prefix = "left_" }, '
            f"got {describe(value)}"
        )
    return {str(k): str(v).lower() if isinstance(v, bool) else str(v) for k, v in value.items()}


class RobotTable(Params):
    """``[robot]``: the arm (none of urdf, mjcf, example: the packaged 2-link arm of the paper)."""

    urdf: Text | None = Field(
        None,
        description="a URDF file, or a xacro file (.xacro, .urdf.xacro) expanded in-process "
        "(a relative path starts at the configuration's folder)",
    )
    xacro_args: Annotated[dict[str, str], BeforeValidator(_xacro_args)] = Field(
        default_factory=dict,
        description='the xacro file\'s arguments, e.g. { prefix = "left_" }',
    )
    mjcf: Text | None = Field(
        None,
        description="an MJCF (MuJoCo XML) file: limits from joint ranges and actuator "
        "forcerange/ctrlrange, damping, friction loss and armature for the plant; needs "
        "stsmc_pin[mujoco]",
    )
    example: Text | None = Field(
        None, description="an example-robot-data name; `stsmc-pin robots` lists those that load"
    )
    locked_joints: Texts = Field(
        default_factory=list,
        description="joints locked at their neutral position (gripper fingers); a mimic joint "
        "must be locked with the joint it follows",
    )
    package_dirs: Texts = Field(
        default_factory=list,
        description="extra folders searched for `package://` meshes and $(find PKG) (URDF and "
        "xacro only); each must exist",
    )
    gravity: NonNegative | None = Field(
        None, description="magnitude along -z [m/s^2] (9.81; 9.8 for the 2-link arm)"
    )

    @model_validator(mode="after")
    def _one_source(self) -> Self:
        given = [k for k in ("urdf", "mjcf", "example") if getattr(self, k) is not None]
        if len(given) > 1:
            fail("give one of them, not both", key=", robot.".join(given))
        if self.xacro_args and self.urdf is None:
            fail("only used with robot.urdf (a .xacro file)", key="xacro_args")
        return self


def _effect(value: object, info: ValidationInfo) -> float | list[float] | dict[str, Any]:
    """A joint effect: values, or ``{ scale = x }`` on the model file's."""
    nv = (info.context or {}).get("nv")
    if isinstance(value, dict):
        unknown = [k for k in value if k != "scale"]
        if unknown:
            fail("unknown key; valid keys here: scale", at=f".{unknown[0]}")
        if "scale" not in value:
            fail("required", at=".scale")
        return {"scale": joint_values(value["scale"], nv, low=0.0, at=".scale")}
    return joint_values(value, nv, low=0.0)


class EffectScale(BaseModel):
    """``{ scale = x }``: the model file's values times ``x`` (one number or one per joint)."""

    model_config = ConfigDict(extra="forbid")
    scale: float | list[float]


#: A joint effect: a number >= 0, one per joint, or ``{ scale = x }``.
JointEffect = Annotated[float | list[float] | EffectScale, BeforeValidator(_effect)]


class PlantTable(Params):
    """``[plant]``: the simulated plant, where it differs from the controller's model."""

    mass_scale: PerJointPositive = Field(
        1.0,
        description="factor on the mass and inertia of the body each joint carries, in the "
        "simulated plant only: 1.2 is a plant 20 % heavier than the controller's model",
    )
    damping: JointEffect | None = Field(
        None,
        description="viscous joint damping [N m s/rad], >= 0 (the model file's, URDF "
        "`<dynamics damping>`)",
    )
    friction: JointEffect | None = Field(
        None,
        description="Coulomb joint friction f [N m], >= 0, smoothed as f tanh(v / "
        "friction_velocity) (the model file's, URDF `<dynamics friction>`)",
    )
    armature: JointEffect | None = Field(
        None,
        description="reflected rotor inertia [kg m^2], >= 0, added to the diagonal of M "
        "(the model file's; 0 from a URDF)",
    )
    friction_velocity: Positive | None = Field(
        None,
        description="velocity scale of the smoothed friction [rad/s] (0.01; at 3 times it the "
        "friction is within 0.5 % of f)",
    )


def _torque_limit(value: object, info: ValidationInfo) -> str | float | list[float]:
    nv = (info.context or {}).get("nv")
    if isinstance(value, str):
        if value not in ("none", "urdf"):
            count = f"{nv} numbers" if nv is not None else "one per joint"
            fail(f'\'{value}\' unknown; accepted: "none", "urdf", a number or {count} > 0 [N m]')
        return value
    return joint_values(value, nv, low=0.0, low_open=True)


#: A plant tolerance >= :data:`MIN_PLANT_TOLERANCE`.
PlantTolerance = Annotated[
    float,
    Field(ge=MIN_PLANT_TOLERANCE),
    BeforeValidator(lambda v: check_number(v, low=MIN_PLANT_TOLERANCE)),
]

#: ``"none"``, ``"urdf"`` or bounds > 0 [N m].
TorqueLimit = Annotated[
    Literal["none", "urdf"] | float | list[float], BeforeValidator(_torque_limit)
]


class SimulationTable(Params):
    """``[simulation]``: time, rate, plant integration, initial state and limits."""

    duration: Positive = Field(DEFAULT_DURATION, description="simulated time [s]")
    rate: Positive = Field(DEFAULT_RATE, description="control rate [Hz]")
    plant_tolerance: PlantTolerance | None = Field(
        None,
        description="the plant integrated by Dormand-Prince 5(4) steps whose estimated local "
        "error is at most this on every q [rad] and v [rad/s] (1e-9); below 1e-14 the steps' "
        "own rounding is larger; a run that cannot meet it within 10,000 steps between two "
        "samples stops with status step_limit",
    )
    substeps: PositiveCount | None = Field(
        None,
        description="instead of plant_tolerance: that many classic RK4 steps per control "
        "period, for comparison",
    )
    initial_q: PerJoint | None = Field(
        None, description="initial positions [rad] (home; [0, 0] on the 2-link arm)"
    )
    initial_v: PerJoint = Field(0.0, description="initial velocities [rad/s]")
    torque_limit: TorqueLimit = Field(
        "none",
        description='"none", "urdf" (the URDF effort limits) or a bound [N m], one or one per '
        "joint: the controller knows it, returns torques within it and conditions its STA "
        "while it binds",
    )
    v_max: Positive | None = Field(
        None,
        description="divergence bound on every joint velocity [rad/s] (twice the largest URDF "
        "velocity limit; 1000 without one)",
    )

    @model_validator(mode="after")
    def _budget(self) -> Self:
        duration, rate = self.duration, self.rate
        if duration < 1.0 / rate:
            fail(
                f"must be at least one control period (1 / rate = {1.0 / rate:g} s), "
                f"got {duration:g}",
                key="duration",
            )
        if duration * rate > MAX_SAMPLES:
            fail(
                f"duration x rate must be at most {MAX_SAMPLES:.0e} control samples "
                f"(the run is logged in memory), got {duration:g} s x {rate:g} Hz",
                key="duration",
            )
        if self.substeps is not None:
            if self.plant_tolerance is not None:
                fail(
                    "give substeps (fixed RK4 steps) or plant_tolerance (an error-controlled "
                    "step), not both",
                    key="substeps",
                )
            if self.substeps > MAX_SUBSTEPS:
                fail(f"expected at most {MAX_SUBSTEPS}, got {self.substeps}", key="substeps")
            if duration * rate * self.substeps > MAX_PLANT_STEPS:
                fail(
                    f"duration x rate x substeps must be at most {MAX_PLANT_STEPS:.0e} plant "
                    f"steps, got {duration:g} s x {rate:g} Hz x {self.substeps}",
                    key="substeps",
                )
        return self


class ControllerCommon(Params):
    """``[controller]`` keys of every kind (the kind's own keys are its record's)."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    preset: choice_field(PRESETS) = Field(  # type: ignore[valid-type]
        "paper", description="gain preset: paper or paper-set2-joint2"
    )
    model_friction: Flag = Field(
        False,
        description="true: the controller's model includes the model file's joint damping, "
        "friction and armature; false: it leaves them out",
    )


def faults_table() -> type[Params]:
    """``[faults]``: the keys of every fault kind of :data:`~stsmc_pin.faults.FAULTS`."""
    fields: dict[str, Any] = {}
    for _, record in FAULTS.items():
        for name, info in record.model_fields.items():
            fields[name] = (info.annotation, info)
    return create_model("FaultsTable", __base__=Params, **fields)


# ------------------------------------------------------------- validating


def validated(model: type[ParamsT], name: str, data: object, nv: int | None) -> ParamsT:
    """``model`` validated from ``data``; its problems as one ConfigError, keys prefixed ``name``."""
    if not isinstance(data, dict):
        raise ConfigError(f"{name}: expected a table ([{name}]), got {describe(data)}")
    try:
        return model.model_validate(data, context={"nv": nv})
    except ValidationError as exc:
        raise ConfigError(problems(exc, model, name)) from None


def kind_of(name: str, table: object, kinds: Registry[Any], default: str) -> str:
    """The ``kind`` key of a table: one of ``kinds`` (``default`` when absent)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{name}: expected a table ([{name}]), got {describe(table)}")
    kind = table.get("kind", default)
    if not isinstance(kind, str):
        raise ConfigError(f"{name}.kind: expected a string, got {describe(kind)}")
    if kind not in kinds:
        raise ConfigError(f"{name}.kind: '{kind}' unknown; accepted: {', '.join(kinds)}")
    return kind


def without(table: Mapping[str, Any], *keys: str) -> dict[str, Any]:
    """``table`` without ``keys``."""
    return {k: v for k, v in table.items() if k not in keys}


def current_tables(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with its tables under their current names (:data:`RENAMED_TABLES`).

    A former name is read as the new one, with one :class:`RenamedKeyWarning`
    naming the new table.

    Args:
        data: Tables by name (other keys, such as ``sweep``, are kept as they are).

    Raises:
        ConfigError: A table given under both its former and its current name.
    """
    out = dict(data)
    for old, new in RENAMED_TABLES.items():
        if old not in out:
            continue
        if new in out:
            raise ConfigError(f"{old}: the former name of [{new}]; give one of them, not both")
        warnings.warn(
            f"{old}: renamed; write [{new}] (the former name is read for now)",
            RenamedKeyWarning,
            stacklevel=2,
        )
        out = {new if k == old else k: v for k, v in out.items()}
    return out


def renamed_key(key: str) -> str:
    """A dotted configuration key with its table's current name (no warning)."""
    table, dot, rest = key.partition(".")
    new = RENAMED_TABLES.get(table)
    return f"{new}.{rest}" if new is not None and dot else key


def current_keys(table: Mapping[Any, Any], where: str) -> dict[Any, Any]:
    """``table`` (dotted configuration keys to values) with its keys' tables under their current names.

    A key under a former table name (``"trajectory.amplitude"``) is read as
    the new one (``"reference.amplitude"``), with one :class:`RenamedKeyWarning`.

    Args:
        table: E.g. a ``[sweep.vary]`` table; keys that are not strings are kept.
        where: The table's name in messages, e.g. ``"sweep.vary"``.

    Raises:
        ConfigError: A key given under both its former and its current name.
    """
    out: dict[Any, Any] = {}
    for key, value in table.items():
        new = renamed_key(key) if isinstance(key, str) else key
        if new != key:
            if new in table:
                raise ConfigError(
                    f'{where}."{key}": the former name of "{new}"; give one of them, not both'
                )
            warnings.warn(
                f'{where}."{key}": renamed; write "{new}" (the former name is read for now)',
                RenamedKeyWarning,
                stacklevel=2,
            )
        out[new] = value
    return out


def check_sections(data: object) -> dict[str, Any]:
    """The configuration's tables, known names only (former names read as the new ones)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"configuration: expected tables, got {describe(data)}")
    unknown = [k for k in data if k not in SECTIONS and k not in RENAMED_TABLES]
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown table; valid tables: {', '.join(SECTIONS)}")
    return current_tables(data)


# ------------------------------------------------------------ JSON Schema


def _kind_model(table: str, kind: str, record: type[Params], base: type[Params] | None) -> Any:
    """The keys of ``record``, ``kind`` and ``base``'s, as one model for the JSON Schema."""
    fields: dict[str, Any] = {"kind": (Literal[kind], Field(kind, description=record.__doc__))}
    for model in (base, record):
        if model is not None:
            fields.update({n: (f.annotation, f) for n, f in model.model_fields.items()})
    name = f"{table}_{kind}".replace("-", "_")
    return create_model(name, __config__=ConfigDict(extra="forbid"), **fields)


def _kinds(table: str, registry: Registry[Any], base: type[Params] | None = None) -> Any:
    models = tuple(_kind_model(table, k, record, base) for k, record in registry.items())
    return models[0] if len(models) == 1 else Union[models]  # noqa: UP007


def _file_tables() -> dict[str, type[BaseModel]]:
    """The tables of a sweep file (``[sweep]``) and of a tune file (``[tune]``)."""
    from stsmc_pin.sweep.spec import SweepTable  # they build on this module
    from stsmc_pin.tune.spec import TuneTable

    return {"sweep": SweepTable, "tune": TuneTable}


def schema_model() -> type[BaseModel]:
    """The whole configuration as one model (every table optional), for :func:`json_schema`.

    It also has the ``[sweep]`` and ``[tune]`` tables, so that one schema
    checks configurations, sweep files and tune files.
    """
    tables: dict[str, Any] = {
        "robot": RobotTable,
        "plant": PlantTable,
        "reference": _kinds("reference", REFERENCES),
        "controller": _kinds("controller", CONTROLLERS, ControllerCommon),
        "disturbance": _kinds("disturbance", DISTURBANCES),
        "simulation": SimulationTable,
        "faults": faults_table(),
    }
    fields: dict[str, Any] = {name: (kind | None, None) for name, kind in tables.items()}
    for old, current in RENAMED_TABLES.items():  # still read: an editor flags them as deprecated
        fields[old] = (
            tables[current] | None,
            Field(None, description=f"former name of [{current}]", deprecated=True),
        )
    for name, table in _file_tables().items():
        fields[name] = (
            table | None,
            Field(None, description=f"only in a {name} file (stsmc-pin {name}): {table.__doc__}"),
        )
    return create_model("StsmcPinConfiguration", __config__=ConfigDict(extra="forbid"), **fields)


def _strip_nulls(node: Any) -> Any:
    """TOML has no null: drop the ``null`` branches and ``default: null`` of unset keys."""
    if isinstance(node, list):
        return [_strip_nulls(x) for x in node]
    if not isinstance(node, dict):
        return node
    out = {k: _strip_nulls(v) for k, v in node.items() if not (k == "default" and v is None)}
    branches = out.get("anyOf")
    if isinstance(branches, list):
        kept = [b for b in branches if b != {"type": "null"}]
        if len(kept) == 1:
            del out["anyOf"]
            out = {**kept[0], **out}
        else:
            out["anyOf"] = kept
    return out


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a configuration file (draft 2020-12), as ``stsmc-pin schema`` prints it.

    It lists the kinds declared when it is called (plugins included).
    """
    schema = _strip_nulls(schema_model().model_json_schema())
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://stsmc-pin.invalid/configuration.schema.json",
        "title": "stsmc-pin experiment configuration",
        "description": "Every table and key optional; docs/configuration.md",
        **schema,
    }


# ------------------------------------------------------------- key tables


def _type_text(prop: dict[str, Any]) -> str:
    """A JSON Schema fragment in words, for the docs' key tables."""
    if "anyOf" in prop:
        parts = [_type_text(p) for p in prop["anyOf"]]
        if parts[:2] == ["number", "list of numbers"]:
            return "number or one per joint" + (
                ", or { scale = ... }" if "table" in parts[2:] else ""
            )
        return " or ".join(parts)
    if "enum" in prop:
        return " or ".join(f'"{v}"' for v in prop["enum"])
    if "const" in prop:
        return f'"{prop["const"]}"'
    kind = prop.get("type")
    if kind == "number":
        if "maximum" in prop and ("minimum" in prop or "exclusiveMinimum" in prop):
            low = prop.get("minimum", prop.get("exclusiveMinimum"))
            return f"number in {'[' if 'minimum' in prop else '('}{low:g}, {prop['maximum']:g}]"
        if "exclusiveMinimum" in prop:
            return f"number > {prop['exclusiveMinimum']:g}"
        if "minimum" in prop:
            return f"number >= {prop['minimum']:g}"
        return "number"
    if kind == "integer":
        return f"integer >= {prop['minimum']}" if "minimum" in prop else "integer"
    if kind == "boolean":
        return "true or false"
    if kind == "string":
        return "string"
    if kind == "array":
        inner = prop.get("items", {}).get("type")
        if inner == "array":
            return "rows of numbers"
        n = prop.get("minItems") if prop.get("minItems") == prop.get("maxItems") else None
        what = {"number": "numbers", "string": "strings"}.get(str(inner), "values")
        return f"{n} {what}" if n else f"list of {what}"
    return "table"


def _default_text(info: Any) -> str:
    if info.is_required():
        return "required"
    default = info.get_default(call_default_factory=True)
    if default is None:
        return ""
    if isinstance(default, bool):
        return f"`{str(default).lower()}`"
    if isinstance(default, str):
        return f'`"{default}"`'
    if isinstance(default, float):
        return f"`{default:g}`"
    return f"`{default}`"


def key_table(model: type[BaseModel], skip: Sequence[str] = ()) -> list[str]:
    """Markdown rows ``| key | accepts | default | meaning |`` of a table's model."""
    props = _strip_nulls(model.model_json_schema()).get("properties", {})
    rows = []
    for name, info in model.model_fields.items():
        if name in skip:
            continue
        accepts = _type_text(props.get(name, {}))
        meaning = (info.description or "").replace("|", "\\|")
        rows.append(f"| `{name}` | {accepts} | {_default_text(info)} | {meaning} |")
    return rows


_HEAD = ["| Key | Accepts | Default | Meaning |", "|---|---|---|---|"]


def key_tables() -> dict[str, str]:
    """The docs' key tables (Markdown), by name: ``robot``, ``plant``, ``simulation``,
    ``faults``, ``controller``, ``sweep``, ``tune``, ``tune.robust``, and one per kind: ``reference.sine``,
    ``controller.bf-sta``, ``disturbance.paper``, ...

    docs/configuration.md holds them between ``<!-- keys NAME -->`` and
    ``<!-- /keys -->`` (tests/test_docs.py checks that they match).
    """
    out = {
        "robot": key_table(RobotTable),
        "plant": key_table(PlantTable),
        "simulation": key_table(SimulationTable),
        "faults": key_table(faults_table()),
        "controller": key_table(ControllerCommon),
    }
    out["reference"] = key_table(ReferenceParams)
    files = _file_tables()
    out["sweep"] = key_table(files["sweep"])
    out["tune"] = key_table(files["tune"], skip=("robust",))
    from stsmc_pin.tune.spec import TuneRobustTable  # it builds on this module

    out["tune.robust"] = key_table(TuneRobustTable)
    for axis, registry, common in (
        ("reference", REFERENCES, tuple(ReferenceParams.model_fields)),
        ("controller", CONTROLLERS, ()),
        ("disturbance", DISTURBANCES, ()),
    ):
        for kind, record in registry.items():
            out[f"{axis}.{kind}"] = key_table(record, skip=common)
    return {name: "\n".join([*_HEAD, *rows]) if rows else "(no keys)" for name, rows in out.items()}


# ------------------------------------------------------------------ TOML


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigError: Missing file or invalid TOML (with the parser's position).
    """
    path = Path(path)
    try:
        with path.open("rb") as handle:
            data = tomllib.load(handle)
    except RecursionError:
        raise ConfigError(f"{path}: nested more than {MAX_NESTING} tables or lists deep") from None
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    key = _too_deep(data)
    if key is not None:
        raise ConfigError(f"{key}: nested more than {MAX_NESTING} tables or lists deep")
    return data


def _too_deep(data: Mapping[str, Any]) -> str | None:
    """The first key nested deeper than :data:`MAX_NESTING` (without recursion), or None."""
    stack: list[tuple[str, object, int]] = [(str(k), v, 1) for k, v in data.items()]
    while stack:
        key, value, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth > MAX_NESTING:
                return key
            items = value.items() if isinstance(value, dict) else enumerate(value)
            stack.extend(
                (f"{key}.{k}" if isinstance(value, dict) else f"{key}[{k}]", v, depth + 1)
                for k, v in items
            )
    return None


def _plain(value: object, name: str) -> object:
    """``value`` as the types tomli-w writes; None entries of tables are left out."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{name}.{k}") for k, v in value.items() if v is not None}
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        if not math.isfinite(x):
            raise ConfigError(f"{name}: cannot write the non-finite number {x} to TOML")
        return x
    if isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v, name) for v in value]
    raise ConfigError(f"{name}: cannot write {type(value).__name__} to TOML")


def to_toml(config: Mapping[str, Mapping[str, object]], header: str = "") -> str:
    """TOML text of a configuration (written by tomli-w): one ``[table]`` per entry.

    Args:
        config: Table name to ``{key: value}``; values are numbers, booleans,
            strings, paths, (nested) lists of them, or tables (mappings). A
            value ``None`` is left out.
        header: Comment lines written first (without the ``#``).

    Returns:
        Text that :func:`tomllib.loads` reads back to ``config`` (tuples as
        lists, paths as strings).

    Raises:
        ConfigError: A value TOML cannot hold (``nan``, ``inf``, an object).
    """
    tables = {str(k): _plain(v, str(k)) for k, v in config.items()}
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    text = tomli_w.dumps(tables)
    return "\n".join([*lines, text]) if lines else text


_BLOCK = re.compile(r"<!-- keys (?P<name>[\w.-]+) -->.*?<!-- /keys -->", re.S)


def fill_key_tables(text: str) -> str:
    """``text`` (a Markdown page) with every ``<!-- keys NAME -->`` block regenerated.

    Raises:
        KeyError: A block names a table :func:`key_tables` does not make.
    """
    tables = key_tables()
    return _BLOCK.sub(
        lambda m: f"<!-- keys {m['name']} -->\n{tables[m['name']]}\n<!-- /keys -->", text
    )
