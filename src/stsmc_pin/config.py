"""Experiment configurations in TOML: one file describes a whole run.

A configuration has seven tables, every key optional::

    [robot]        urdf = "arm.urdf" (or .xacro) | mjcf = "arm.xml" | example = "ur5";
                   xacro_args; locked_joints; package_dirs; gravity
    [plant]        mass_scale, damping, friction, armature, friction_velocity (the simulated plant)
    [trajectory]   kind = "paper" | "sine" | "quintic" | "waypoints" | "cartesian" | "circle"
                   and its parameters
    [controller]   kind = "bf-sta" | "fixed-sta" | "ct-pd"; discretization; preset; overrides
    [disturbance]  kind = "paper" | "sine" | "none" and its parameters
    [simulation]   duration, rate, plant_tolerance | substeps, initial_q, initial_v,
                   torque_limit, v_max
    [faults]       delay, sigma_q, sigma_v, noise_seed (faults of the control loop)

Per-joint parameters take one number (every joint) or one number per moving
joint. Relative paths resolve from the configuration file's folder. Unknown
tables or keys, wrong types, wrong vector lengths and non-finite numbers
(``nan``, ``inf``) are refused with a :class:`~stsmc_pin.errors.ConfigError`
whose message starts with the key, e.g.
``trajectory.amplitude: expected a number or 6 numbers, got 3``.

Keys (defaults in brackets; "home" is ``robot.home()``, the middle of each
joint's range):

- ``[robot]``: ``urdf`` (a URDF path) or ``example`` (an example-robot-data
  name, ``stsmc-pin robots`` lists those that load), neither: the packaged
  2-link arm of the paper; ``locked_joints`` ([]: joints locked at their
  neutral position, e.g. gripper fingers; a mimic joint is locked together
  with the joint it follows); ``package_dirs`` ([]: folders searched for
  ``package://`` meshes, URDF only); ``gravity`` [m/s^2] along ``-z`` (9.81;
  9.8 for the 2-link arm).
- ``[plant]``: ``mass_scale`` (1: factor > 0 on the mass and inertia of the
  body each joint carries, in the simulated plant only; 1.2 = 20 % heavier);
  the joint effects of :mod:`stsmc_pin.plant`, each a number (every joint),
  one number per joint, or ``{ scale = x }`` (``x``, one number or one per
  joint, times the model file's values), default the model file's values
  (the URDF's ``<dynamics damping friction>``; no armature):
  ``damping`` [N m s/rad] (viscous, >= 0), ``friction`` [N m] (Coulomb,
  >= 0, smoothed as ``f tanh(v / friction_velocity)``), ``armature``
  [kg m^2] (reflected rotor inertia, >= 0); ``friction_velocity`` [rad/s]
  (0.01, > 0).
- ``[trajectory]``: ``kind`` ("paper" for the 2-link arm, else "sine").
  "paper": no parameter, 2 joints. "sine": ``amplitude`` [rad] (0.3),
  ``frequency`` [Hz] (0.5), ``phase`` [rad] (0), ``offset`` [rad] (home).
  "quintic": ``q0`` (``initial_q``), ``q1`` (``q0`` + 0.3), ``t0`` [s] (0),
  ``t1`` [s] (``t0`` + half the duration). "waypoints": ``times`` [s]
  (required, at least 2, increasing), ``positions`` (required, one row per
  time), ``bc_type`` ("clamped": zero velocity at both ends, or "natural":
  zero acceleration); the end waypoints are held before and after.
  Task-space kinds (a path of a frame of the model, solved into a joint
  reference by inverse kinematics with pink from ``initial_q`` at the
  control rate; :mod:`stsmc_pin.cartesian`; needs ``pip install
  "stsmc_pin[task]"``): "cartesian": ``frame`` (required, e.g. "tool0"),
  ``times`` [s] (required, at least 2, increasing), ``positions`` [m]
  (required, one ``[x, y, z]`` in the world frame per time), optional
  ``orientations`` (one quaternion ``[x, y, z, w]`` per time) or ``rpy``
  (one ``[roll, pitch, yaw]`` [rad] per time; without either the frame keeps
  its initial orientation), at rest at the first and last time; "circle":
  ``frame`` (required), ``center`` [m] (required), ``radius`` [m]
  (required), ``normal`` ([0, 0, 1]), ``frequency`` [Hz] (0.5), from the
  point of the circle nearest to the frame's initial position, keeping its
  initial orientation. Both: ``tolerance`` [m and rad] (1e-6): a pose the
  IK does not reach within it, or only outside the joint position or
  velocity limits, is refused with its time. Every
  kind: ``blend`` [s] (0.5; 0 for "paper", which keeps its own start, and for
  the task-space kinds, solved from ``initial_q``): a trajectory that would
  start away from ``initial_q``/``initial_v`` is blended in from that state
  by a quintic correction that fades out over ``blend`` seconds
  (:class:`~stsmc_pin.reference.BlendedReference`); 0 turns it off.
- ``[controller]``: ``model_friction`` (false: the controller's model leaves
  out the joint damping, friction and armature; true: it includes the model
  file's, not the ``[plant]`` changes), ``kind`` ("bf-sta", "fixed-sta" or "ct-pd"),
  ``discretization`` (the controller package's default; "explicit",
  "implicit", "implicit-dc"; none for "ct-pd"), ``preset`` ("paper" or
  "paper-set2-joint2"), and any override of
  :data:`stsmc_pin.control.OVERRIDES`: ``surface``, ``beta``, ``alpha``,
  ``e_min``, ``gamma``, ``de_min``, ``delay_compensation``, ``w0``; for
  "bf-sta" the tables ``[controller.k1]`` and ``[controller.k2]`` (some of
  ``rho``, ``zeta``, ``b``, ``eps``, merged onto the preset's) and ``t1``,
  ``mode``, ``delta``; for "fixed-sta" ``k1``, ``k2``; for "ct-pd" ``kp``,
  ``kd``.
- ``[disturbance]``: ``kind`` ("paper" for the 2-link arm, else "none");
  "paper": ``amplitude`` [N m] (1); "sine": ``amplitude`` [N m] (1),
  ``frequency`` [Hz] (10), ``phase`` [rad] (0).
- ``[simulation]``: ``duration`` [s] (5), ``rate`` [Hz] (1000),
  ``plant_tolerance`` [rad and rad/s] (1e-9: the plant integrated by
  Dormand-Prince 5(4) steps whose estimated local error is at most this on
  every q and v; at least 1e-14; a run that cannot meet it within 10,000
  steps between two samples stops with status "step_limit") or instead ``substeps`` (that many classic RK4 steps per
  control period, for comparison), ``initial_q`` [rad] (home; [0, 0] on the 2-link arm),
  ``initial_v`` [rad/s] (0), ``torque_limit`` ("none", "urdf" for the URDF
  effort limits, or a bound [N m]: the controller knows it, returns torques
  within it and conditions its STA while it binds), ``v_max`` [rad/s]
  (divergence bound; twice the largest URDF velocity limit, 1000 if the URDF
  has none). A run whose plant leaves its URDF position or velocity limits
  stops with status "limit_exceeded".
- ``[faults]``: ``delay`` (0: computation delay in control samples,
  :class:`~stsmc_pin.faults.ComputationDelay`), ``sigma_q`` [rad] and
  ``sigma_v`` [rad/s] (0: standard deviations of Gaussian noise on the
  measured ``q`` and ``v``, :class:`~stsmc_pin.faults.MeasurementNoise`),
  ``noise_seed`` (1: seed of that noise).

So an empty file is the paper's case, and a file naming only a robot (and
perhaps a trajectory kind) tracks a 0.3 rad, 0.5 Hz sine about home with the
BF-STA and the "paper" preset.

Tuning advice (what to change first, and why the presets carry over to any
arm) is in docs/tutorials/tuning.md.

:meth:`Experiment.to_toml` writes the fully resolved configuration (every
default filled in, every per-joint value spelled out, paths absolute), which
loads back to the same run.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pydantic import ValidationError

from stsmc_pin.control import (
    CONTROLLERS,
    PRESETS,
    Controller,
    build_controller,
    controller_params,
)
from stsmc_pin.control.limits import torque_limits
from stsmc_pin.disturbance import DISTURBANCES, Disturbance
from stsmc_pin.errors import (
    ConfigError,
    ConfigProblemsError,
    MissingDependencyError,
    ModelProblemsError,
    ParameterError,
    RobotModelError,
)
from stsmc_pin.faults import FAULTS, FaultParams, with_faults
from stsmc_pin.fields import Params, describe, joined, problems
from stsmc_pin.metrics import compute_metrics, write_metrics
from stsmc_pin.outputs import output_folder
from stsmc_pin.plant import JOINT_EFFECTS
from stsmc_pin.reference import REFERENCES, Reference, ReferenceContext, blend_in
from stsmc_pin.registry import Registry
from stsmc_pin.result import JOINT_ARRAYS, Result, write_text_atomic
from stsmc_pin.robot import STANDARD_GRAVITY, RobotModel, RobotSource
from stsmc_pin.simulate import default_v_max, simulate
from stsmc_pin.two_link import PAPER_GRAVITY

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ParamsT = TypeVar("ParamsT", bound=Params)

#: Tables of a configuration, in file order.
SECTIONS = ("robot", "plant", "trajectory", "controller", "disturbance", "simulation", "faults")
#: Default sine amplitude [rad] and frequency [Hz] for a robot other than the paper's.
DEFAULT_SINE_AMPLITUDE = 0.3
DEFAULT_SINE_FREQUENCY = 0.5
#: Default duration [s] and control rate [Hz].
DEFAULT_DURATION = 5.0
DEFAULT_RATE = 1000.0
#: Default local error bound of the plant's adaptive integration [rad and rad/s]
#: (``[simulation] plant_tolerance``; docs/performance.md shows what it costs).
DEFAULT_PLANT_TOLERANCE = 1e-9
#: Smallest ``plant_tolerance`` accepted [rad and rad/s]: below it the rounding
#: of the steps themselves (about 1e-16 of the state per step) exceeds it.
MIN_PLANT_TOLERANCE = 1e-14
#: Slack allowed on joint limits when checking a trajectory [rad or m].
LIMIT_TOLERANCE = 1e-9
#: Most control samples a run may log (duration x rate); 1e7 is about 2.8 h at 1 kHz.
MAX_SAMPLES = 10_000_000
#: Most RK4 sub-steps per control period (a 0.1 us plant step at 1 kHz).
MAX_SUBSTEPS = 10_000
#: Most RK4 plant steps of a run (duration x rate x substeps): about 10 min of
#: compiled integration of a 7-joint arm.
MAX_PLANT_STEPS = 1_000_000_000
#: Deepest nesting of tables and lists accepted in a configuration.
MAX_NESTING = 16


# ---------------------------------------------------------------- reading


#: Short description of a TOML value for an error message (kept for the sweep reader).
_describe = describe


class _Table:
    """One table of the configuration: typed getters whose errors name ``table.key``.

    Every getter records its key as valid; :meth:`finish` then refuses any key
    that no getter asked for, listing the valid ones.
    """

    def __init__(self, name: str, data: object, nv: int | None = None) -> None:
        if not isinstance(data, dict):
            raise ConfigError(f"{name}: expected a table ([{name}]), got {_describe(data)}")
        self.name = name
        self.data: dict[str, Any] = data
        self.nv = nv
        self.valid: list[str] = []

    def key(self, key: str) -> str:
        return f"{self.name}.{key}"

    def has(self, key: str) -> bool:
        if key not in self.valid:
            self.valid.append(key)
        return key in self.data

    def raw(self, key: str) -> Any:
        self.has(key)
        return self.data.get(key)

    def number(
        self,
        key: str,
        default: float,
        *,
        low: float | None = None,
        low_open: bool = False,
    ) -> float:
        """A finite number; ``low`` bounds it below (strictly when ``low_open``)."""
        if not self.has(key):
            return float(default)
        return _number(self.key(key), self.data[key], low=low, low_open=low_open)

    def integer(self, key: str, default: int, *, low: int) -> int:
        """An integer >= ``low``."""
        if not self.has(key):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.key(key)}: expected an integer, got {_describe(value)}")
        if value < low:
            raise ConfigError(f"{self.key(key)}: expected an integer >= {low}, got {value}")
        return int(value)

    def string(self, key: str, default: str, choices: Sequence[str] | None = None) -> str:
        """A string, one of ``choices`` when given."""
        if not self.has(key):
            value: object = default
        else:
            value = self.data[key]
        if not isinstance(value, str):
            raise ConfigError(f"{self.key(key)}: expected a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            raise ConfigError(f"{self.key(key)}: '{value}' unknown; accepted: {', '.join(choices)}")
        return value

    def strings(self, key: str) -> list[str]:
        """A list of strings (default empty)."""
        if not self.has(key):
            return []
        value = self.data[key]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(
                f"{self.key(key)}: expected a list of strings, got {_describe(value)}"
            )
        return list(value)

    def vector(
        self,
        key: str,
        default: float | Sequence[float] | np.ndarray | None,
        *,
        low: float | None = None,
        low_open: bool = False,
    ) -> list[float]:
        """One number per joint, from a number or a list of ``nv`` numbers.

        Raises:
            ConfigError: Missing with no default, wrong type or length,
                non-finite or below ``low``.
        """
        assert self.nv is not None
        if not self.has(key):
            if default is None:
                raise ConfigError(f"{self.key(key)}: required")
            value: object = np.broadcast_to(np.asarray(default, dtype=float), (self.nv,)).tolist()
        else:
            value = self.data[key]
        return _vector(self.key(key), value, self.nv, low=low, low_open=low_open)

    def optional_vector(
        self, key: str, *, low: float | None = None, low_open: bool = False
    ) -> list[float] | None:
        """Like :meth:`vector`, but None when the key is absent."""
        if not self.has(key):
            return None
        return self.vector(key, None, low=low, low_open=low_open)

    def finish(self) -> None:
        """Refuse keys no getter asked for."""
        unknown = [k for k in self.data if k not in self.valid]
        if unknown:
            valid = ", ".join(self.valid) if self.valid else "none"
            raise ConfigError(f"{self.key(unknown[0])}: unknown key; valid keys here: {valid}")


def _number(name: str, value: object, *, low: float | None = None, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name}: expected a number, got {_describe(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{name}: expected a finite number, got {x}")
    if low is not None and (x <= low if low_open else x < low):
        raise ConfigError(f"{name}: expected a number {'>' if low_open else '>='} {low}, got {x}")
    return x


def _vector(
    name: str, value: object, nv: int, *, low: float | None = None, low_open: bool = False
) -> list[float]:
    if isinstance(value, list):
        if len(value) != nv:
            raise ConfigError(f"{name}: expected a number or {nv} numbers, got {len(value)}")
        return [_number(f"{name}[{i}]", x, low=low, low_open=low_open) for i, x in enumerate(value)]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name}: expected a number or {nv} numbers, got {_describe(value)}")
    return [_number(name, value, low=low, low_open=low_open)] * nv


def _resolve_path(base_dir: Path, text: str) -> Path:
    path = Path(text).expanduser()
    return path if path.is_absolute() else (base_dir / path).resolve()


# ----------------------------------------------------------- TOML writing


def _toml_string(text: str) -> str:
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(value: object, name: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        x = float(value)
        if not math.isfinite(x):
            raise ConfigError(f"{name}: cannot write the non-finite number {x} to TOML")
        # repr is the shortest text that reads back to the same float.
        return repr(x)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, Path):
        return _toml_string(str(value))
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v, name) for v in value) + "]"
    raise ConfigError(f"{name}: cannot write {type(value).__name__} to TOML")


def _toml_key(key: str) -> str:
    bare = key.isascii() and key.replace("_", "").replace("-", "").isalnum()
    return key if bare else _toml_string(key)


def _toml_table(path: str, entries: Mapping[str, object], lines: list[str]) -> None:
    """Append ``[path]`` with its plain values, then its sub-tables as ``[path.key]``."""
    if lines:
        lines.append("")
    lines.append(f"[{path}]")
    subtables = []
    for key, value in entries.items():
        if value is None:
            continue
        if isinstance(value, Mapping):
            subtables.append((key, value))
            continue
        lines.append(f"{_toml_key(key)} = {_toml_value(value, f'{path}.{key}')}")
    for key, value in subtables:
        _toml_table(f"{path}.{_toml_key(key)}", value, lines)


def to_toml(config: Mapping[str, Mapping[str, object]], header: str = "") -> str:
    """TOML text of a configuration: one ``[table]`` per entry, sub-tables nested.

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
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for table, entries in config.items():
        _toml_table(_toml_key(table), entries, lines)
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------- resolving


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


