"""The geometry a replay draws: the robot's visual meshes, or stand-ins where they fail.

Only the replay reads meshes. Each visual mesh of the URDF is looked up by
:data:`~stsmc_pin.models.urdf.MESH_RULE` and checked by
:func:`stsmc_pin.meshes.check_mesh` (inside the robot's folders, a real
mesh, safe textures). A mesh that is not found, cannot be read, or is of a
format the replay does not draw is replaced, with one warning naming them
all, by the link's collision geometry when that is drawable, else by a
small sphere at the visual's origin. A mesh that resolves outside the
robot's folders, or whose content is not its format, is still refused: it
may be someone else's file under a mesh's name.

An MJCF robot is drawn with a sphere at each joint (its meshes are not
read).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.etree.ElementTree import Element, SubElement, tostring

import numpy as np
import pinocchio as pin

from stsmc_pin.errors import RobotModelError
from stsmc_pin.meshes import MESH_SUFFIXES, check_mesh, parse_xml
from stsmc_pin.models.continuous import angle_model
from stsmc_pin.models.problems import warn_once
from stsmc_pin.models.urdf import MESH_RULE, resolve_mesh
from stsmc_pin.visual import visual_geometry as read_visuals

if TYPE_CHECKING:
    from stsmc_pin.robot import RobotModel

#: Radius of the sphere drawn for a link whose meshes cannot be drawn [m].
STAND_IN_RADIUS = 0.03


class _Meshes:
    """Resolves and checks mesh references; remembers the failures."""

    def __init__(self, robot: RobotModel) -> None:
        self.where = f"{'xacro' if robot.source.kind == 'xacro' else 'URDF'} {robot.urdf_path}"
        self.model_dir = robot.urdf_path.parent
        self.dirs = list(robot.package_dirs)
        self.roots = [self.model_dir, *(Path(d) for d in robot.mesh_roots)]
        self.failed: list[str] = []

    def check(self, filename: str, record: bool) -> Path | None:
        """The real path of a drawable mesh, or None (recorded) if missing or unreadable."""
        path, package_root = resolve_mesh(filename, self.model_dir, self.dirs)
        reason = ""
        if path is None:
            reason = "not found"
        elif path.suffix.lower() not in MESH_SUFFIXES:
            reason = f"format '{path.suffix}' not drawn"
        else:
            allowed = self.roots if package_root is None else [*self.roots, package_root]
            try:
                path.open("rb").close()
            except OSError as exc:
                reason = f"cannot be read ({exc.strerror or exc})"
            else:
                return check_mesh(path, filename, allowed, self.where)
        if record:
            self.failed.append(f"'{filename}' ({reason})")
        return None


def _drawable(geometry: Element, meshes: _Meshes) -> bool:
    """Whether a ``<geometry>`` can be drawn (a primitive, or a mesh that checks)."""
    mesh = geometry.find("mesh")
    if mesh is None:
        return len(geometry) > 0
    real = meshes.check(mesh.get("filename", ""), record=False)
    if real is not None:
        mesh.set("filename", str(real))
    return real is not None


def drawable_urdf(robot: RobotModel) -> tuple[str, list[str]]:
    """The robot's URDF text with every visual mesh checked, resolved or replaced.

    Returns:
        ``(urdf_text, failures)``: mesh filenames are the real paths checked
        (so Pinocchio loads exactly those), and ``failures`` names each mesh
        replaced and why.

    Raises:
        RobotModelError: A mesh outside the robot's folders, or a file that
            is not the mesh format its name says (see :mod:`stsmc_pin.meshes`).
    """
    root = parse_xml(robot.urdf_xml.encode("utf-8"), f"URDF {robot.urdf_path}")
    meshes = _Meshes(robot)
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            geometry = visual.find("geometry")
            mesh = geometry.find("mesh") if geometry is not None else None
            if geometry is None or mesh is None:
                continue
            real = meshes.check(mesh.get("filename", ""), record=True)
            if real is not None:
                mesh.set("filename", str(real))
                continue
            visual.remove(geometry)
            stand_in = next(
                (
                    c.find("geometry")
                    for c in link.findall("collision")
                    if c.find("geometry") is not None and _drawable(c.find("geometry"), meshes)  # type: ignore[arg-type]
                ),
                None,
            )
            if stand_in is None:
                stand_in = Element("geometry")
                SubElement(stand_in, "sphere", {"radius": str(STAND_IN_RADIUS)})
            visual.append(stand_in)
    return tostring(root, encoding="unicode"), meshes.failed


def missing_meshes_warning(robot: RobotModel, failures: Sequence[str]) -> str:
    """The one warning naming every mesh drawn as a stand-in."""
    shown = ", ".join(failures[:10]) + (
        f" and {len(failures) - 10} more" if len(failures) > 10 else ""
    )
    return (
        f"{robot.urdf_path}: {len(failures)} mesh{'es' if len(failures) > 1 else ''} drawn as the "
        f"collision shape or a sphere: {shown}. Mesh lookup: {MESH_RULE}"
    )


def visual_geometry(robot: RobotModel, lock: Any) -> pin.GeometryModel:
    """The visual geometry placed on ``robot``'s (reduced) model; warns once for stand-ins.

    The meshes are not loaded (:mod:`stsmc_pin.visual` reads their files,
    scales and placements).

    Args:
        robot: The arm.
        lock: ``lock(full) -> (joint ids, q)`` for ``pin.buildReducedModel``.
    """
    if not robot.urdf_xml:
        return _joint_spheres(robot)
    xml, failures = drawable_urdf(robot)
    try:
        full, _ = angle_model(pin.buildModelFromXML(xml))
        # The meshes' files, scales, colours and placements, not their triangles:
        # Pinocchio's builder would parse every mesh into an unused collision structure.
        geom = read_visuals(full, parse_xml(xml.encode("utf-8"), f"URDF {robot.urdf_path}"), Path)
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(
            f"URDF {robot.urdf_path}: Pinocchio could not build the visual model ({exc})"
        ) from None
    if failures:
        warn_once(missing_meshes_warning(robot, failures))
    if robot.source.locked_joints:
        _, geom = pin.buildReducedModel(full, geom, *lock(full))
    return geom


def _joint_spheres(robot: RobotModel) -> pin.GeometryModel:
    """A sphere on each moving joint: the stand-in drawing of a model with no URDF."""
    import coal

    geom = pin.GeometryModel()
    for j in range(1, robot.model.njoints):
        shape = coal.Sphere(STAND_IN_RADIUS * 1.5)
        obj = pin.GeometryObject(f"joint_{robot.model.names[j]}", j, pin.SE3.Identity(), shape)
        obj.meshColor = np.array([0.6, 0.6, 0.7, 1.0])
        geom.addGeometryObject(obj)
    return geom
