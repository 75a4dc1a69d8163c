"""Robot models: load a fixed-base arm and evaluate its dynamics with Pinocchio.

The equation of motion is ``M(q) a + C(q, v) v + G(q) = tau`` with ``M`` from
CRBA, ``C`` the Christoffel Coriolis matrix, ``C v + G`` from
``nonLinearEffects``, ``G`` from ``computeGeneralizedGravity`` and forward
dynamics from ABA.

Scope: fixed-base arms whose moving joints are revolute (with limits),
continuous (unlimited angles, see :mod:`stsmc_pin.models.continuous`) or
prismatic, read from a URDF, a xacro file, an MJCF file, example-robot-data
or a Pinocchio model in memory (the readers are in :mod:`stsmc_pin.models`).
Floating bases, planar, ball or floating joints, mimic joints not locked
together with their leader, unreadable or negative inertials and moving
bodies without mass (singular ``M``) are refused with a
:class:`~stsmc_pin.errors.RobotModelError` listing every problem of the file
at once, never silently modelled wrong. Model files are parsed with
:mod:`defusedxml` and refused if they hold a DOCTYPE (entities). Meshes are
read only for a replay (:meth:`RobotModel.visual_model`).

Joint effects: a model may carry each joint's viscous damping, Coulomb
friction (smoothed) and armature (in ``model.damping``, ``model.friction``,
``model.armature``), and then :meth:`RobotModel.mass_matrix`,
:meth:`~RobotModel.nle`, :meth:`~RobotModel.rnea` and
:meth:`~RobotModel.aba` include them (see :mod:`stsmc_pin.plant`). A loaded
model is rigid (no joint effects: what a controller's model knows by
default); the values the file gives (the URDF's ``<dynamics damping
friction>``) are kept in :attr:`RobotModel.file_joint_effects`, and
:meth:`RobotModel.with_joint_effects` makes a copy that carries effects (a
plant, or a controller's model that knows them).

Locking joints (``pin.buildReducedModel``) merges each locked or fixed child
into the body of the moving joint that carries it: joint ``i`` of the model
carries one rigid body, the unit :meth:`RobotModel.perturbed` scales.
"""

from __future__ import annotations

import copy
import importlib.resources
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from stsmc_pin.errors import ModelChangedError, ParameterError, RobotModelError
from stsmc_pin.fields import joint_array
from stsmc_pin.models.continuous import angle_model, is_unbounded
from stsmc_pin.models.problems import Problems, warn_once
from stsmc_pin.models.urdf import UrdfInfo, default_package_dirs, read_urdf
from stsmc_pin.models.xacro import expand_xacro, is_xacro
from stsmc_pin.plant import DEFAULT_FRICTION_VELOCITY, JOINT_EFFECTS, joint_loss
from stsmc_pin.two_link import PAPER_GRAVITY

#: Gravity used for every URDF unless told otherwise [m/s^2].
STANDARD_GRAVITY = 9.81


def default_urdf_path() -> Path:
    """Path of the packaged 2-link URDF (works from a wheel or a source tree)."""
    resource = importlib.resources.files("stsmc_pin").joinpath("urdf/two_link.urdf")
    return Path(str(resource))


@dataclass(frozen=True)
class RobotSource:
    """Where a robot model came from, enough to rebuild it (e.g. for a replay).

    Attributes:
        kind: ``"default"`` (the packaged 2-link arm), ``"urdf"``,
            ``"xacro"``, ``"mjcf"``, ``"example"``, or ``"pinocchio"`` (a
            model given in memory: not rebuildable).
        name: Model file path, example-robot-data name, or the Pinocchio
            model's name.
        locked_joints: Names of the joints locked out of the model.
        package_dirs: Extra folders searched for ``package://`` meshes and
            ``$(find PKG)``.
        gravity: Magnitude of gravity along ``-z`` [m/s^2].
        xacro_args: The xacro arguments, ``(name, value)`` pairs.
        files: Each model file the model was built from (a xacro's includes
            too) and its SHA-256, ``(path, hex)`` pairs; a replay refuses a
            file that changed since.
    """

    kind: str = "default"
    name: str = ""
    locked_joints: tuple[str, ...] = ()
    package_dirs: tuple[str, ...] = ()
    gravity: float = PAPER_GRAVITY
    xacro_args: tuple[tuple[str, str], ...] = ()
    files: tuple[tuple[str, str], ...] = ()

    def to_dict(self) -> dict[str, object]:
        """Plain-data form, for configs and result files."""
        out: dict[str, object] = {
            "kind": self.kind,
            "name": self.name,
            "locked_joints": list(self.locked_joints),
            "package_dirs": list(self.package_dirs),
            "gravity": self.gravity,
        }
        if self.xacro_args:
            out["xacro_args"] = dict(self.xacro_args)
        if self.files:
            out["files"] = dict(self.files)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> RobotSource:
        """Inverse of :meth:`to_dict`."""
        locked = data.get("locked_joints", ())
        dirs = data.get("package_dirs", ())
        args = data.get("xacro_args", {})
        files = data.get("files", {})
        return cls(
            kind=str(data.get("kind", "default")),
            name=str(data.get("name", "")),
            locked_joints=tuple(str(j) for j in locked),  # type: ignore[attr-defined]
            package_dirs=tuple(str(d) for d in dirs),  # type: ignore[attr-defined]
            gravity=float(data.get("gravity", PAPER_GRAVITY)),  # type: ignore[arg-type]
            xacro_args=tuple((str(k), str(v)) for k, v in dict(args).items()),  # type: ignore[call-overload]
            files=tuple((str(k), str(v)) for k, v in dict(files).items()),  # type: ignore[call-overload]
        )

    def without_files(self) -> RobotSource:
        """The same source without the file hashes (what to compare two loads by)."""
        return replace(self, files=())