def _wrap(table: str, exc: Exception) -> ConfigError:
    """A ConfigError for ``exc`` raised while building ``table``.

    Messages of the package start with the parameter's name (``"alpha: ..."``),
    which becomes the key (``"controller.alpha: ..."``).
    """
    text = str(exc)
    match = re.match(r"([A-Za-z_]\w*): ", text)
    if match:
        return ConfigError(f"{table}.{text}")
    return ConfigError(f"{table}: {text}")


def _xacro_args(table: _Table) -> dict[str, str]:
    """``xacro_args``: a table of xacro argument values (strings, numbers or booleans)."""
    value = table.raw("xacro_args")
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(
        isinstance(v, str | int | float | bool) for v in value.values()
    ):
        raise ConfigError(
            f"robot.xacro_args: expected a table of argument values, e.g. "
            f'{{ prefix = "left_" }}, got {_describe(value)}'
        )
    return {str(k): str(v).lower() if isinstance(v, bool) else str(v) for k, v in value.items()}


def _resolve_robot(table: _Table, base_dir: Path) -> tuple[dict[str, Any], RobotModel]:
    has = {key: table.has(key) for key in ("urdf", "mjcf", "example")}
    table.has("locked_joints")
    table.has("package_dirs")
    table.has("gravity")
    given = [key for key, present in has.items() if present]
    if len(given) > 1:
        raise ConfigError(f"robot.{', robot.'.join(given)}: give one of them, not both")
    locked = table.strings("locked_joints")
    dirs = [str(_resolve_path(base_dir, d)) for d in table.strings("package_dirs")]
    for i, d in enumerate(dirs):
        if not Path(d).is_dir():
            raise ConfigError(f"robot.package_dirs[{i}]: no such folder {d}")
    xacro_args = _xacro_args(table)
    resolved: dict[str, Any] = {}
    if xacro_args and not has["urdf"]:
        raise ConfigError("robot.xacro_args: only used with robot.urdf (a .xacro file)")
    if has["urdf"] or has["mjcf"]:
        key = "urdf" if has["urdf"] else "mjcf"
        path = _resolve_path(base_dir, table.string(key, ""))
        gravity = table.number("gravity", STANDARD_GRAVITY, low=0.0)
        if key == "mjcf" and dirs:
            raise ConfigError("robot.package_dirs: only used with robot.urdf")
        source = RobotSource(
            key, str(path), tuple(locked), tuple(dirs), gravity, tuple(sorted(xacro_args.items()))
        )
        resolved[key] = str(path)
        where = f"robot.{key}"
    elif has["example"]:
        name = table.string("example", "")
        if dirs:
            raise ConfigError("robot.package_dirs: only used with robot.urdf")
        gravity = table.number("gravity", STANDARD_GRAVITY, low=0.0)
        source = RobotSource("example", name, tuple(locked), (), gravity)
        resolved["example"] = name
        where = "robot.example"
    else:
        if locked or dirs:
            key = "locked_joints" if locked else "package_dirs"
            raise ConfigError(f"robot.{key}: the default 2-link arm takes none (give robot.urdf)")
        gravity = table.number("gravity", PAPER_GRAVITY, low=0.0)
        source = RobotSource("default", gravity=gravity)
        where = "robot"
    table.finish()
    try:
        robot = RobotModel.from_source(source)
    except ModelProblemsError as exc:
        raise ConfigProblemsError(f"{where}: {exc.where}", exc.problems, exc.more) from None
    except RobotModelError as exc:
        # One line: a message quoting a parser's output may span several.
        text = " ".join(str(exc).split())
        raise ConfigError(
            f"robot.{text}" if text.startswith("locked_joints") else f"{where}: {text}"
        ) from None
    resolved["locked_joints"] = locked
    if dirs:
        resolved["package_dirs"] = dirs
    if xacro_args:
        resolved["xacro_args"] = xacro_args
    resolved["gravity"] = gravity
    return resolved, robot


