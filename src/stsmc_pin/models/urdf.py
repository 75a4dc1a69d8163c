"""Read a URDF: structure with yourdfpy, every problem reported at once, no mesh touched.

The file is parsed twice, each parser doing what it is good at:
:mod:`defusedxml` first (it refuses a DOCTYPE, an entity or an external
reference, so nothing the file names can be read into it), then
:mod:`yourdfpy` on the same bytes for the structure (links, joints, limits,
mimic joints, dynamics, inertials, geometry). yourdfpy stops at the first
attribute that is not a number with a bare ``could not convert``, so a pass
over the numeric attributes comes first and names every such attribute.

Dynamics need no mesh: reading a URDF checks that its meshes are named, not
that they exist. :func:`resolve_mesh` states the lookup rule
(:data:`MESH_RULE`); the replay's geometry applies it
(:mod:`stsmc_pin.models.geometry`).
"""

from __future__ import annotations

import hashlib
import io
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, tostring

from stsmc_pin.meshes import parse_xml
from stsmc_pin.models.problems import Problems, unlimited_warning

#: Joint types a fixed-base arm may have.
SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")
#: Largest model file read [bytes]: far above any arm's, far below a memory problem.
MAX_MODEL_BYTES = 32 * 1024 * 1024
#: How mesh references are looked up (stated in the docs and in every message about a mesh).
MESH_RULE = (
    "package://NAME/PATH is DIR/NAME/PATH for the first DIR of package_dirs that has it "
    "(the model file's folder first); file:///PATH and absolute paths are used as written; "
    "a relative path or file://PATH is relative to the model file's folder"
)
#: Numeric attributes of URDF elements (space-separated lists for xyz, rpy, size, scale).
_NUMERIC = {
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "limit": ("lower", "upper", "effort", "velocity"),
    "dynamics": ("damping", "friction"),
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "mimic": ("multiplier", "offset"),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "mesh": ("scale",),
}


@dataclass
class MeshRef:
    """One mesh a URDF names.

    Attributes:
        link: The link it belongs to.
        role: ``"visual"`` or ``"collision"``.
        filename: The reference as written.
    """

    link: str
    role: str
    filename: str


@dataclass
class UrdfInfo:
    """What a URDF says, read and checked.

    Attributes:
        xml: The URDF text (a xacro's expansion for a xacro file).
        path: The model file (URDF or xacro).
        package_dirs: Folders searched for ``package://`` meshes, the model
            file's folder first.
        mimic: Mimic joint -> the joint it follows.
        mimic_affine: Mimic joint -> ``(multiplier, offset)``.
        roots: The robot's folders given besides the model file's (where its
            meshes may lie).
        meshes: Every mesh reference, in file order.
        joint_types: Moving joint -> its URDF type.
        warnings: Statements about the file that do not stop it (stated once).
        files: The files the model was built from -> their SHA-256.
        no_limit: Joint -> the limits (``"effort"``, ``"velocity"``) it lacks:
            infinite in the model.
    """

    xml: str
    path: Path
    package_dirs: list[str]
    mimic: dict[str, str] = field(default_factory=dict)
    mimic_affine: dict[str, tuple[float, float]] = field(default_factory=dict)
    roots: tuple[str, ...] = ()
    meshes: list[MeshRef] = field(default_factory=list)
    joint_types: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)
    no_limit: dict[str, set[str]] = field(default_factory=dict)


def default_package_dirs(path: Path) -> list[str]:
    """The model file's folder and its parents, so relative and package:// meshes resolve."""
    return [str(path.parent), *(str(p) for p in path.parent.parents)]


def search_dirs(path: Path, package_dirs: Sequence[str] | None) -> list[str]:
    """The folders :func:`resolve_mesh` searches, the model file's folder first."""
    if package_dirs is None:
        return default_package_dirs(path)
    return [str(path.parent), *(str(d) for d in package_dirs if str(d) != str(path.parent))]