@dataclass
class _Loaded:
    """A model read from its file, before the checks and locks common to every format."""

    full: pin.Model
    where: str
    mimic: dict[str, str] = field(default_factory=dict)
    mimic_affine: dict[str, tuple[float, float]] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    urdf: UrdfInfo | None = None


def _urdf_loaded(info: UrdfInfo) -> _Loaded:
    where = f"{'xacro' if is_xacro(info.path) else 'URDF'} {info.path}"
    try:
        full = pin.buildModelFromXML(info.xml)
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(f"{where}: Pinocchio could not build a model ({exc})") from None
    for name, keys in info.no_limit.items():
        iv = full.joints[full.getJointId(name)].idx_v
        for key in keys:  # no limit given: none (the text held a placeholder)
            getattr(full, f"{key}Limit")[iv] = math.inf
    return _Loaded(full, where, info.mimic, info.mimic_affine, info.files, info.warnings, urdf=info)


def _joint_names(locked_joints: Sequence[str]) -> tuple[str, ...]:
    """``locked_joints`` as a tuple; a bare string would otherwise split into letters."""
    if isinstance(locked_joints, str):
        raise ParameterError(
            f"locked_joints: expected a list of joint names, got the string {locked_joints!r}"
        )
    return tuple(str(j) for j in locked_joints)


def _check_joint_types(loaded: _Loaded) -> None:
    """Refuse joints a fixed-base arm does not have (every one named at once)."""
    problems = Problems(loaded.where)
    full = loaded.full
    for i in range(1, full.njoints):
        joint = full.joints[i]
        if joint.nv != 1 or (joint.nq != 1 and not is_unbounded(joint)):
            problems.add(
                f"joint '{full.names[i]}' is a {joint.shortname()} (nq = {joint.nq}, "
                f"nv = {joint.nv}); a fixed-base arm has revolute, continuous or prismatic joints"
            )
    problems.raise_if_any()


def _checked_locks(loaded: _Loaded, full: pin.Model, source: RobotSource) -> RobotSource:
    """``source`` with its locked joints checked against the model and its mimic pairs.

    Raises:
        RobotModelError: A locked joint not in the model (named by its key).
        ModelProblemsError: A mimic joint not locked with the joint it follows
            (with the ``locked_joints`` that would lock them).
    """
    names = list(full.names)
    # Pinocchio refuses a joint listed twice; the set of locked joints is what matters.
    source = replace(
        source,
        locked_joints=tuple(dict.fromkeys(source.locked_joints)),
        files=tuple(sorted(loaded.files.items())),
    )
    unknown = [j for j in source.locked_joints if j not in names[1:]]
    if unknown:  # the config's problem, not the file's: named by its key
        raise RobotModelError(
            f"locked_joints: {unknown} not in the model; joints: {', '.join(names[1:])}"
        )
    # A mimic pair is modelled only when both joints are locked: locking one
    # alone would let the other move without its follower (a wrong model).
    locked = set(source.locked_joints)
    unlocked_mimic = {
        j: leader
        for j, leader in loaded.mimic.items()
        if j in names and not (j in locked and leader in locked)
    }
    if unlocked_mimic:
        problems = Problems(loaded.where)
        line, suggested = _locked_joints_line(source.locked_joints, loaded.mimic, unlocked_mimic)
        pairs = ", ".join(f"'{j}' follows '{leader}'" for j, leader in unlocked_mimic.items())
        problems.add(
            f"mimic joints ({pairs}) move with the joint they follow, which the controller "
            f"does not model; lock them with it (a gripper), in [robot]: {line}"
        )
        problems.raise_if_any(suggested)
    return source