def _is_paper_arm(robot: RobotModel) -> bool:
    return robot.source.kind == "default"


@dataclass(frozen=True)
class _Simulation:
    duration: float
    rate: float
    substeps: int | None
    plant_tolerance: float | None
    initial_q: list[float]
    initial_v: list[float]
    torque_limit: str | list[float]
    v_max: float

    def to_dict(self) -> dict[str, Any]:
        plant = (
            {"substeps": self.substeps}
            if self.substeps is not None
            else {"plant_tolerance": self.plant_tolerance}
        )
        return {
            "duration": self.duration,
            "rate": self.rate,
            **plant,
            "initial_q": self.initial_q,
            "initial_v": self.initial_v,
            "torque_limit": self.torque_limit,
            "v_max": self.v_max,
        }


def _resolve_simulation(table: _Table, robot: RobotModel) -> _Simulation:
    duration = table.number("duration", DEFAULT_DURATION, low=0.0, low_open=True)
    rate = table.number("rate", DEFAULT_RATE, low=0.0, low_open=True)
    if duration < 1.0 / rate:
        raise ConfigError(
            f"simulation.duration: must be at least one control period (1 / rate = {1.0 / rate:g} s), "
            f"got {duration:g}"
        )
    if duration * rate > MAX_SAMPLES:
        raise ConfigError(
            f"simulation.duration: duration x rate must be at most {MAX_SAMPLES:.0e} control samples "
            f"(the run is logged in memory), got {duration:g} s x {rate:g} Hz"
        )
    substeps: int | None = None
    tolerance: float | None = None
    if table.has("substeps") and table.has("plant_tolerance"):
        raise ConfigError(
            "simulation.substeps: give substeps (fixed RK4 steps) or plant_tolerance "
            "(an error-controlled step), not both"
        )
    if table.has("substeps"):
        substeps = table.integer("substeps", 1, low=1)
        if substeps > MAX_SUBSTEPS:
            raise ConfigError(
                f"simulation.substeps: expected at most {MAX_SUBSTEPS}, got {substeps}"
            )
        if duration * rate * substeps > MAX_PLANT_STEPS:
            raise ConfigError(
                f"simulation.substeps: duration x rate x substeps must be at most "
                f"{MAX_PLANT_STEPS:.0e} plant steps, got {duration:g} s x {rate:g} Hz x {substeps}"
            )
    else:
        tolerance = table.number(
            "plant_tolerance", DEFAULT_PLANT_TOLERANCE, low=MIN_PLANT_TOLERANCE
        )
    q0 = table.vector("initial_q", robot.home())
    v0 = table.vector("initial_v", 0.0)
    _check_limits("simulation.initial_q", np.array(q0), robot)
    limit: str | list[float]
    value = table.raw("torque_limit")
    if value is None or value == "none":
        limit = "none"
    elif value == "urdf":
        limit = "urdf"
    elif isinstance(value, str):
        raise ConfigError(
            f'simulation.torque_limit: \'{value}\' unknown; accepted: "none", "urdf", '
            f"a number or {robot.nv} numbers > 0 [N m]"
        )
    else:
        limit = table.vector("torque_limit", None, low=0.0, low_open=True)
    try:
        torque_limits(None if limit == "none" else limit, robot, table.key("torque_limit"))
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    v_max = table.number("v_max", default_v_max(robot), low=0.0, low_open=True)
    table.finish()
    return _Simulation(duration, rate, substeps, tolerance, q0, v0, limit, v_max)


