"""A MuJoCo model of a robot's URDF, to drive with the package's controllers.

Needs the optional extra ``mujoco`` (``pip install "stsmc_pin[mujoco]"``).

MuJoCo loads URDF directly. Before handing it over, :func:`mujoco_model`
removes what it cannot or need not read: visual and collision geometry
(contacts are off, and MuJoCo cannot read the Collada meshes of the example
robots) and the URDF's ``<dynamics>`` (so that joint damping and armature
are exactly the ones given here, none by default); the locked joints become
fixed at 0 (where :class:`~stsmc_pin.robot.RobotModel` locks them: their
neutral position, inside their limits). Contacts, joint limits and every
other constraint are disabled. With no damping and armature its dynamics
are Pinocchio's to round-off (benchmarks/closed_loop.py checks it).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_array
from stsmc_pin.robot import RobotModel

INSTALL_HINT = 'MuJoCo is an optional extra: pip install "stsmc_pin[mujoco]"'


def _import_mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    return mujoco


def mujoco_model(
    robot: RobotModel,
    dt: float,
    *,
    damping: float | list[float] | np.ndarray = 0.0,
    armature: float | list[float] | np.ndarray = 0.0,
    integrator: str = "RK4",
) -> Any:
    """A constraint-free ``mujoco.MjModel`` of ``robot``'s URDF.

    Args:
        robot: The arm (its URDF file and locked joints).
        dt: MuJoCo time step [s].
        damping: Joint viscous damping, one value or one per joint, >= 0
            [N m s/rad].
        armature: Joint armature (rotor inertia reflected to the joint), one
            value or one per joint, >= 0 [kg m^2].
        integrator: A ``mujoco.mjtIntegrator`` name without its prefix:
            ``"RK4"``, ``"EULER"``, ``"IMPLICIT"`` or ``"IMPLICITFAST"``.

    Raises:
        ImportError: MuJoCo is not installed (the message says how).
        ParameterError: A negative or non-finite damping or armature, or a
            list of the wrong length (named).
        RuntimeError: MuJoCo's model has another number of joints.
    """
    mujoco = _import_mujoco()
    nv = robot.nv
    damp = joint_array(damping, nv, "damping", low=0.0)
    arm = joint_array(armature, nv, "armature", low=0.0)
    names = ("RK4", "EULER", "IMPLICIT", "IMPLICITFAST")
    if integrator not in names:
        raise ParameterError(f"integrator: expected one of {', '.join(names)}; got {integrator!r}")
    root = ET.fromstring(robot.urdf_text())
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    locked = set(robot.source.locked_joints)
    for joint in root.findall("joint"):
        for element in joint.findall("dynamics"):
            joint.remove(element)
        if joint.get("name") in locked:
            joint.set("type", "fixed")
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension,
        "compiler",
        {"discardvisual": "true", "fusestatic": "true", "balanceinertia": "false"},
    )
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    model.opt.timestep = dt
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) | int(
        mujoco.mjtDisableBit.mjDSBL_CONTACT
    )
    model.opt.gravity[:] = robot.model.gravity.linear
    if model.nv != nv:
        raise RuntimeError(f"MuJoCo model has nv = {model.nv}, Pinocchio {nv}")
    model.dof_damping[:] = damp
    model.dof_armature[:] = arm
    return model
