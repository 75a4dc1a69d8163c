"""The experiment runner: a validated configuration built into a run, simulated, written.

:meth:`Experiment.from_toml` validates a configuration against the schema
(:mod:`stsmc_pin.config.schema`: every problem of every table reported at
once, up to 10, each a line naming its key), then builds the robot, plant,
reference, controller, disturbance and faults, checking what needs the
robot (joint limits, frames, files). :meth:`Experiment.to_toml` writes the
fully resolved configuration (every default filled in, every per-joint
value spelled out, paths absolute), which loads back to the same run.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stsmc_pin.config.schema import (
    DEFAULT_PLANT_TOLERANCE,
    ControllerCommon,
    PlantTable,
    RobotTable,
    SimulationTable,
    check_sections,
    current_tables,
    kind_of,
    read_toml,
    to_toml,
    validated,
    without,
)
from stsmc_pin.control import CONTROLLERS, Controller, build_controller, controller_params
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
from stsmc_pin.fields import MAX_PROBLEMS, Params, describe, expand
from stsmc_pin.metrics import compute_metrics, write_metrics
from stsmc_pin.outputs import output_folder
from stsmc_pin.reference import REFERENCES, Reference, ReferenceContext, blend_in
from stsmc_pin.result import JOINT_ARRAYS, Result, write_text_atomic
from stsmc_pin.robot import STANDARD_GRAVITY, RobotModel, RobotSource
from stsmc_pin.simulate import default_v_max, simulate
from stsmc_pin.two_link import PAPER_GRAVITY

#: Slack allowed on joint limits when checking a reference [rad or m].
LIMIT_TOLERANCE = 1e-9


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


def _resolve_path(base_dir: Path, text: str) -> Path:
    path = Path(text).expanduser()
    return path if path.is_absolute() else (base_dir / path).resolve()


def is_paper_arm(robot: RobotModel) -> bool:
    """Whether ``robot`` is the packaged 2-link arm of the paper."""
    return robot.source.kind == "default"


def _robot_source(table: RobotTable, base_dir: Path) -> tuple[RobotSource, str]:
    """Where the ``[robot]`` table loads its arm from, and the key that names it."""
    locked = tuple(table.locked_joints)
    dirs = [str(_resolve_path(base_dir, d)) for d in table.package_dirs]
    for i, d in enumerate(dirs):
        if not Path(d).is_dir():
            raise ConfigError(f"robot.package_dirs[{i}]: no such folder {d}")
    if dirs and table.urdf is None and (table.mjcf is not None or table.example is not None):
        raise ConfigError("robot.package_dirs: only used with robot.urdf")
    gravity = STANDARD_GRAVITY if table.gravity is None else table.gravity
    if table.urdf is not None or table.mjcf is not None:
        key = "urdf" if table.urdf is not None else "mjcf"
        path = _resolve_path(base_dir, str(getattr(table, key)))
        args = tuple(sorted(table.xacro_args.items()))
        return RobotSource(key, str(path), locked, tuple(dirs), gravity, args), f"robot.{key}"
    if table.example is not None:
        return RobotSource("example", table.example, locked, (), gravity), "robot.example"
    if locked or dirs:
        key = "locked_joints" if locked else "package_dirs"
        raise ConfigError(f"robot.{key}: the default 2-link arm takes none (give robot.urdf)")
    gravity = PAPER_GRAVITY if table.gravity is None else table.gravity
    return RobotSource("default", gravity=gravity), "robot"


def _load_robot(source: RobotSource, where: str) -> RobotModel:
    """The arm of ``source``; a refusal names the ``[robot]`` key."""
    try:
        return RobotModel.from_source(source)
    except ModelProblemsError as exc:
        raise ConfigProblemsError(f"{where}: {exc.where}", exc.problems, exc.more) from None
    except RobotModelError as exc:
        # One line: a message quoting a parser's output may span several.
        text = " ".join(str(exc).split())
        raise ConfigError(
            f"robot.{text}" if text.startswith("locked_joints") else f"{where}: {text}"
        ) from None


def _resolve_robot(table: RobotTable, base_dir: Path) -> tuple[dict[str, Any], RobotModel]:
    source, where = _robot_source(table, base_dir)
    robot = _load_robot(source, where)
    resolved: dict[str, Any] = {}
    if source.kind in ("urdf", "mjcf", "example"):
        resolved[source.kind] = source.name
    resolved["locked_joints"] = list(table.locked_joints)
    if source.package_dirs:
        resolved["package_dirs"] = list(source.package_dirs)
    if table.xacro_args:
        resolved["xacro_args"] = dict(table.xacro_args)
    resolved["gravity"] = source.gravity
    return resolved, robot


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


def _resolve_simulation(table: SimulationTable, robot: RobotModel) -> _Simulation:
    nv = robot.nv
    q0 = expand(robot.home().tolist() if table.initial_q is None else table.initial_q, nv)
    _check_limits("simulation.initial_q", np.array(q0), robot)
    limit = table.torque_limit
    limit = limit if isinstance(limit, str) else expand(limit, nv)
    try:
        torque_limits(None if limit == "none" else limit, robot, "simulation.torque_limit")
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    tolerance = table.plant_tolerance
    if table.substeps is None and tolerance is None:
        tolerance = DEFAULT_PLANT_TOLERANCE
    return _Simulation(
        table.duration,
        table.rate,
        table.substeps,
        tolerance,
        q0,
        expand(table.initial_v, nv),
        limit,
        default_v_max(robot) if table.v_max is None else table.v_max,
    )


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


def _resolve_plant(table: PlantTable, robot: RobotModel) -> tuple[dict[str, Any], RobotModel]:
    nv = robot.nv
    scale = expand(table.mass_scale, nv)
    effects: dict[str, list[float]] = {}
    for key, file_value in robot.file_joint_effects.items():
        value = getattr(table, key)
        if value is None:
            effects[key] = [float(x) for x in file_value]
        elif isinstance(value, float | list):
            effects[key] = expand(value, nv)
        else:  # { scale = x } on the model file's values
            factors = expand(value.scale, nv)
            effects[key] = [float(x) * f for x, f in zip(file_value, factors, strict=True)]
    v_s = robot.friction_velocity if table.friction_velocity is None else table.friction_velocity
    plant = robot.perturbed(scale) if any(f != 1.0 for f in scale) else robot.copy()
    plant = plant.with_joint_effects(**effects, friction_velocity=v_s)
    return {"mass_scale": scale, **effects, "friction_velocity": v_s}, plant


@dataclass(frozen=True)
class _Tables:
    """The validated tables of a configuration (the robot's aside)."""

    simulation: SimulationTable
    plant: PlantTable
    reference: Params
    controller: Params
    common: ControllerCommon
    disturbance: Params
    faults: list[FaultParams]


def _faults_tables(table: Mapping[str, Any], nv: int) -> list[FaultParams]:
    owner = {key: kind for kind, record in FAULTS.items() for key in record.key_names()}
    unknown = [k for k in table if k not in owner]
    if unknown:
        raise ConfigError(f"faults.{unknown[0]}: unknown key; valid keys here: {', '.join(owner)}")
    out: list[FaultParams] = []
    for kind, record in FAULTS.items():
        mine = {k: v for k, v in table.items() if owner[k] == kind}
        out.append(validated(record, "faults", mine, nv))
    return out


def _validate_tables(data: Mapping[str, Any], robot: RobotModel) -> _Tables:
    """Every table but ``[robot]`` against the schema; all their problems at once.

    Raises:
        ConfigError: Up to :data:`~stsmc_pin.fields.MAX_PROBLEMS` problems, one line each.
    """
    nv = robot.nv
    paper = is_paper_arm(robot)
    found: list[str] = []
    out: dict[str, Any] = {}

    def attempt(name: str, check: Any) -> None:
        try:
            out[name] = check()
        except ConfigError as exc:
            found.extend(exc.problems)

    def kind_table(name: str, registry: Any, default: str, common: tuple[str, ...] = ()) -> Any:
        table = data.get(name, {})
        kind = kind_of(name, table, registry, default)
        return validated(registry[kind], name, without(table, "kind", *common), nv)

    attempt(
        "simulation",
        lambda: validated(SimulationTable, "simulation", data.get("simulation", {}), nv),
    )
    attempt("plant", lambda: validated(PlantTable, "plant", data.get("plant", {}), nv))
    attempt("reference", lambda: kind_table("reference", REFERENCES, "paper" if paper else "sine"))
    common_keys = tuple(ControllerCommon.model_fields)
    attempt(
        "common", lambda: validated(ControllerCommon, "controller", data.get("controller", {}), nv)
    )
    attempt("controller", lambda: kind_table("controller", CONTROLLERS, "bf-sta", common_keys))
    attempt(
        "disturbance", lambda: kind_table("disturbance", DISTURBANCES, "paper" if paper else "none")
    )
    attempt("faults", lambda: _faults_tables(_table(data, "faults"), nv))
    if found:
        raise ConfigError(found[:MAX_PROBLEMS])
    return _Tables(**out)


def _table(data: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{name}: expected a table ([{name}]), got {describe(table)}")
    return table


def _build_reference(
    kind: str, params: Any, robot: RobotModel, sim: _Simulation
) -> tuple[dict[str, Any], Reference]:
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
        raise _wrap("reference", exc) from None
    except MissingDependencyError as exc:
        raise ConfigError(f"reference.kind: '{kind}': {exc}") from None
    t = np.arange(int(round(sim.duration * sim.rate)) + 1) / sim.rate
    many = getattr(reference, "sample_many", None)  # the same numbers, in one call
    if many is not None:
        q_ref = np.asarray(many(t)[0])
    else:
        q_ref = np.array([reference.sample(float(tk))[0].copy() for tk in t])
    _check_limits("reference", q_ref, robot, t)
    return {"kind": kind, **resolved.to_dict()}, reference


def _build_disturbance(params: Any, robot: RobotModel) -> tuple[dict[str, Any], Disturbance]:
    try:
        disturbance = params.build(robot.nv)
    except ParameterError as exc:
        raise _wrap("disturbance", exc) from None
    # The disturbance's own record fills in the defaults it applied.
    return dict(disturbance.describe()), disturbance


def _build_controller(
    kind: str,
    keys: Params,
    common: ControllerCommon,
    robot: RobotModel,
    dt: float,
    tau_max: str | list[float] | None,
) -> tuple[dict[str, Any], Controller]:
    # The controller knows the model file's joint effects only when asked.
    if common.model_friction:
        robot = robot.with_file_joint_effects()
    try:
        params = controller_params(kind, robot.nv, preset=common.preset, **keys.to_dict())
        controller = build_controller(robot, dt, params, tau_max)
    except ParameterError as exc:
        raise _wrap("controller", exc) from None
    flat = CONTROLLERS[kind].flat(params)
    head = {
        "kind": kind,
        "discretization": flat.pop("discretization", None),
        "preset": common.preset,
    }
    resolved = {**{k: v for k, v in head.items() if v is not None}, **flat}
    return {**resolved, "model_friction": common.model_friction}, controller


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
        ConfigError: The invalid keys, named (all the schema finds, up to
            10; then the first a build step finds).
    """
    base = Path.cwd() if base_dir is None else Path(base_dir)
    data = check_sections(data)
    robot_cfg, robot = _resolve_robot(
        validated(RobotTable, "robot", data.get("robot", {}), None), base
    )
    nv = robot.nv
    tables = _validate_tables(data, robot)
    sim = _resolve_simulation(tables.simulation, robot)
    plant_cfg, plant = _resolve_plant(tables.plant, robot)
    ref_kind = type(tables.reference).kind
    ref_cfg, reference = _build_reference(ref_kind, tables.reference, robot, sim)
    dist_cfg, disturbance = _build_disturbance(tables.disturbance, robot)
    ctrl_cfg, controller = _build_controller(
        type(tables.controller).kind,
        tables.controller,
        tables.common,
        robot,
        1.0 / sim.rate,
        None if sim.torque_limit == "none" else sim.torque_limit,
    )
    faults = [f.resolved(nv) for f in tables.faults]
    faults_cfg = {k: v for f in faults for k, v in f.to_dict().items()}
    config = {
        "robot": robot_cfg,
        "plant": plant_cfg,
        "reference": ref_cfg,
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
        reference: The reference (``[reference]``).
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
            data: E.g. ``{"robot": {"example": "ur5"}, "reference": {"kind": "sine"}}``.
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
        changed = current_tables({k: dict(v) for k, v in changes.items()})
        data = {**self.config, **changed}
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