def _check_limits(name: str, q: np.ndarray, robot: RobotModel, t: np.ndarray | None = None) -> None:
    """Refuse positions outside the joint limits; ``q`` is (nv,) or (N, nv) at times ``t``."""
    lo = robot.lower_position_limit - LIMIT_TOLERANCE
    hi = robot.upper_position_limit + LIMIT_TOLERANCE
    # lower == upper is what a URDF without limit values reads as: treat it as unlimited.
    limited = robot.upper_position_limit > robot.lower_position_limit
    rows = np.atleast_2d(q)
    bad = ((rows < lo) | (rows > hi)) & limited
    if not np.any(bad):
        return
    k, j = (int(i[0]) for i in np.nonzero(bad))
    when = f" at t = {t[k]:.4g} s" if t is not None else ""
    raise ConfigError(
        f"{name}: joint '{robot.joint_names[j]}' would be at {rows[k, j]:.6g}{when}, outside its "
        f"limits [{robot.lower_position_limit[j]:.6g}, {robot.upper_position_limit[j]:.6g}]"
    )


def _resolve_faults(data: object, nv: int) -> tuple[dict[str, Any], list[FaultParams]]:
    """The ``[faults]`` table: the keys of every fault kind of :data:`~stsmc_pin.faults.FAULTS`."""
    table = _kind_table("faults", data)
    owner = {key: kind for kind, record in FAULTS.items() for key in record.key_names()}
    unknown = [k for k in table if k not in owner]
    if unknown:
        raise ConfigError(f"faults.{unknown[0]}: unknown key; valid keys here: {', '.join(owner)}")
    resolved: dict[str, Any] = {}
    faults = []
    for kind, record_type in FAULTS.items():
        mine = {k: v for k, v in table.items() if owner[k] == kind}
        fault = _validated(record_type, "faults", mine, nv).resolved(nv)
        resolved.update(fault.to_dict())
        faults.append(fault)
    return resolved, faults


