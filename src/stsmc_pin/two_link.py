"""The paper's planar 2-link arm, generated as a URDF with yourdfpy.

Point masses ``m1``, ``m2`` sit at the tips of massless links of lengths
``r1``, ``r2``. ``q1`` is measured from the horizontal, ``q2`` relative to link
1. Both joints turn about ``-y`` so that, with URDF gravity along ``-z``,
Pinocchio reproduces the closed form of the paper (corrected):
``g1 = (m1 + m2) r1 g cos q1 + g2`` and ``g2 = m2 r2 g cos(q1 + q2)``.

The packaged ``urdf/two_link.urdf`` is exactly :func:`two_link_urdf_string`
with the default arguments (a test checks it).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # yourdfpy (and trimesh) load slowly: import it only to generate
    import yourdfpy

from stsmc_pin.errors import ParameterError

#: Paper values: masses [kg], link lengths [m] and gravity [m/s^2].
PAPER_M1 = 10.0
PAPER_M2 = 1.0
PAPER_R1 = 1.0
PAPER_R2 = 1.0
PAPER_GRAVITY = 9.8

# Inertia of each point mass [kg m^2]: nonzero so every tool accepts the file,
# small enough that the closed form holds to round-off.
_POINT_INERTIA = 1e-12
_LINK_RADIUS = 0.03  # [m], visual only
_MASS_RADIUS = 0.08  # [m], visual only


def _translation(x: float, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _along_x(length: float) -> np.ndarray:
    """Pose of a z-axis cylinder laid along +x, from 0 to ``length``."""
    T = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0, 0, 0, 1]])
    T[0, 3] = length / 2.0
    return T


def _arm_link(
    name: str, mass: float, length: float, colors: dict[str, yourdfpy.Material]
) -> yourdfpy.Link:
    import yourdfpy

    inertial = yourdfpy.Inertial(
        origin=_translation(length), mass=mass, inertia=np.eye(3) * _POINT_INERTIA
    )
    visuals = [
        yourdfpy.Visual(
            name=f"{name}_rod",
            origin=_along_x(length),
            geometry=yourdfpy.Geometry(
                cylinder=yourdfpy.Cylinder(radius=_LINK_RADIUS, length=length)
            ),
            material=colors["rod"],
        ),
        yourdfpy.Visual(
            name=f"{name}_mass",
            origin=_translation(length),
            geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=_MASS_RADIUS)),
            material=colors["mass"],
        ),
    ]
    return yourdfpy.Link(name=name, inertial=inertial, visuals=visuals)


def two_link_urdf(
    m1: float = PAPER_M1,
    m2: float = PAPER_M2,
    r1: float = PAPER_R1,
    r2: float = PAPER_R2,
    effort_limit: float = 1000.0,
    velocity_limit: float = 50.0,
) -> yourdfpy.URDF:
    """Build the paper's 2-link arm as a yourdfpy URDF.

    Args:
        m1: Mass at the tip of link 1 [kg].
        m2: Mass at the tip of link 2 [kg].
        r1: Length of link 1 [m].
        r2: Length of link 2 [m].
        effort_limit: Torque limit written for both joints [N m].
        velocity_limit: Velocity limit written for both joints [rad/s].

    Returns:
        The URDF object (write it with :func:`write_two_link_urdf`).

    Raises:
        ParameterError: If a mass, length or limit is not a positive finite
            number (a ``ValueError``).
    """
    import yourdfpy

    _check_positive(
        m1=m1, m2=m2, r1=r1, r2=r2, effort_limit=effort_limit, velocity_limit=velocity_limit
    )
    colors = _materials()
    links = [_base_link(colors), _arm_link("link1", m1, r1, colors)]
    links.append(_arm_link("link2", m2, r2, colors))
    limit = yourdfpy.Limit(effort=effort_limit, velocity=velocity_limit, lower=-np.pi, upper=np.pi)
    joints = [
        _joint("joint1", "base_link", "link1", np.eye(4), limit),
        _joint("joint2", "link1", "link2", _translation(r1), limit),
    ]
    robot = yourdfpy.Robot(
        name="two_link", links=links, joints=joints, materials=list(colors.values())
    )
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def _check_positive(**params: float) -> None:
    """Raise ParameterError naming the first value that is not a positive finite number."""
    for name, value in params.items():
        if not (np.isfinite(value) and value > 0.0):
            raise ParameterError(
                f"two_link_urdf: {name} must be a positive finite number, got {value!r}"
            )


def _materials() -> dict[str, yourdfpy.Material]:
    """The arm's colours: rods, masses and the base pivot."""
    import yourdfpy

    rgba = {
        "rod": (0.6, 0.6, 0.65, 1.0),
        "mass": (0.85, 0.3, 0.1, 1.0),
        "base": (0.2, 0.2, 0.2, 1.0),
    }
    return {
        name: yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(color)))
        for name, color in rgba.items()
    }


def _base_link(colors: dict[str, yourdfpy.Material]) -> yourdfpy.Link:
    """The fixed base: no mass, a sphere at the first joint."""
    import yourdfpy

    pivot = yourdfpy.Visual(
        name="base_pivot",
        origin=np.eye(4),
        geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=0.05)),
        material=colors["base"],
    )
    return yourdfpy.Link(name="base_link", visuals=[pivot])


def _joint(
    name: str, parent: str, child: str, origin: np.ndarray, limit: yourdfpy.Limit
) -> yourdfpy.Joint:
    """A revolute joint about ``-y`` (see the module docstring)."""
    import yourdfpy

    return yourdfpy.Joint(
        name=name,
        type="revolute",
        parent=parent,
        child=child,
        origin=origin,
        axis=np.array([0.0, -1.0, 0.0]),
        limit=limit,
    )


def two_link_urdf_string(**kwargs: float) -> str:
    """The 2-link URDF as XML text; keyword arguments as :func:`two_link_urdf`."""
    root = ET.fromstring(two_link_urdf(**kwargs).write_xml_string())
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_two_link_urdf(path: str | Path, **kwargs: float) -> Path:
    """Write the 2-link URDF to ``path``; keyword arguments as :func:`two_link_urdf`.

    Returns:
        The path written.
    """
    path = Path(path)
    path.write_text(two_link_urdf_string(**kwargs), encoding="utf-8")
    return path
