"""Robot models: load a fixed-base arm and evaluate its dynamics with Pinocchio.

The equation of motion is ``M(q) a + C(q, v) v + G(q) = tau`` with ``M`` from
CRBA, ``C`` the Christoffel Coriolis matrix, ``C v + G`` from
``nonLinearEffects``, ``G`` from ``computeGeneralizedGravity`` and forward
dynamics from ABA.

Scope: fixed-base arms whose moving joints are revolute (with limits) or
prismatic. Floating bases, continuous joints (``nq != nv``), planar or
floating joints, mimic joints not locked together with their leader, unreadable
or negative inertials and moving bodies without mass (singular ``M``) are
refused with a :class:`~stsmc_pin.errors.RobotModelError`, never silently
modelled wrong. URDFs and COLLADA (.dae) meshes are parsed with
:mod:`defusedxml` and refused if they hold a DOCTYPE (entities); every mesh
must lie inside the robot's folders and be a mesh (:mod:`stsmc_pin.meshes`).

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
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from stsmc_pin.errors import ParameterError, RobotModelError
from stsmc_pin.meshes import check_mesh, parse_xml
from stsmc_pin.plant import DEFAULT_FRICTION_VELOCITY, JOINT_EFFECTS, joint_loss
from stsmc_pin.two_link import PAPER_GRAVITY

#: Gravity used for every URDF unless told otherwise [m/s^2].
STANDARD_GRAVITY = 9.81
_SUPPORTED_JOINTS = {"revolute", "prismatic", "fixed"}


def default_urdf_path() -> Path:
    """Path of the packaged 2-link URDF (works from a wheel or a source tree)."""
    resource = importlib.resources.files("stsmc_pin").joinpath("urdf/two_link.urdf")
    return Path(str(resource))


@dataclass(frozen=True)
class RobotSource:
    """Where a robot model came from, enough to rebuild it (e.g. for a replay).

    Attributes:
        kind: ``"default"`` (the packaged 2-link arm), ``"urdf"`` or ``"example"``.
        name: URDF path (kind ``"urdf"``) or example-robot-data name.
        locked_joints: Names of the joints locked out of the model.
        package_dirs: Extra folders searched for ``package://`` meshes.
        gravity: Magnitude of gravity along ``-z`` [m/s^2].
    """

    kind: str = "default"
    name: str = ""
    locked_joints: tuple[str, ...] = ()
    package_dirs: tuple[str, ...] = ()
    gravity: float = PAPER_GRAVITY

    def to_dict(self) -> dict[str, object]:
        """Plain-data form, for configs and result files."""
        return {
            "kind": self.kind,
            "name": self.name,
            "locked_joints": list(self.locked_joints),
            "package_dirs": list(self.package_dirs),
            "gravity": self.gravity,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> RobotSource:
        """Inverse of :meth:`to_dict`."""
        locked = data.get("locked_joints", ())
        dirs = data.get("package_dirs", ())
        return cls(
            kind=str(data.get("kind", "default")),
            name=str(data.get("name", "")),
            locked_joints=tuple(str(j) for j in locked),  # type: ignore[attr-defined]
            package_dirs=tuple(str(d) for d in dirs),  # type: ignore[attr-defined]
            gravity=float(data.get("gravity", PAPER_GRAVITY)),  # type: ignore[arg-type]
        )


@dataclass
class _UrdfInfo:
    xml: str
    path: Path
    package_dirs: list[str]
    mimic: dict[str, str] = field(default_factory=dict)
    #: Mimic joint -> (multiplier, offset): q = multiplier q_leader + offset.
    mimic_affine: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: Real paths of the mesh files checked (:func:`stsmc_pin.meshes.check_mesh`).
    meshes: frozenset[Path] = frozenset()
    #: The robot's folders given besides the URDF's (where meshes may lie).
    roots: tuple[str, ...] = ()


def _default_package_dirs(path: Path) -> list[str]:
    """The URDF's folder and its parents, so relative and package:// meshes resolve."""
    dirs = [str(path.parent)]
    dirs += [str(p) for p in path.parent.parents]
    return dirs


def _resolve_mesh(
    filename: str, urdf_dir: Path, package_dirs: Sequence[str]
) -> tuple[Path | None, Path | None]:
    """The file a mesh reference names, and for ``package://NAME/...`` the folder NAME found.

    Returns:
        ``(file or None if not found, package folder or None)``.
    """
    if filename.startswith("package://"):
        rel = filename[len("package://") :]
        package = rel.split("/", 1)[0]
        for d in package_dirs:
            candidate = Path(d) / rel
            if candidate.is_file():
                # The package's own folder is one of the robot's folders; ".."
                # or an empty name would make a parent of it one.
                root = Path(d) / package if package not in ("", ".", "..") else None
                return candidate, root
        return None, None
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    candidate = Path(filename)
    if not candidate.is_absolute():
        candidate = urdf_dir / candidate
    return (candidate if candidate.is_file() else None), None