def _joint_effect(table: _Table, key: str, model_value: np.ndarray) -> list[float]:
    """A ``[plant]`` joint effect: values, ``{scale = x}`` on the model file's, or the file's."""
    if not table.has(key):
        return [float(x) for x in model_value]
    value = table.data[key]
    if isinstance(value, dict):
        sub = _Table(table.key(key), value, table.nv)
        scale = sub.vector("scale", None, low=0.0)
        sub.finish()
        return [float(x) * f for x, f in zip(model_value, scale, strict=True)]
    return table.vector(key, None, low=0.0)


def _resolve_plant(table: _Table, robot: RobotModel) -> tuple[dict[str, Any], RobotModel]:
    scale = table.vector("mass_scale", 1.0, low=0.0, low_open=True)
    file_effects = robot.file_joint_effects
    effects = {key: _joint_effect(table, key, file_effects[key]) for key in JOINT_EFFECTS}
    v_s = table.number("friction_velocity", robot.friction_velocity, low=0.0, low_open=True)
    table.finish()
    plant = robot.perturbed(scale) if any(f != 1.0 for f in scale) else robot.copy()
    plant = plant.with_joint_effects(**effects, friction_velocity=v_s)
    return {"mass_scale": scale, **effects, "friction_velocity": v_s}, plant


def _kind_table(name: str, data: object) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ConfigError(f"{name}: expected a table ([{name}]), got {_describe(data)}")
    return data


def _kind_of(name: str, table: dict[str, Any], kinds: Registry[Any], default: str) -> str:
    """The ``kind`` key of a table: one of ``kinds``."""
    kind = table.get("kind", default)
    if not isinstance(kind, str):
        raise ConfigError(f"{name}.kind: expected a string, got {_describe(kind)}")
    if kind not in kinds:
        raise ConfigError(f"{name}.kind: '{kind}' unknown; accepted: {', '.join(kinds)}")
    return kind


def _validated(model: type[ParamsT], name: str, data: object, nv: int) -> ParamsT:
    """``model`` validated from ``data``; its problems as one ConfigError, keys prefixed with ``name``."""
    try:
        return model.model_validate(data, context={"nv": nv})
    except ValidationError as exc:
        raise ConfigError(joined(problems(exc, model, name))) from None