def _reduced_rigid(
    loaded: _Loaded, full: pin.Model, source: RobotSource
) -> tuple[pin.Model, dict[str, np.ndarray]]:
    """The model with its joints locked, its gravity set and no joint effects, and the file's effects."""
    if not np.isfinite(source.gravity):
        raise ParameterError(f"gravity: expected a finite number [m/s^2], got {source.gravity}")
    model = full
    if source.locked_joints:
        model = pin.buildReducedModel(
            full, *_lock_arguments(full, source.locked_joints, loaded.mimic, loaded.mimic_affine)
        )
    if model.nv == 0:
        raise RobotModelError(f"{loaded.where}: the model has no moving joint")
    model.gravity.linear = np.array([0.0, 0.0, -source.gravity])
    file_effects = _read_only_effects(model)
    for name in JOINT_EFFECTS:  # loaded rigid: the effects are the plant's to choose
        setattr(model, name, np.zeros(model.nv))
    return model, file_effects


def _check_mass_matrix(robot: RobotModel, where: str) -> None:
    """Refuse a model whose mass matrix is singular at home (ABA would return NaN)."""
    try:
        np.linalg.cholesky(robot.mass_matrix(robot.home()))
    except np.linalg.LinAlgError:
        raise RobotModelError(
            f"{where}: the mass matrix is not positive definite at the home "
            "configuration; every moving body needs mass or inertia about its joint"
        ) from None