def _read_urdf(
    path: Path, package_dirs: Sequence[str] | None, mesh_roots: Sequence[str] | None = None
) -> _UrdfInfo:
    """Read and check a URDF before Pinocchio sees it; errors name file and reason.

    Args:
        path: The URDF (resolved).
        package_dirs: Folders searched for meshes; None: the URDF's folder
            and its parents.
        mesh_roots: The robot's folders, where every mesh must lie besides
            the URDF's folder and the package folders found; None: the
            given ``package_dirs``.
    """
    if not path.exists():
        raise RobotModelError(f"URDF {path}: no such file")
    if not path.is_file():
        raise RobotModelError(f"URDF {path}: not a file")
    raw = path.read_bytes()
    # defusedxml refuses entities outright: no external entity (XXE) can reach a file.
    root = parse_xml(raw, f"URDF {path}")
    if root.tag != "robot":
        raise RobotModelError(f"URDF {path}: root element is <{root.tag}>, expected <robot>")
    if package_dirs is None:
        dirs = _default_package_dirs(path)
    else:
        # Pinocchio resolves a relative mesh only through package_dirs: keep the
        # URDF's folder first so the mesh checked here is the mesh it loads.
        dirs = [str(path.parent), *(str(d) for d in package_dirs if str(d) != str(path.parent))]
    try:
        xml = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RobotModelError(f"URDF {path}: not UTF-8 text ({exc})") from None

    links = {link.get("name") for link in root.findall("link")}
    if not links:
        raise RobotModelError(f"URDF {path}: no <link> element")
    mimic: dict[str, str] = {}
    mimic_affine: dict[str, tuple[float, float]] = {}
    children = set()
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        jtype = joint.get("type", "")
        if jtype not in _SUPPORTED_JOINTS:
            hint = (
                " (an unbounded joint has nq != nv; make it revolute with limits)"
                if jtype == "continuous"
                else ""
            )
            raise RobotModelError(
                f"URDF {path}: joint '{name}' has type '{jtype}'; supported: "
                f"{', '.join(sorted(_SUPPORTED_JOINTS))}{hint}"
            )
        for role in ("parent", "child"):
            element = joint.find(role)
            link = element.get("link") if element is not None else None
            if link not in links:
                raise RobotModelError(
                    f"URDF {path}: joint '{name}' names {role} link '{link}', which does not exist"
                )
        children.add(joint.find("child").get("link"))  # type: ignore[union-attr]
        if jtype != "fixed" and joint.find("limit") is None:
            # urdfdom rejects it too, but only prints why on stderr.
            raise RobotModelError(
                f"URDF {path}: {jtype} joint '{name}' has no <limit> element "
                "(lower, upper, effort and velocity are required)"
            )
        _check_dynamics(path, name, joint.find("dynamics"))
        m = joint.find("mimic")
        if m is not None:
            mimic[name] = m.get("joint", "?")
            try:
                mimic_affine[name] = (
                    float(m.get("multiplier", "1")),
                    float(m.get("offset", "0")),
                )
            except ValueError:
                raise RobotModelError(
                    f"URDF {path}: mimic joint '{name}' has a non-numeric multiplier or offset"
                ) from None
    for link_element in root.findall("link"):
        _check_inertial(path, link_element)
    roots = links - children
    if len(roots) != 1:
        raise RobotModelError(
            f"URDF {path}: expected one root link, found {len(roots)}: {sorted(str(r) for r in roots)}"
        )
    given = package_dirs if mesh_roots is None else mesh_roots
    robot_dirs = [path.parent, *(Path(d) for d in (given or ()))]
    checked: dict[Path, Path] = {}
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        mesh_path, package_root = _resolve_mesh(filename, path.parent, dirs)
        if mesh_path is None:
            raise RobotModelError(
                f"URDF {path}: mesh '{filename}' not found (searched the URDF folder and "
                f"package_dirs {dirs})"
            )
        if mesh_path not in checked:
            # The replay page embeds meshes and their textures: each must be the
            # robot's own file and a real mesh, found now rather than after a run.
            allowed = robot_dirs if package_root is None else [*robot_dirs, package_root]
            checked[mesh_path] = check_mesh(mesh_path, filename, allowed, f"URDF {path}")
    return _UrdfInfo(
        xml=xml,
        path=path,
        package_dirs=dirs,
        mimic=mimic,
        mimic_affine=mimic_affine,
        meshes=frozenset(checked.values()),
        roots=tuple(str(d) for d in (given or ())),
    )