def _resolve_trajectory(
    data: object, robot: RobotModel, sim: _Simulation
) -> tuple[dict[str, Any], Reference]:
    table = _kind_table("trajectory", data)
    kind = _kind_of("trajectory", table, REFERENCES, "paper" if _is_paper_arm(robot) else "sine")
    rest = {k: v for k, v in table.items() if k != "kind"}
    params = _validated(REFERENCES[kind], "trajectory", rest, robot.nv)
    ctx = ReferenceContext(
        nv=robot.nv,
        robot=robot,
        q0=sim.initial_q,
        v0=sim.initial_v,
        rate=sim.rate,
        duration=sim.duration,
        home=robot.home(),
    )
    try:
        resolved = params.resolved(ctx)
        reference = blend_in(
            resolved.build(ctx), sim.initial_q, sim.initial_v, float(resolved.blend or 0.0)
        )
    except ParameterError as exc:
        raise _wrap("trajectory", exc) from None
    except MissingDependencyError as exc:
        raise ConfigError(f"trajectory.kind: '{kind}': {exc}") from None
    t = np.arange(int(round(sim.duration * sim.rate)) + 1) / sim.rate
    many = getattr(reference, "sample_many", None)  # the same numbers, in one call
    if many is not None:
        q_ref = np.asarray(many(t)[0])
    else:
        q_ref = np.array([reference.sample(float(tk))[0].copy() for tk in t])
    _check_limits("trajectory", q_ref, robot, t)
    return {"kind": kind, **resolved.to_dict()}, reference


def _resolve_disturbance(data: object, robot: RobotModel) -> tuple[dict[str, Any], Disturbance]:
    table = _kind_table("disturbance", data)
    kind = _kind_of("disturbance", table, DISTURBANCES, "paper" if _is_paper_arm(robot) else "none")
    rest = {k: v for k, v in table.items() if k != "kind"}
    params = _validated(DISTURBANCES[kind], "disturbance", rest, robot.nv)
    try:
        disturbance = params.build(robot.nv)
    except ParameterError as exc:
        raise _wrap("disturbance", exc) from None
    # The disturbance's own record fills in the defaults it applied.
    return dict(disturbance.describe()), disturbance


def _resolve_controller(
    data: object, robot: RobotModel, dt: float, tau_max: str | list[float] | None
) -> tuple[dict[str, Any], Controller]:
    table = _kind_table("controller", data)
    kind = _kind_of("controller", table, CONTROLLERS, "bf-sta")
    rest = {k: v for k, v in table.items() if k not in ("kind", "preset", "model_friction")}
    preset = table.get("preset", "paper")
    if not isinstance(preset, str):
        raise ConfigError(f"controller.preset: expected a string, got {_describe(preset)}")
    if preset not in PRESETS:
        raise ConfigError(f"controller.preset: '{preset}' unknown; accepted: {', '.join(PRESETS)}")
    model_friction = table.get("model_friction", False)
    if not isinstance(model_friction, bool):
        raise ConfigError(
            f"controller.model_friction: expected true or false, got {_describe(model_friction)}"
        )
    # The controller knows the model file's joint effects only when asked.
    if model_friction:
        robot = robot.with_file_joint_effects()
    entry = CONTROLLERS[kind]
    keys = _validated(entry, "controller", rest, robot.nv)
    try:
        params = controller_params(kind, robot.nv, preset=preset, **keys.to_dict())
        controller = build_controller(robot, dt, params, tau_max)
    except ParameterError as exc:
        raise _wrap("controller", exc) from None
    flat = entry.flat(params)
    head = {"kind": kind, "discretization": flat.pop("discretization", None), "preset": preset}
    resolved = {**{k: v for k, v in head.items() if v is not None}, **flat}
    return {**resolved, "model_friction": model_friction}, controller


def _resolve_all(
    data: Mapping[str, Any], base_dir: str | Path | None = None
) -> tuple[dict[str, dict[str, Any]], _Built]:
    """Validate a parsed configuration and build every part of the run.

    Args:
        data: The parsed TOML (tables of plain values).
        base_dir: Folder that relative paths resolve from; default the
            current folder.

    Returns:
        The fully resolved configuration and the built parts.

    Raises:
        ConfigError: The first invalid key, named.
    """
    base = Path.cwd() if base_dir is None else Path(base_dir)
    if not isinstance(data, Mapping):
        raise ConfigError(f"configuration: expected tables, got {_describe(data)}")
    unknown = [k for k in data if k not in SECTIONS]
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown table; valid tables: {', '.join(SECTIONS)}")
    robot_cfg, robot = _resolve_robot(_Table("robot", data.get("robot", {})), base)
    nv = robot.nv
    sim = _resolve_simulation(_Table("simulation", data.get("simulation", {}), nv), robot)
    plant_cfg, plant = _resolve_plant(_Table("plant", data.get("plant", {}), nv), robot)
    traj_cfg, reference = _resolve_trajectory(data.get("trajectory", {}), robot, sim)
    dist_cfg, disturbance = _resolve_disturbance(data.get("disturbance", {}), robot)
    ctrl_cfg, controller = _resolve_controller(
        data.get("controller", {}),
        robot,
        1.0 / sim.rate,
        None if sim.torque_limit == "none" else sim.torque_limit,
    )
    faults_cfg, faults = _resolve_faults(data.get("faults", {}), nv)
    config = {
        "robot": robot_cfg,
        "plant": plant_cfg,
        "trajectory": traj_cfg,
        "controller": ctrl_cfg,
        "disturbance": dist_cfg,
        "simulation": sim.to_dict(),
        "faults": faults_cfg,
    }
    # The controller's model: the loaded (rigid) robot, with the file's joint
    # effects when [controller] model_friction asks for them.
    built = _Built(controller.robot, plant, reference, controller, disturbance, sim, faults)
    return config, built