class RobotModel:
    """A fixed-base arm and its dynamics, evaluated with Pinocchio.

    Build one with :meth:`from_urdf`, :meth:`from_example` or :meth:`default`.
    The dynamics methods return arrays owned by the model's ``data`` buffer
    where Pinocchio allows it: copy a result you want to keep past the next
    call of the same method.

    Attributes:
        model: The Pinocchio model (locked joints removed).
        data: Its data buffer, reused by every call.
        source: How to rebuild this model (see :class:`RobotSource`).
        mass_scale: Per-joint-body mass/inertia factors relative to the URDF
            (ones for a nominal model).
        friction_velocity: Velocity scale ``v_s`` of the smoothed Coulomb
            friction ``f tanh(v / v_s)`` [rad/s or m/s].
        file_joint_effects: The joint effects the model file gives, per
            joint: ``damping`` [N m s/rad], ``friction`` [N m] and
            ``armature`` [kg m^2] (read-only arrays; zeros when absent). The
            model itself carries them only after :meth:`with_joint_effects`.
    """

    def __init__(
        self, model: pin.Model, source: RobotSource, urdf_path: Path, package_dirs: list[str]
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.source = source
        self.urdf_path = urdf_path
        self.package_dirs = package_dirs
        #: Folders besides the URDF's where its meshes may lie.
        self.mesh_roots: tuple[str, ...] = ()
        #: The URDF text the model was built from (a xacro's expansion); "" for MJCF or memory.
        self.urdf_xml = ""
        #: Which joints are continuous (unlimited angles; errors wrap across +-pi).
        self.continuous = np.zeros(model.nv, dtype=bool)
        #: What the model file lacks that did not stop it (missing limits), stated once.
        self.model_warnings: tuple[str, ...] = ()
        #: Mimic joint -> the joint it follows, and -> (multiplier, offset).
        self.mimic: dict[str, str] = {}
        self.mimic_affine: dict[str, tuple[float, float]] = {}
        self.mass_scale = np.ones(model.nv)
        self.friction_velocity = DEFAULT_FRICTION_VELOCITY
        self.file_joint_effects = _read_only_effects(model)
        self._sync_effects()

    def _sync_effects(self) -> None:
        """Cache the model's damping and friction (read on every ``nle`` call)."""
        self._damping = np.array(self.model.damping, dtype=float)
        self._friction = np.array(self.model.friction, dtype=float)
        self._dissipative = bool(np.any(self._damping != 0.0) or np.any(self._friction != 0.0))
        self._loss = np.zeros(self.model.nv)

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike[str],
        package_dirs: Sequence[str] | None = None,
        locked_joints: Sequence[str] = (),
        gravity: float = STANDARD_GRAVITY,
        xacro_args: Mapping[str, str] | None = None,
    ) -> RobotModel:
        """Load a fixed-base arm from a URDF file (or a xacro file, by its ending).

        No mesh is read: the dynamics need none (the replay's
        :meth:`visual_model` reads them).

        Args:
            path: URDF file; a ``.xacro`` / ``.urdf.xacro`` file is expanded
                as by :meth:`from_xacro`.
            package_dirs: Folders searched for ``package://`` and relative
                meshes (and ``$(find PKG)`` of a xacro); default: the file's
                folder and all its parents. The file's folder is always
                searched first.
            locked_joints: Joints to lock at their neutral position (clipped
                into their limits), e.g. a gripper's fingers; a locked mimic
                joint follows its locked leader (``multiplier q + offset``).
            gravity: Magnitude of gravity along the URDF's ``-z`` [m/s^2].
            xacro_args: Arguments of a xacro file (ignored for a URDF).

        Raises:
            ModelProblemsError: Every problem of the file at once (at most
                ten listed): malformed XML, unknown links, unsupported joints,
                missing limits, unlocked mimic joints, unknown locked joints.
            RobotModelError: A missing file, or a model outside the scope
                (see the module docstring).
        """
        resolved = Path(path).resolve()
        if is_xacro(resolved):
            return cls.from_xacro(resolved, xacro_args, package_dirs, locked_joints, gravity)
        info = read_urdf(resolved, package_dirs)
        source = RobotSource(
            kind="urdf",
            name=str(info.path),
            locked_joints=_joint_names(locked_joints),
            package_dirs=tuple(package_dirs) if package_dirs is not None else (),
            gravity=gravity,
        )
        return cls._build(_urdf_loaded(info), source)

    @classmethod
    def from_xacro(
        cls,
        path: str | os.PathLike[str],
        xacro_args: Mapping[str, str] | None = None,
        package_dirs: Sequence[str] | None = None,
        locked_joints: Sequence[str] = (),
        gravity: float = STANDARD_GRAVITY,
    ) -> RobotModel:
        """Load a fixed-base arm from a xacro file, expanded in this process (no ROS).

        Args:
            path: The xacro file.
            xacro_args: Values of its ``<xacro:arg>`` arguments.
            package_dirs: Folders ``$(find PKG)`` and ``package://PKG/...``
                search (``DIR/PKG``); default: the file's folder and its parents.
            locked_joints: As :meth:`from_urdf`.
            gravity: Magnitude of gravity along ``-z`` [m/s^2].

        Raises:
            RobotModelError: As :meth:`from_urdf`, and what xacro reports (see
                :mod:`stsmc_pin.models.xacro`).
        """
        resolved = Path(path).resolve()
        args = {str(k): str(v) for k, v in (xacro_args or {}).items()}
        from stsmc_pin.models.urdf import read_model_bytes

        read_model_bytes(resolved, "xacro")
        text, files = expand_xacro(resolved, args, package_dirs)
        info = read_urdf(
            resolved, package_dirs, raw=text.encode("utf-8"), what="xacro", files=files
        )
        source = RobotSource(
            kind="xacro",
            name=str(resolved),
            locked_joints=_joint_names(locked_joints),
            package_dirs=tuple(package_dirs) if package_dirs is not None else (),
            gravity=gravity,
            xacro_args=tuple(sorted(args.items())),
        )
        return cls._build(_urdf_loaded(info), source)

    @classmethod
    def from_mjcf(
        cls,
        path: str | os.PathLike[str],
        locked_joints: Sequence[str] = (),
        gravity: float = STANDARD_GRAVITY,
    ) -> RobotModel:
        """Load a fixed-base arm from an MJCF (MuJoCo XML) file.

        Position limits come from the joints' ``range``, effort limits from
        their actuators (``forcerange``, or ``ctrlrange`` of a motor); the
        joints' damping, ``frictionloss`` and armature are kept in
        :attr:`file_joint_effects` for the plant. Joints coupled by an
        equality constraint are handled like URDF mimic joints. Needs MuJoCo
        (``pip install "stsmc_pin[mujoco]"``).

        Raises:
            RobotModelError: As :meth:`from_urdf`, and a free or ball joint.
            MissingDependencyError: MuJoCo is not installed.
        """
        from stsmc_pin.models.mjcf import read_mjcf

        info = read_mjcf(Path(path).resolve())
        loaded = _Loaded(
            info.model,
            f"MJCF {info.path}",
            mimic=info.coupled,
            files=info.files,
            warnings=info.warnings,
        )
        source = RobotSource(
            kind="mjcf",
            name=str(info.path),
            locked_joints=_joint_names(locked_joints),
            gravity=gravity,
        )
        return cls._build(loaded, source)

    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model,
        locked_joints: Sequence[str] = (),
        gravity: float | None = None,
    ) -> RobotModel:
        """Wrap a Pinocchio model a user already has (a copy; the model is not changed).

        The model's damping, friction and armature are kept in
        :attr:`file_joint_effects`. A model given in memory cannot be rebuilt
        from a run file: its runs are not replayable.

        Args:
            model: A fixed-base arm (revolute, continuous or prismatic joints).
            locked_joints: As :meth:`from_urdf`.
            gravity: Magnitude of gravity along ``-z`` [m/s^2]; None: the
                model's own ``|gravity|``.

        Raises:
            RobotModelError: As :meth:`from_urdf`.
        """
        g = float(np.linalg.norm(model.gravity.linear)) if gravity is None else float(gravity)
        loaded = _Loaded(model.copy(), f"Pinocchio model '{model.name}'")
        source = RobotSource(
            kind="pinocchio",
            name=str(model.name),
            locked_joints=_joint_names(locked_joints),
            gravity=g,
        )
        return cls._build(loaded, source)

    @classmethod
    def from_example(
        cls, name: str, locked_joints: Sequence[str] = (), gravity: float = STANDARD_GRAVITY
    ) -> RobotModel:
        """Load an arm shipped with example-robot-data (``"ur5"``, ``"panda"``, ...).

        Raises:
            RobotModelError: Unknown name (the message lists the known ones),
                or a floating-base robot.
        """
        from example_robot_data import robots_loader

        loaders = robots_loader.ROBOTS
        if name not in loaders:
            raise RobotModelError(
                f"unknown example robot '{name}'; known: {', '.join(list_example_robots())}"
                " (the fixed-base ones; `stsmc-pin robots` lists those that load)"
            )
        if _floating_example(name):
            raise RobotModelError(
                f"example robot '{name}' has a floating base; only fixed-base arms are supported"
            )
        urdf_path, package_dir = example_urdf_path(name)
        info = read_urdf(
            urdf_path.resolve(),
            [package_dir, *default_package_dirs(urdf_path)],
            mesh_roots=[package_dir],
        )
        source = RobotSource(
            kind="example", name=name, locked_joints=_joint_names(locked_joints), gravity=gravity
        )
        return cls._build(_urdf_loaded(info), source)

    @classmethod
    def default(cls) -> RobotModel:
        """The paper's 2-link arm, shipped with the package (gravity 9.8 m/s^2)."""
        info = read_urdf(default_urdf_path(), None)
        return cls._build(_urdf_loaded(info), RobotSource(kind="default", gravity=PAPER_GRAVITY))

    @classmethod
    def from_source(cls, source: RobotSource, allow_changed_model: bool = True) -> RobotModel:
        """Rebuild a model from a :class:`RobotSource` (e.g. read from a result).

        Args:
            source: How the model was built: its kind, name, locked joints,
                package folders, xacro arguments and gravity [m/s^2], and the
                files' hashes.
            allow_changed_model: False: refuse a model file whose content
                differs from the hash ``source.files`` records.

        Raises:
            ModelChangedError: ``allow_changed_model`` is False and a model
                file changed (the message names it).
            RobotModelError: Unknown or in-memory ``source.kind``, or any
                refusal of the constructors (the file is gone or broken, the
                example name is unknown, a locked joint no longer exists).
        """
        if source.kind == "default":
            robot = cls.default()
            if robot.source.without_files() != source.without_files():
                robot = cls._build(_urdf_loaded(read_urdf(default_urdf_path(), None)), source)
        elif source.kind in ("urdf", "xacro"):
            dirs = list(source.package_dirs) or None
            robot = cls.from_urdf(
                source.name, dirs, source.locked_joints, source.gravity, dict(source.xacro_args)
            )
        elif source.kind == "mjcf":
            robot = cls.from_mjcf(source.name, source.locked_joints, source.gravity)
        elif source.kind == "example":
            robot = cls.from_example(source.name, source.locked_joints, source.gravity)
        elif source.kind == "pinocchio":
            raise RobotModelError(
                f"robot: built from the Pinocchio model '{source.name}' in memory, which a run "
                "file cannot rebuild; load it from its file (urdf, xacro or mjcf) to replay"
            )
        else:
            raise RobotModelError(
                f"robot source kind '{source.kind}' unknown; accepted: default, urdf, xacro, "
                "mjcf, example"
            )
        if not allow_changed_model and source.kind != "default":
            check_unchanged(source, robot.source)
        return robot

    @classmethod
    def _build(cls, loaded: _Loaded, source: RobotSource) -> RobotModel:
        """The checks and locks common to every format, then the model and its details."""
        _check_joint_types(loaded)
        full, continuous = angle_model(loaded.full)
        source = _checked_locks(loaded, full, source)
        model, file_effects = _reduced_rigid(loaded, full, source)
        info = loaded.urdf
        robot = cls(model, source, info.path if info is not None else Path(source.name), [])
        if info is not None:
            robot.package_dirs = info.package_dirs
            robot.mesh_roots = info.roots
            robot.urdf_xml = info.xml
        robot.file_joint_effects = file_effects
        robot.mimic, robot.mimic_affine = dict(loaded.mimic), dict(loaded.mimic_affine)
        robot.continuous = np.array([j in continuous for j in robot.joint_names], dtype=bool)
        robot.model_warnings = tuple(loaded.warnings)
        _check_mass_matrix(robot, loaded.where)
        for text in loaded.warnings:
            warn_once(text)
        return robot

    # ------------------------------------------------------------ description
    @property
    def nq(self) -> int:
        """Number of position coordinates."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates (equal to ``nq`` in scope)."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in ``q`` order."""
        return list(self.model.names)[1:]

    @property
    def lower_position_limit(self) -> np.ndarray:
        """Lower joint limits [rad or m]."""
        return np.array(self.model.lowerPositionLimit)

    @property
    def upper_position_limit(self) -> np.ndarray:
        """Upper joint limits [rad or m]."""
        return np.array(self.model.upperPositionLimit)

    @property
    def velocity_limit(self) -> np.ndarray:
        """Velocity limits from the URDF [rad/s or m/s]."""
        return np.array(self.model.velocityLimit)

    @property
    def effort_limit(self) -> np.ndarray:
        """Effort limits from the URDF [N m or N]."""
        return np.array(self.model.effortLimit)

    @property
    def damping(self) -> np.ndarray:
        """Viscous joint damping ``d`` [N m s/rad or N s/m] (a copy)."""
        return self._damping.copy()

    @property
    def friction(self) -> np.ndarray:
        """Coulomb joint friction ``f`` [N m or N], smoothed as ``f tanh(v / v_s)`` (a copy)."""
        return self._friction.copy()

    @property
    def armature(self) -> np.ndarray:
        """Armature (reflected rotor inertia) per joint [kg m^2 or kg], added to ``M``'s diagonal."""
        return np.array(self.model.armature, dtype=float)

    @property
    def dissipative(self) -> bool:
        """Whether any joint has damping or friction."""
        return self._dissipative

    def joint_effects(self) -> dict[str, list[float] | float]:
        """The joint effects as plain data: ``damping``, ``friction``, ``armature``, ``friction_velocity``."""
        return {
            "damping": self._damping.tolist(),
            "friction": self._friction.tolist(),
            "armature": self.armature.tolist(),
            "friction_velocity": float(self.friction_velocity),
        }

    def home(self) -> np.ndarray:
        """A home configuration: the middle of each joint's range [rad or m]."""
        lo, hi = self.lower_position_limit, self.upper_position_limit
        finite = np.isfinite(lo) & np.isfinite(hi)
        # A continuous (unlimited) joint's home is 0.
        return np.where(finite, 0.5 * (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)), 0.0)

    def __repr__(self) -> str:
        return f"RobotModel({self.source.kind} {self.source.name!r}, nv={self.nv}, joints={self.joint_names})"

    # --------------------------------------------------------------- dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` (full, symmetric), armature included [kg m^2]."""
        return pin.crba(self.model, self.data, q)

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Christoffel Coriolis matrix ``C(q, v)``, with ``dM/dt - 2C`` skew [kg m^2/s]."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, v)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity ``G(q)`` [N m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def joint_loss(self, v: np.ndarray) -> np.ndarray:
        """Torque lost in the joints, ``d v + f tanh(v / v_s)`` [N m].

        Returns:
            The robot's own buffer, overwritten by the next call.
        """
        return joint_loss(
            np.asarray(v, dtype=float), self._damping, self._friction,
            self.friction_velocity, self._loss,
        )  # fmt: skip

    def nle(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Nonlinear effects ``C(q, v) v + G(q)``, plus the joint loss ``d v + f tanh(v / v_s)`` [N m]."""
        nle = pin.nonLinearEffects(self.model, self.data, q, v)
        if self._dissipative:
            nle += self.joint_loss(v)
        return nle

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics: ``a`` solving ``M a + nle(q, v) = tau`` [rad/s^2]."""
        if self._dissipative:
            tau = np.asarray(tau, dtype=float) - self.joint_loss(v)
        return pin.aba(self.model, self.data, q, v, tau)

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Inverse dynamics ``M a + nle(q, v)`` [N m]."""
        tau = pin.rnea(self.model, self.data, q, v, a)
        if self._dissipative:
            tau += self.joint_loss(v)
        return tau

    # ------------------------------------------------------------ uncertainty
    def copy(self) -> RobotModel:
        """An independent copy (own model and data)."""
        other = copy.copy(self)
        other.model = self.model.copy()
        other.data = other.model.createData()
        other.mass_scale = self.mass_scale.copy()
        other._sync_effects()
        return other

    def with_joint_effects(
        self,
        *,
        damping: float | Sequence[float] | np.ndarray | None = None,
        friction: float | Sequence[float] | np.ndarray | None = None,
        armature: float | Sequence[float] | np.ndarray | None = None,
        friction_velocity: float | None = None,
    ) -> RobotModel:
        """A copy with some joint effects replaced (None keeps this robot's).

        Args:
            damping: Viscous damping, one value or one per joint [N m s/rad], >= 0.
            friction: Coulomb friction, one value or one per joint [N m], >= 0.
            armature: Reflected rotor inertia, one value or one per joint
                [kg m^2], >= 0.
            friction_velocity: Velocity scale ``v_s`` of ``f tanh(v / v_s)``
                [rad/s], > 0.

        Raises:
            ParameterError: A value of the wrong size, negative or not finite
                (the message names the argument).
        """
        values: dict[str, np.ndarray] = {}
        for name, value in (("damping", damping), ("friction", friction), ("armature", armature)):
            if value is None:
                continue
            values[name] = joint_array(value, self.nv, name, low=0.0)
        if friction_velocity is not None:
            v_s = float(friction_velocity)
            if not (math.isfinite(v_s) and v_s > 0.0):
                raise ParameterError(
                    f"friction_velocity: expected a finite number > 0 [rad/s], got {friction_velocity!r}"
                )
        other = self.copy()
        for name, arr in values.items():
            setattr(other.model, name, arr)
        if friction_velocity is not None:
            other.friction_velocity = v_s
        other.data = other.model.createData()
        other._sync_effects()
        return other

    def with_file_joint_effects(self) -> RobotModel:
        """A copy carrying the joint effects the model file gives (:attr:`file_joint_effects`)."""
        effects = self.file_joint_effects
        return self.with_joint_effects(
            damping=effects["damping"], friction=effects["friction"], armature=effects["armature"]
        )

    def without_joint_effects(self) -> RobotModel:
        """A copy with no damping, friction or armature (a model that does not know them)."""
        return self.with_joint_effects(damping=0.0, friction=0.0, armature=0.0)

    def perturbed(
        self, mass_scale: float | Sequence[float] | np.ndarray | Mapping[str, float]
    ) -> RobotModel:
        """A copy whose bodies' masses and inertias are scaled (a "true" plant).

        Args:
            mass_scale: One factor for every body, one per moving joint (the
                body it carries, with the fixed and locked links merged into
                it), or a mapping from joint name to factor (others keep 1).
                Factors must be positive and finite.

        Raises:
            ParameterError: Wrong size, unknown joint name, or a factor <= 0.
        """
        values: float | Sequence[float] | np.ndarray
        if isinstance(mass_scale, Mapping):
            unknown = [k for k in mass_scale if k not in self.joint_names]
            if unknown:
                raise ParameterError(
                    f"mass_scale: unknown joints {unknown}; joints: {', '.join(self.joint_names)}"
                )
            values = [mass_scale.get(j, 1.0) for j in self.joint_names]
        else:
            values = mass_scale
        factors = joint_array(values, self.nv, "mass_scale", low=0.0, low_open=True)
        other = self.copy()
        # Joint i (1-based in Pinocchio) carries body i; nq == nv == njoints - 1 here.
        for i, f in enumerate(factors, start=1):
            inertia = other.model.inertias[i]
            other.model.inertias[i] = pin.Inertia(
                inertia.mass * f, inertia.lever.copy(), inertia.inertia * f
            )
        other.data = other.model.createData()
        other.mass_scale = self.mass_scale * factors
        return other

    # ------------------------------------------------------------- geometry
    def visual_model(self) -> pin.GeometryModel:
        """The visual geometry, placed on this (reduced) model: what a replay draws.

        The only place meshes are read (see :mod:`stsmc_pin.models.geometry`):
        a mesh not found or unreadable is drawn as its link's collision shape
        or a sphere, with one :class:`~stsmc_pin.errors.ModelWarning` naming
        them all and the lookup rule.

        Raises:
            RobotModelError: A mesh outside the robot's folders or that is not
                a mesh, or Pinocchio cannot build the visual geometry.
        """
        from stsmc_pin.models.geometry import visual_geometry

        return visual_geometry(
            self,
            lambda full: _lock_arguments(
                full, self.source.locked_joints, self.mimic, self.mimic_affine
            ),
        )

    def urdf_text(self) -> str:
        """The URDF the model was built from (a xacro's expansion).

        Raises:
            RobotModelError: The model was not built from a URDF or xacro.
        """
        if not self.urdf_xml:
            raise RobotModelError(f"robot {self.source.name}: not built from a URDF or xacro")
        return self.urdf_xml


def _read_only_effects(model: pin.Model) -> dict[str, np.ndarray]:
    """The model's damping, friction and armature, as read-only copies."""
    effects = {name: np.array(getattr(model, name), dtype=float) for name in JOINT_EFFECTS}
    for arr in effects.values():
        arr.flags.writeable = False
    return effects


def _lock_arguments(
    full: pin.Model,
    locked_joints: Sequence[str],
    mimic: Mapping[str, str],
    mimic_affine: Mapping[str, tuple[float, float]],
) -> tuple[list[int], np.ndarray]:
    """Joint ids and the full-model configuration at which ``locked_joints`` are frozen.

    Each locked joint stays at its neutral position (0) clipped into its limits;
    a locked mimic joint follows its (locked) leader: ``multiplier q + offset``,
    clipped into its own limits.
    """
    ids = [int(full.getJointId(j)) for j in locked_joints]
    q_lock = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
    for name, (multiplier, offset) in mimic_affine.items():
        if name in locked_joints:
            i = full.idx_qs[full.getJointId(name)]
            leader = full.idx_qs[full.getJointId(mimic[name])]
            q_lock[i] = np.clip(
                multiplier * q_lock[leader] + offset,
                full.lowerPositionLimit[i],
                full.upperPositionLimit[i],
            )
    return ids, q_lock


def _locked_joints_line(
    locked: Sequence[str], mimic: Mapping[str, str], unlocked: Mapping[str, str]
) -> tuple[str, tuple[str, ...]]:
    """The ``locked_joints = [...]`` line that locks each unlocked mimic joint with its leader.

    A leader is locked with all of its followers (a gripper's fingers move together).
    """
    names = list(locked)
    for follower, leader in unlocked.items():
        group = [leader, *(j for j, lead in mimic.items() if lead == leader), follower]
        names = list(dict.fromkeys([*names, *group]))
    return "locked_joints = [" + ", ".join(json.dumps(n) for n in names) + "]", tuple(names)


def check_unchanged(recorded: RobotSource, rebuilt: RobotSource) -> None:
    """Refuse a model file whose content is not what ``recorded`` hashed.

    Raises:
        ModelChangedError: A file changed or is gone (named), or the rebuilt
            model reads files the recorded one did not.
    """
    now = dict(rebuilt.files)
    for path, digest in recorded.files:
        if path not in now:
            raise ModelChangedError(
                f"robot: model file {path} was read when the run was made and is not now; "
                "pass --allow-changed-model to replay on the current model"
            )
        if now[path] != digest:
            raise ModelChangedError(
                f"robot: model file {path} changed since the run was made (SHA-256 "
                f"{digest[:12]}... then, {now[path][:12]}... now); pass --allow-changed-model "
                "to replay on the current model"
            )


def example_urdf_path(name: str) -> tuple[Path, str]:
    """URDF path and package folder of an example-robot-data robot, without loading it."""
    from example_robot_data import robots_loader

    loader_cls = robots_loader.ROBOTS[name]
    model_path = robots_loader.getModelPath(loader_cls.path)
    subpath = (
        Path(model_path) / loader_cls.path / loader_cls.urdf_subpath / loader_cls.urdf_filename
    )
    return subpath, str(model_path)


#: example-robot-data robots bolted to a table whose loaders still say
#: ``free_flyer`` (the loaders' default, which the SO-ARM loaders keep).
FIXED_BASE_EXAMPLES = frozenset({"so100", "so101"})


def _floating_example(name: str) -> bool:
    """Whether example-robot-data loads ``name`` on a floating base (a known name)."""
    from example_robot_data import robots_loader

    if name in FIXED_BASE_EXAMPLES:
        return False
    return bool(getattr(robots_loader.ROBOTS[name], "free_flyer", False))


def list_example_robots() -> list[str]:
    """Names of the fixed-base example-robot-data robots (not checked to load)."""
    from example_robot_data import robots_loader

    return sorted(n for n in robots_loader.ROBOTS if not _floating_example(n))


#: File name endings read as MJCF.
MJCF_SUFFIXES = (".xml", ".mjcf")


def load_robot(
    urdf: str | os.PathLike[str] | None = None,
    example: str | None = None,
    locked_joints: Sequence[str] = (),
    package_dirs: Sequence[str] | None = None,
    *,
    mjcf: str | os.PathLike[str] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> RobotModel:
    """One entry point: a URDF/xacro path, an MJCF path, an example name, or the default arm.

    Raises:
        ParameterError: More than one of ``urdf``, ``mjcf`` and ``example`` given.
        RobotModelError: As the constructors.
    """
    if sum(x is not None for x in (urdf, example, mjcf)) > 1:
        raise ParameterError("load_robot: give one of urdf, mjcf or example, not both")
    if urdf is not None:
        return RobotModel.from_urdf(urdf, package_dirs, locked_joints, xacro_args=xacro_args)
    if mjcf is not None:
        return RobotModel.from_mjcf(mjcf, locked_joints)
    if example is not None:
        return RobotModel.from_example(example, locked_joints)
    if locked_joints:
        raise ParameterError("locked_joints: the default 2-link arm has no joint to lock")
    return RobotModel.default()


def load_model_file(
    path: str | os.PathLike[str],
    package_dirs: Sequence[str] | None = None,
    locked_joints: Sequence[str] = (),
    xacro_args: Mapping[str, str] | None = None,
) -> RobotModel:
    """A model file of any format, chosen by its ending (MJCF: ``.xml``, ``.mjcf``)."""
    if str(path).lower().endswith(MJCF_SUFFIXES):
        return RobotModel.from_mjcf(path, locked_joints)
    return RobotModel.from_urdf(path, package_dirs, locked_joints, xacro_args=xacro_args)