def _check_dynamics(path: Path, joint: str, dynamics: ET.Element | None) -> None:
    """Refuse a ``<dynamics>`` damping or friction that is not a finite number >= 0."""
    if dynamics is None:
        return
    for key in ("damping", "friction"):
        text = dynamics.get(key)
        if text is None:
            continue
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0.0):
            raise RobotModelError(
                f"URDF {path}: joint '{joint}' <dynamics {key}> is {text!r}, "
                "expected a finite number >= 0"
            )


def _check_inertial(path: Path, link: ET.Element) -> None:
    """Refuse an unreadable or negative mass/inertia (urdfdom would read it as zero)."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    name = link.get("name")
    values: dict[str, str | None] = {}
    mass = inertial.find("mass")
    values["mass"] = mass.get("value") if mass is not None else None
    inertia = inertial.find("inertia")
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        values[key] = inertia.get(key) if inertia is not None else None
    numbers: dict[str, float] = {}
    for key, text in values.items():
        if text is None:
            element = "mass value" if key == "mass" else f"inertia {key}"
            raise RobotModelError(f"URDF {path}: link '{name}' <inertial> has no {element}")
        try:
            numbers[key] = float(text)
        except ValueError:
            raise RobotModelError(
                f"URDF {path}: link '{name}' inertial {key} is {text!r}, expected a number"
            ) from None
        if not np.isfinite(numbers[key]):
            raise RobotModelError(
                f"URDF {path}: link '{name}' inertial {key} is {text!r}, expected a finite number"
            )
    if numbers["mass"] < 0.0:
        raise RobotModelError(
            f"URDF {path}: link '{name}' has mass {numbers['mass']} [kg], expected >= 0"
        )


def _joint_names(locked_joints: Sequence[str]) -> tuple[str, ...]:
    """``locked_joints`` as a tuple; a bare string would otherwise split into letters."""
    if isinstance(locked_joints, str):
        raise ParameterError(
            f"locked_joints: expected a list of joint names, got the string {locked_joints!r}"
        )
    return tuple(str(j) for j in locked_joints)


def _as_joint_vector(value: float | Sequence[float] | np.ndarray, n: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a scalar or {n} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(f"{name}: expected a scalar or {n} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: values must be finite, got {arr}")
    return arr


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
    ) -> RobotModel:
        """Load a fixed-base arm from a URDF file.

        Args:
            path: URDF file.
            package_dirs: Folders searched for ``package://`` and relative
                meshes; default: the URDF's folder and all its parents. The
                URDF's folder is always searched first.
            locked_joints: Joints to lock at their neutral position (clipped
                into their limits), e.g. a gripper's fingers; a locked mimic
                joint follows its locked leader (``multiplier q + offset``).
            gravity: Magnitude of gravity along the URDF's ``-z`` [m/s^2].

        Raises:
            RobotModelError: Missing file, malformed XML, unknown link, missing
                mesh, unsupported joint, unknown locked joint, or a model
                outside the scope (see the module docstring).
        """
        info = _read_urdf(Path(path).resolve(), package_dirs)
        source = RobotSource(
            kind="urdf",
            name=str(info.path),
            locked_joints=_joint_names(locked_joints),
            package_dirs=tuple(package_dirs) if package_dirs is not None else (),
            gravity=gravity,
        )
        return cls._build(info, source)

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
        loader_cls = loaders[name]
        if getattr(loader_cls, "free_flyer", False):
            raise RobotModelError(
                f"example robot '{name}' has a floating base; only fixed-base arms are supported"
            )
        urdf_path, package_dir = example_urdf_path(name)
        info = _read_urdf(
            urdf_path.resolve(),
            [package_dir, *_default_package_dirs(urdf_path)],
            mesh_roots=[package_dir],
        )
        source = RobotSource(
            kind="example", name=name, locked_joints=_joint_names(locked_joints), gravity=gravity
        )
        return cls._build(info, source)

    @classmethod
    def default(cls) -> RobotModel:
        """The paper's 2-link arm, shipped with the package (gravity 9.8 m/s^2)."""
        info = _read_urdf(default_urdf_path(), None)
        return cls._build(info, RobotSource(kind="default", gravity=PAPER_GRAVITY))

    @classmethod
    def from_source(cls, source: RobotSource) -> RobotModel:
        """Rebuild a model from a :class:`RobotSource` (e.g. read from a result).

        Args:
            source: How the model was built: kind ``default``, ``urdf`` or
                ``example``, with its name, locked joints, package folders and
                gravity [m/s^2].

        Raises:
            RobotModelError: Unknown ``source.kind``, or any refusal of
                :meth:`from_urdf` / :meth:`from_example` (the URDF file is
                gone, changed or broken, the example name is unknown, a
                locked joint no longer exists).
        """
        if source.kind == "default":
            robot = cls.default()
            if robot.source != source:
                robot = cls._build(_read_urdf(default_urdf_path(), None), source)
            return robot
        if source.kind == "urdf":
            dirs = list(source.package_dirs) or None
            return cls.from_urdf(source.name, dirs, source.locked_joints, source.gravity)
        if source.kind == "example":
            return cls.from_example(source.name, source.locked_joints, source.gravity)
        raise RobotModelError(
            f"robot source kind '{source.kind}' unknown; accepted: default, urdf, example"
        )

    @classmethod
    def _build(cls, info: _UrdfInfo, source: RobotSource) -> RobotModel:
        try:
            full = pin.buildModelFromXML(info.xml)
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(
                f"URDF {info.path}: Pinocchio could not build a model ({exc})"
            ) from None
        if full.nq != full.nv:
            raise RobotModelError(
                f"URDF {info.path}: nq = {full.nq} != nv = {full.nv}; only revolute/prismatic joints"
            )
        names = list(full.names)
        # Pinocchio refuses a joint listed twice; the set of locked joints is what matters.
        source = replace(source, locked_joints=tuple(dict.fromkeys(source.locked_joints)))
        unknown = [j for j in source.locked_joints if j not in names[1:]]
        if unknown:
            raise RobotModelError(
                f"locked_joints: {unknown} not in the model; joints: {', '.join(names[1:])}"
            )
        # A mimic pair is modelled only when both joints are locked: locking one
        # alone would let the other move without its follower (a wrong model).
        locked = set(source.locked_joints)
        unlocked_mimic = {
            j: leader
            for j, leader in info.mimic.items()
            if j in names and not (j in locked and leader in locked)
        }
        if unlocked_mimic:
            raise RobotModelError(
                f"URDF {info.path}: mimic joints are not supported; lock each mimic joint "
                f"together with the joint it follows (locked_joints), here {unlocked_mimic}"
            )
        if not np.isfinite(source.gravity):
            raise ParameterError(f"gravity: expected a finite number [m/s^2], got {source.gravity}")
        model = full
        if source.locked_joints:
            model = pin.buildReducedModel(full, *_lock_arguments(full, source.locked_joints, info))
        if model.nv == 0:
            raise RobotModelError(f"URDF {info.path}: the model has no moving joint")
        model.gravity.linear = np.array([0.0, 0.0, -source.gravity])
        file_effects = _read_only_effects(model)
        for name in JOINT_EFFECTS:  # loaded rigid: the effects are the plant's to choose
            setattr(model, name, np.zeros(model.nv))
        robot = cls(model, source, info.path, info.package_dirs)
        robot.mesh_roots = info.roots
        robot.file_joint_effects = file_effects
        # A moving body with no mass or inertia makes M singular and ABA return NaN.
        try:
            np.linalg.cholesky(robot.mass_matrix(robot.home()))
        except np.linalg.LinAlgError:
            raise RobotModelError(
                f"URDF {info.path}: the mass matrix is not positive definite at the home "
                "configuration; every moving body needs mass or inertia about its joint"
            ) from None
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
        return np.where(finite, 0.5 * (lo + hi), 0.0)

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
            arr = _as_joint_vector(value, self.nv, name)
            if np.any(arr < 0.0):
                raise ParameterError(f"{name}: expected values >= 0, got {arr.tolist()}")
            values[name] = arr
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
        factors = _as_joint_vector(values, self.nv, "mass_scale")
        if not np.all(factors > 0.0):
            raise ParameterError(f"mass_scale: factors must be > 0, got {factors}")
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

    def with_source(self, **changes: object) -> RobotModel:
        """Same model with an updated :class:`RobotSource` record."""
        other = self.copy()
        other.source = replace(self.source, **changes)  # type: ignore[arg-type]
        return other

    # ------------------------------------------------------------- geometry
    def visual_model(self) -> pin.GeometryModel:
        """The visual geometry from the URDF, placed on this (reduced) model.

        The URDF is read again from :attr:`urdf_path` with the same package
        folders, so that the meshes are resolved as when the model was built.

        Raises:
            RobotModelError: The URDF can no longer be read (missing file,
                malformed XML, entities, missing mesh), or Pinocchio cannot
                build its visual geometry.
        """
        info = _read_urdf(self.urdf_path, self.package_dirs, self._roots())
        xml = info.xml
        try:
            full = pin.buildModelFromXML(xml)
            geom = pin.buildGeomFromUrdfString(
                full,
                xml,
                pin.GeometryType.VISUAL,
                package_dirs=self.package_dirs,
                **_display_mesh_loader(),
            )
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(
                f"URDF {self.urdf_path}: Pinocchio could not build the visual model ({exc})"
            ) from None
        for g in geom.geometryObjects:
            # Pinocchio resolves the meshes itself: it must have found the files checked.
            if Path(g.meshPath).suffix and Path(g.meshPath).resolve() not in info.meshes:
                raise RobotModelError(
                    f"URDF {self.urdf_path}: geometry '{g.name}' loads {g.meshPath}, which is "
                    "not a mesh file the URDF names inside the robot's folders"
                )
        if self.source.locked_joints:
            _, geom = pin.buildReducedModel(
                full, geom, *_lock_arguments(full, self.source.locked_joints, info)
            )
        return geom

    def _roots(self) -> list[str]:
        """The robot's folders besides the URDF's (see :mod:`stsmc_pin.meshes`)."""
        return list(self.mesh_roots)