@dataclass
class _Built:
    robot: RobotModel
    plant: RobotModel
    reference: Reference
    controller: Controller
    disturbance: Disturbance
    simulation: _Simulation
    faults: list[FaultParams]


class Experiment:
    """One run, fully described by a configuration, and everything built from it.

    Build it with :meth:`from_toml` or :meth:`from_dict`; :meth:`run` simulates
    it, :func:`run_experiment` also writes the outputs.

    Attributes:
        config: The fully resolved configuration (plain data, TOML-ready).
        robot: The controller's model (M0, C0, G0; the model file's joint
            effects only with ``[controller] model_friction = true``).
        plant: The simulated robot (the model file's robot with the
            ``[plant]`` mass scale and joint effects applied).
        reference: The trajectory.
        controller: The controller, built for ``robot`` at the control rate.
        disturbance: The external torque.
        path: The configuration file, when loaded from one.
    """

    def __init__(self, config: dict[str, dict[str, Any]], built: _Built, path: Path | None) -> None:
        self.config = config
        self.robot = built.robot
        self.plant = built.plant
        self.reference = built.reference
        self.controller = built.controller
        self.disturbance = built.disturbance
        self._sim = built.simulation
        self._faults = built.faults
        self.path = path

    @classmethod
    def from_toml(cls, path: str | Path) -> Experiment:
        """Load and validate a configuration file; relative paths resolve from its folder.

        Raises:
            ConfigError: Missing file, invalid TOML or an invalid key (named).
        """
        path = Path(path).resolve()
        config, built = _resolve_all(read_toml(path), path.parent)
        return cls(config, built, path)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path | None = None) -> Experiment:
        """Validate a configuration given as tables of plain values (as TOML parses).

        Args:
            data: E.g. ``{"robot": {"example": "ur5"}, "trajectory": {"kind": "sine"}}``.
            base_dir: Folder that relative paths resolve from; default the
                current folder.

        Raises:
            ConfigError: An invalid key (named).
        """
        config, built = _resolve_all(data, base_dir)
        return cls(config, built, None)

    @property
    def duration(self) -> float:
        """Simulated time [s]."""
        return self._sim.duration

    @property
    def rate(self) -> float:
        """Control rate [Hz]."""
        return self._sim.rate

    def with_changes(self, changes: Mapping[str, Mapping[str, Any]]) -> Experiment:
        """A new experiment: this resolved configuration with some tables replaced.

        Args:
            changes: Table name to its new content (the whole table), e.g.
                ``{"controller": {"kind": "ct-pd"}}``.
        """
        data = {**self.config, **{k: dict(v) for k, v in changes.items()}}
        config, built = _resolve_all(data, self.path.parent if self.path else None)
        return Experiment(config, built, self.path)

    def run(self, progress: bool | None = None) -> Result:
        """Simulate the run; the result's ``meta["config"]`` holds :attr:`config`.

        Args:
            progress: As :func:`~stsmc_pin.simulate.simulate`.
        """
        sim = self._sim
        result = simulate(
            self.faulty_controller(),
            self.reference,
            duration=sim.duration,
            plant=self.plant,
            disturbance=self.disturbance,
            substeps=sim.substeps,
            plant_tolerance=sim.plant_tolerance,
            q0=sim.initial_q,
            v0=sim.initial_v,
            torque_limit=None if sim.torque_limit == "none" else sim.torque_limit,
            v_max=sim.v_max,
            progress=progress,
        )
        result.meta["config"] = self.config
        return result

    def faulty_controller(self) -> Controller:
        """:attr:`controller` wrapped in the faults of ``[faults]`` (itself if there are none).

        The noise acts on the measurement, the delay on the torque:
        ``ComputationDelay(MeasurementNoise(controller))``.
        """
        return with_faults(self.controller, self._faults)

    def to_toml(self) -> str:
        """The resolved configuration as TOML text, loadable with :meth:`from_toml`."""
        origin = f"Resolved from {self.path}" if self.path else "Resolved configuration"
        return to_toml(
            self.config, header=f"stsmc-pin experiment. {origin}; every default filled in."
        )


@dataclass
class RunOutputs:
    """What :func:`run_experiment` produced.

    Attributes:
        result: The simulated run.
        metrics: Its metrics (:func:`~stsmc_pin.metrics.compute_metrics`).
        files: Output name (``"run"``, ``"metrics"``, ``"config"``,
            ``"replay"``, one per figure) to the file written.
    """

    result: Result
    metrics: dict[str, Any]
    files: dict[str, Path]


def output_bytes(experiment: Experiment, figures: bool = True, replay: bool = True) -> int:
    """Estimate of the bytes :func:`run_experiment` writes, checked against the free space [bytes].

    ``run.npz`` holds 9 float arrays of (N, nv) or (N,); the page about 1 MB
    of viewer code and 150 bytes per visual geometry per frame at 30 fps
    (geometries estimated as nv + 4); each figure is taken as 300 kB.
    """
    n = int(round(experiment.duration * experiment.rate)) + 1
    nv = experiment.robot.nv
    total = n * (len(JOINT_ARRAYS) * nv + 1) * 8
    if replay:
        total += 2**20 + (int(experiment.duration * 30) + 1) * (nv + 4) * 150
    if figures:
        total += 6 * 300_000
    return total


