"""A URDF's visual geometry for display, built without loading its meshes.

Pinocchio's ``buildGeomFromUrdf`` loads every mesh file into a collision
structure (a bounding-volume tree), which a replay never uses: the viewer
reads the mesh files themselves and needs only each geometry's file, scale,
colour and placement. :func:`visual_geometry` reads those from the URDF and
places each ``<visual>`` on its link's frame of the model, as Pinocchio
does: the same names (``<link>_<index>``), parent joints and frames,
placements, mesh paths, scales and colours; primitives (box, cylinder,
sphere) get their coal shapes. A mesh gets an empty placeholder instead of
its triangles, so the geometry is for display only (no collision or
distance queries). For the Panda's eleven COLLADA meshes this is the
difference between parsing some 10 MB of XML and reading a 20 kB URDF.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from xml.etree.ElementTree import Element

import coal
import numpy as np
import pinocchio as pin

from stsmc_pin.errors import RobotModelError

#: Colour of a visual without a material (Pinocchio's default) [rgba].
DEFAULT_COLOR = (0.9, 0.9, 0.9, 1.0)

MeshResolver = Callable[[str], Path | None]
"""Maps a mesh reference as written in the URDF to the file it names (None: not found)."""


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        raise RobotModelError(f"{what}: expected {n} numbers, got {text!r}") from None
    if len(values) != n:
        raise RobotModelError(f"{what}: expected {n} numbers, got {text!r}")
    return np.array(values, dtype=float)


def _origin(visual: Element, what: str) -> pin.SE3:
    origin = visual.find("origin")
    if origin is None:
        return pin.SE3.Identity()
    xyz = _floats(origin.get("xyz"), 3, (0.0, 0.0, 0.0), f"{what} origin xyz")
    rpy = _floats(origin.get("rpy"), 3, (0.0, 0.0, 0.0), f"{what} origin rpy")
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


def _colors(root: Element) -> dict[str, np.ndarray]:
    """Named materials' colours: the robot-level ones, then the first definition in a visual.

    A visual may define a named material that later visuals use by name alone.
    """
    colors: dict[str, np.ndarray] = {}
    for material in [*root.findall("material"), *root.findall("link/visual/material")]:
        if material.get("name") in colors:
            continue
        color = material.find("color")
        if material.get("name") and color is not None:
            colors[str(material.get("name"))] = _floats(
                color.get("rgba"), 4, DEFAULT_COLOR, f"material {material.get('name')}"
            )
    return colors


def _color(visual: Element, named: dict[str, np.ndarray], what: str) -> np.ndarray | None:
    material = visual.find("material")
    if material is None:
        return None
    color = material.find("color")
    if color is not None:
        rgba = _floats(color.get("rgba"), 4, DEFAULT_COLOR, f"{what} material")
    elif material.get("name") in named:
        rgba = named[str(material.get("name"))]
    else:
        return None
    return rgba.astype(np.float32).astype(float)  # URDF colours are single precision


def _geometry(visual: Element, resolve: MeshResolver, what: str) -> tuple[object, str, np.ndarray]:
    """``(coal geometry, mesh path, mesh scale)`` of one ``<visual>``."""
    shape = visual.find("geometry")
    element = None if shape is None else next(iter(shape), None)
    if element is None:
        raise RobotModelError(f"{what}: <visual> without a geometry")
    one = np.ones(3)
    if element.tag == "mesh":
        name = element.get("filename", "")
        path = resolve(name)
        if path is None:
            raise RobotModelError(f"{what}: mesh '{name}' not found")
        scale = _floats(element.get("scale"), 3, (1.0, 1.0, 1.0), f"{what} mesh scale")
        return coal.BVHModelOBBRSS(), str(path), scale
    if element.tag == "box":
        size = _floats(element.get("size"), 3, (0.0, 0.0, 0.0), f"{what} box size")
        return coal.Box(*size), "BOX", one
    if element.tag == "cylinder":
        radius = float(_floats(element.get("radius"), 1, (0.0,), f"{what} cylinder radius")[0])
        length = float(_floats(element.get("length"), 1, (0.0,), f"{what} cylinder length")[0])
        return coal.Cylinder(radius, length), "CYLINDER", one
    if element.tag == "sphere":
        radius = float(_floats(element.get("radius"), 1, (0.0,), f"{what} sphere radius")[0])
        return coal.Sphere(radius), "SPHERE", one
    raise RobotModelError(f"{what}: visual geometry <{element.tag}> is not supported")


def visual_geometry(model: pin.Model, root: Element, resolve: MeshResolver) -> pin.GeometryModel:
    """Every ``<visual>`` of the URDF ``root``, placed on ``model`` (built from that URDF).

    Args:
        model: The full model Pinocchio built from the URDF (one body frame per link).
        root: The URDF's ``<robot>`` element.
        resolve: Maps a mesh reference to its file.

    Returns:
        The visual geometry, in Pinocchio's order (links in the model's frame order).

    Raises:
        RobotModelError: A visual without a known geometry, a mesh not found,
            or malformed numbers (the message names the link).
    """
    links = {link.get("name"): link for link in root.findall("link")}
    named = _colors(root)
    geometry = pin.GeometryModel()
    for frame_id, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY or frame.name not in links:
            continue
        for index, visual in enumerate(links[frame.name].findall("visual")):
            what = f"link '{frame.name}'"
            shape, mesh_path, scale = _geometry(visual, resolve, what)
            obj = pin.GeometryObject(
                f"{frame.name}_{index}",
                frame.parentJoint,
                frame_id,
                frame.placement * _origin(visual, what),
                shape,
            )
            obj.meshPath = mesh_path
            obj.meshScale = scale
            color = _color(visual, named, what)
            obj.overrideMaterial = color is not None
            obj.meshColor = np.array(DEFAULT_COLOR) if color is None else color
            texture = visual.find("material/texture")
            if texture is not None and texture.get("filename"):
                found = resolve(str(texture.get("filename")))
                obj.meshTexturePath = "" if found is None else str(found)
            geometry.addGeometryObject(obj)
    return geometry