def _read_only_effects(model: pin.Model) -> dict[str, np.ndarray]:
    """The model's damping, friction and armature, as read-only copies."""
    effects = {name: np.array(getattr(model, name), dtype=float) for name in JOINT_EFFECTS}
    for arr in effects.values():
        arr.flags.writeable = False
    return effects


def _display_mesh_loader() -> dict[str, Any]:
    """``mesh_loader`` for a geometry that is only displayed, as keyword arguments.

    Pinocchio loads every mesh into a collision structure; the cheapest
    bounding-volume tree (axis-aligned boxes) costs 0.23 s instead of 0.58 s
    for the Panda's eleven COLLADA meshes, and the replay reads only the
    meshes' files, scales and placements. Empty if coal is not importable.
    """
    try:
        import coal
    except ImportError:  # pragma: no cover - pin ships coal
        return {}
    return {"mesh_loader": coal.MeshLoader(coal.BV_AABB)}


def _lock_arguments(
    full: pin.Model, locked_joints: Sequence[str], info: _UrdfInfo
) -> tuple[list[int], np.ndarray]:
    """Joint ids and the full-model configuration at which ``locked_joints`` are frozen.

    Each locked joint stays at its neutral position (0) clipped into its limits;
    a locked mimic joint follows its (locked) leader: ``multiplier q + offset``,
    clipped into its own limits.
    """
    ids = [int(full.getJointId(j)) for j in locked_joints]
    q_lock = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
    for name, (multiplier, offset) in info.mimic_affine.items():
        if name in locked_joints:
            i = full.idx_qs[full.getJointId(name)]
            leader = full.idx_qs[full.getJointId(info.mimic[name])]
            q_lock[i] = np.clip(
                multiplier * q_lock[leader] + offset,
                full.lowerPositionLimit[i],
                full.upperPositionLimit[i],
            )
    return ids, q_lock