def write_experiment(
    experiment: Experiment,
    out_dir: str | Path,
    *,
    figures: bool = True,
    replay: bool = True,
    progress: bool | None = None,
) -> RunOutputs:
    """Simulate an experiment and write its files into ``out_dir`` as they come.

    The building block of :func:`run_experiment`, for a command that writes
    more files into the same folder (``stsmc-pin demo``); give it the
    temporary folder of an :func:`~stsmc_pin.outputs.output_folder`.
    Arguments as :func:`run_experiment`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if replay:  # a mesh the page cannot embed stops the run before it simulates
        _check_replay_geometry(experiment)
    result = experiment.run(progress=progress)
    files: dict[str, Path] = {}
    files["config"] = write_text_atomic(out / "config.toml", experiment.to_toml())
    files["run"] = result.save(out / "run.npz")
    metrics = compute_metrics(result)
    files["metrics"] = write_metrics(metrics, out / "metrics.json")
    # Imported here: matplotlib and meshcat cost time that loading a config need not pay.
    if figures:
        from stsmc_pin.figures import write_figures

        for path in write_figures(result, out):
            files[path.stem] = path
    if replay:
        from stsmc_pin.replay import export_html

        files["replay"] = export_html(result, out / "replay.html")
    return RunOutputs(result, metrics, files)


def _check_replay_geometry(experiment: Experiment) -> None:
    """Build the replay's geometry now; a refusal names the ``[robot]`` key."""
    keys = [k for k in ("urdf", "mjcf", "example") if k in experiment.config.get("robot", {})]
    try:
        experiment.robot.visual_model()
    except RobotModelError as exc:
        raise ConfigError(f"robot.{keys[0] if keys else 'urdf'}: {exc}") from None


def run_experiment(
    experiment: Experiment,
    out_dir: str | Path,
    *,
    figures: bool = True,
    replay: bool = True,
    progress: bool | None = None,
) -> RunOutputs:
    """Simulate an experiment and write its outputs into ``out_dir``, swapped in whole.

    Writes ``run.npz`` (:class:`~stsmc_pin.result.Result`), ``metrics.json``,
    ``config.toml`` (the resolved configuration: ``stsmc-pin run
    out_dir/config.toml`` repeats the run), the paper's six figures (PNG) and
    ``replay.html`` (a self-contained 3-D replay). They are written into a
    temporary folder beside ``out_dir`` that replaces it once all are
    written (:func:`~stsmc_pin.outputs.output_folder`): the folder holds one
    run, the previous one until the new one is complete. The outputs are
    written even when the run diverged or was interrupted (Ctrl-C, SIGTERM:
    the partial run), so it can be inspected.

    Args:
        experiment: The run.
        out_dir: Output folder, created if needed.
        figures: Write the figures.
        replay: Write the replay page.
        progress: As :func:`~stsmc_pin.simulate.simulate`.

    Raises:
        OutputError: Before simulating: another command writes ``out_dir``,
            it holds files stsmc-pin did not write, its parent is not
            writable, or the free space is below :func:`output_bytes`.
        OSError: A write failed (the message names the final file); the
            previous content of ``out_dir`` is kept.
    """
    need = output_bytes(experiment, figures, replay)
    with output_folder(out_dir, need_bytes=need, command="run") as folder:
        outputs = write_experiment(
            experiment, folder.path, figures=figures, replay=replay, progress=progress
        )
    files = {name: folder.final(path) for name, path in outputs.files.items()}
    return RunOutputs(outputs.result, outputs.metrics, files)


# ------------------------------------------------------- the paper's case

#: Divergence bound of the paper case: the 2-link arm's URDF velocity limit [rad/s],
#: about 16 times the reference's peak speed; beyond it a run means nothing
#: for the arm and is reported as diverged.
PAPER_CASE_V_MAX = 50.0


def paper_case_config(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
) -> dict[str, dict[str, Any]]:
    """The configuration tables of the paper's 2-link case (the paper's section IV, with the initial state it leaves open).

    The default arm, ``q_ref = [sin(pi t), cos(pi t)]``, the paper's disturbance,
    ``q(0) = [0, 0]``, ``v(0) = 0``, the ``"paper"`` preset, the plant
    integrated to the configuration's default ``plant_tolerance`` whatever
    the control rate (so rates are compared on the same plant) and
    :data:`PAPER_CASE_V_MAX` as divergence bound.

    Args:
        kind: Controller kind (``"bf-sta"``, ``"fixed-sta"``, ``"ct-pd"``).
        rate: Control rate [Hz].
        discretization: STA discretization; None: the controller's default
            (leave None for ``"ct-pd"``).
        duration: Simulated time [s].
        mass_scale: Plant masses relative to the controller's model.
    """
    controller: dict[str, Any] = {"kind": kind, "preset": "paper"}
    if discretization is not None:
        controller["discretization"] = discretization
    return {
        "plant": {"mass_scale": mass_scale},
        "trajectory": {"kind": "paper"},
        "controller": controller,
        "disturbance": {"kind": "paper"},
        "simulation": {
            "duration": duration,
            "rate": rate,
            "initial_q": [0.0, 0.0],
            "initial_v": [0.0, 0.0],
            "v_max": PAPER_CASE_V_MAX,
        },
    }


def is_paper_case(experiment: Experiment) -> bool:
    """Whether ``experiment`` is the paper's case: its 2-link arm on its reference.

    Only there do the paper's claims (q1 within 0.12 s, q2 within 0.21 s) mean
    something; tables of other arms leave them out.
    """
    return _is_paper_arm(experiment.robot) and experiment.config["trajectory"]["kind"] == "paper"


def run_paper_case(
    kind: str = "bf-sta",
    rate: float = 1000.0,
    discretization: str | None = None,
    duration: float = 5.0,
    mass_scale: float = 1.0,
    progress: bool | None = None,
) -> Result:
    """Simulate the paper's case with one controller; arguments as :func:`paper_case_config`.

    Raises:
        ConfigError: An invalid argument (named by its configuration key).
    """
    config = paper_case_config(kind, rate, discretization, duration, mass_scale)
    return Experiment.from_dict(config).run(progress=progress)