def resolve_mesh(
    filename: str, model_dir: Path, package_dirs: Sequence[str]
) -> tuple[Path | None, Path | None]:
    """The file a mesh reference names (:data:`MESH_RULE`), and a package's folder.

    Returns:
        ``(file or None if not found, the folder NAME of package://NAME/... or None)``.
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
        candidate = model_dir / candidate
    return (candidate if candidate.is_file() else None), None


def read_model_bytes(path: Path, what: str) -> bytes:
    """A model file's bytes, refusing what is missing, not a file or too large.

    Raises:
        RobotModelError: The message names the file.
    """
    problems = Problems(f"{what} {path}")
    if not path.exists():
        problems.add("no such file")
    elif not path.is_file():
        problems.add("not a file")
    elif path.stat().st_size > MAX_MODEL_BYTES:
        problems.add(f"larger than {MAX_MODEL_BYTES // (1024 * 1024)} MiB; not a model file")
    problems.raise_if_any()
    return path.read_bytes()


def read_urdf(
    path: Path,
    package_dirs: Sequence[str] | None,
    mesh_roots: Sequence[str] | None = None,
    raw: bytes | None = None,
    what: str = "URDF",
    files: dict[str, str] | None = None,
) -> UrdfInfo:
    """Read and check a URDF before Pinocchio sees it; all problems at once.

    Args:
        path: The model file (resolved): the URDF, or the xacro that ``raw``
            is the expansion of.
        package_dirs: Folders searched for meshes; None: the file's folder
            and its parents.
        mesh_roots: The robot's folders, where every mesh must lie besides
            the file's folder and the package folders found; None: the
            given ``package_dirs``.
        raw: The URDF text, if not the file's content (a xacro's expansion).
        what: The kind of file, for messages (``"URDF"``, ``"xacro"``).
        files: The files ``raw`` was made from -> SHA-256 (a xacro's);
            None: the file itself.

    Raises:
        ModelProblemsError: Every problem found (at most ten listed), each
            one line: a DOCTYPE, XML that is not well-formed, text that is not
            UTF-8, attributes that are not numbers, unknown links, joint types
            outside :data:`SUPPORTED_JOINTS`, limits missing, negative masses,
            damping or friction, more than one root link.
    """
    where = f"{what} {path}"
    if raw is None:
        raw = read_model_bytes(path, what)
        files = {str(path): hashlib.sha256(raw).hexdigest()}
    # defusedxml refuses entities outright: no external entity (XXE) can reach a file.
    root = parse_xml(raw, where)
    problems = Problems(where)
    try:
        xml = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        problems.add(f"not UTF-8 text ({exc})")
        problems.raise_if_any()
    if root.tag != "robot":
        problems.add(f"root element is <{root.tag}>, expected <robot>")
        problems.raise_if_any()
    _check_numbers(root, problems)
    _check_inertial_elements(root, problems)
    problems.raise_if_any()
    robot = _yourdfpy_robot(raw, problems)
    info = UrdfInfo(
        xml=xml,
        path=path,
        package_dirs=search_dirs(path, package_dirs),
        roots=tuple(str(d) for d in ((package_dirs if mesh_roots is None else mesh_roots) or ())),
        files=dict(files or {}),
    )
    _check_links(robot, problems)
    _check_joints(robot, info, problems)
    problems.raise_if_any()
    if info.no_limit:
        info.xml = _placeholder_limits(root, info.no_limit)
    return info


def _placeholder_limits(root: Element, missing: dict[str, set[str]]) -> str:
    """The URDF with a 0 where a ``<limit>`` lacks effort or velocity (urdfdom refuses it).

    The model then gets an infinite limit there (:attr:`UrdfInfo.no_limit`).
    """
    for joint in root.findall("joint"):
        keys = missing.get(joint.get("name", ""), set())
        limit = joint.find("limit")
        if limit is not None:
            for key in keys:
                limit.set(key, "0")
    return tostring(root, encoding="unicode")


def _numbers(text: str) -> list[float]:
    return [float(word) for word in text.split()]


def _check_numbers(root: Element, problems: Problems) -> None:
    """Name every numeric attribute that is not a finite number (yourdfpy stops at the first)."""
    for element in root.iter():
        for key in _NUMERIC.get(str(element.tag), ()):
            text = element.get(key)
            if text is None:
                continue
            try:
                values = _numbers(text)
            except ValueError:
                values = [math.nan]
            if not values or not all(math.isfinite(x) for x in values):
                problems.add(
                    f"{_owner(root, element)} <{element.tag} {key}> is {text!r}, expected a "
                    "finite number"
                )


def _owner(root: Element, element: Element) -> str:
    """``link 'l1'`` or ``joint 'j1'``: the link or joint an element lies in."""
    for top in root:
        if top is element or any(e is element for e in top.iter()):
            return f"{top.tag} '{top.get('name', '?')}'"
    return "<robot>"


def _yourdfpy_robot(raw: bytes, problems: Problems) -> Any:
    import yourdfpy

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            urdf = yourdfpy.URDF.load(
                io.BytesIO(raw),
                build_scene_graph=False,
                build_collision_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
    except Exception as exc:  # yourdfpy raises what its parser meets
        problems.add(f"yourdfpy could not read it ({type(exc).__name__}: {exc})")
        problems.raise_if_any()
    return urdf.robot


def _check_links(robot: Any, problems: Problems) -> None:
    if not robot.links:
        problems.add("no <link> element")
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        if inertial.mass is not None and inertial.mass < 0.0:
            problems.add(f"link '{link.name}' has mass {inertial.mass} [kg], expected >= 0")


def _check_inertial_elements(root: Element, problems: Problems) -> None:
    """A ``<inertial>`` without ``<mass value>`` or one of the six inertia values."""
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is None or mass.get("value") is None:
            problems.add(f"link '{link.get('name')}' <inertial> has no mass value")
        inertia = inertial.find("inertia")
        for key in _NUMERIC["inertia"]:
            if inertia is None or inertia.get(key) is None:
                problems.add(f"link '{link.get('name')}' <inertial> has no inertia {key}")


def _check_joints(robot: Any, info: UrdfInfo, problems: Problems) -> None:
    """Every joint's type, links, dynamics, limits and mimic; the tree; the meshes listed."""
    links = {link.name for link in robot.links}
    for joint in robot.joints:
        _check_joint(joint, links, info, problems)
    roots = links - {joint.child for joint in robot.joints}
    if links and len(roots) != 1:
        problems.add(f"expected one root link, found {len(roots)}: {sorted(roots)}")
    for label in ("effort", "velocity"):
        names = [name for name, keys in info.no_limit.items() if label in keys]
        if names:
            info.warnings.append(unlimited_warning(info.path, label, names))
    for link in robot.links:
        for role, items in (("visual", link.visuals), ("collision", link.collisions)):
            for item in items:
                mesh = item.geometry.mesh if item.geometry is not None else None
                if mesh is not None:
                    info.meshes.append(MeshRef(link.name, role, str(mesh.filename)))


def _check_joint(joint: Any, links: set[str], info: UrdfInfo, problems: Problems) -> None:
    """One joint: its type, its links, its dynamics, then (if it moves) limits and mimic."""
    name, jtype = joint.name, joint.type
    if jtype not in SUPPORTED_JOINTS:
        problems.add(
            f"joint '{name}' has type '{jtype}'; supported: {', '.join(SUPPORTED_JOINTS)} "
            "(a fixed-base arm)"
        )
        return
    for role, link in (("parent", joint.parent), ("child", joint.child)):
        if link not in links:
            problems.add(f"joint '{name}' names {role} link '{link}', which does not exist")
    for key in ("damping", "friction"):
        value = getattr(joint.dynamics, key, None) if joint.dynamics is not None else None
        if value is not None and float(value) < 0.0:
            problems.add(
                f"joint '{name}' <dynamics {key}> is '{float(value):g}', expected a finite "
                "number >= 0"
            )
    if jtype == "fixed":
        return
    info.joint_types[name] = jtype
    if not _check_limit(name, jtype, joint.limit, info, problems):
        return
    if joint.mimic is not None:
        info.mimic[name] = joint.mimic.joint
        info.mimic_affine[name] = (
            float(joint.mimic.multiplier if joint.mimic.multiplier is not None else 1.0),
            float(joint.mimic.offset if joint.mimic.offset is not None else 0.0),
        )


def _check_limit(name: str, jtype: str, limit: Any, info: UrdfInfo, problems: Problems) -> bool:
    """A moving joint's ``<limit>``; the missing effort and velocity noted. False: none where needed."""
    either = ' or declare it type="continuous"' if jtype == "revolute" else ""
    if limit is None and jtype != "continuous":
        problems.add(
            f"{jtype} joint '{name}' has no <limit> element: add "
            '<limit lower="..." upper="..." effort="..." velocity="..."/>' + either
        )
        return False
    if jtype != "continuous" and (limit.lower is None or limit.upper is None):
        problems.add(
            f"{jtype} joint '{name}' has a <limit> without lower/upper (it would be read "
            'as locked at 0): add lower="..." upper="..." [rad or m]' + either
        )
    for key in ("effort", "velocity"):
        if limit is None or getattr(limit, key) is None:
            info.no_limit.setdefault(name, set()).add(key)
    return True