def example_urdf_path(name: str) -> tuple[Path, str]:
    """URDF path and package folder of an example-robot-data robot, without loading it."""
    from example_robot_data import robots_loader

    loader_cls = robots_loader.ROBOTS[name]
    model_path = robots_loader.getModelPath(loader_cls.path)
    subpath = (
        Path(model_path) / loader_cls.path / loader_cls.urdf_subpath / loader_cls.urdf_filename
    )
    return subpath, str(model_path)


def list_example_robots() -> list[str]:
    """Names of the fixed-base example-robot-data robots (not checked to load)."""
    from example_robot_data import robots_loader

    return sorted(n for n, c in robots_loader.ROBOTS.items() if not getattr(c, "free_flyer", False))


def load_robot(
    urdf: str | os.PathLike[str] | None = None,
    example: str | None = None,
    locked_joints: Sequence[str] = (),
    package_dirs: Sequence[str] | None = None,
) -> RobotModel:
    """One entry point: a URDF path, an example name, or (neither) the default arm.

    Raises:
        ParameterError: Both ``urdf`` and ``example`` given.
        RobotModelError: As the constructors.
    """
    if urdf is not None and example is not None:
        raise ParameterError("load_robot: give urdf or example, not both")
    if urdf is not None:
        return RobotModel.from_urdf(urdf, package_dirs, locked_joints)
    if example is not None:
        return RobotModel.from_example(example, locked_joints)
    if locked_joints:
        raise ParameterError("locked_joints: the default 2-link arm has no joint to lock")
    return RobotModel.default()
