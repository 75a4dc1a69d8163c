"""Read an MJCF (MuJoCo XML) arm: Pinocchio's model, MuJoCo's limits and joint effects.

``pin.buildModelFromMJCF`` builds the kinematic tree and the inertias, with
the joints' ``range`` as position limits. What it leaves out, MuJoCo's
compiler gives once it has applied the default classes: each joint's
effort limit from the actuator that drives it (its ``forcerange`` when
force-limited, else ``ctrlrange`` times ``gear`` for a motor), its
``damping``, ``armature`` and ``frictionloss`` (kept for the plant, as a
URDF's ``<dynamics>``), and the joint equality constraints that couple one
joint to another (a gripper's fingers, to lock like URDF mimic joints).

MuJoCo compiles the whole file, meshes included (it may compute inertias
from them): an MJCF needs its assets where it says. Install the extra:
``pip install "stsmc_pin[mujoco]"``.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from stsmc_pin.errors import MissingDependencyError, RobotModelError, one_line
from stsmc_pin.meshes import parse_xml
from stsmc_pin.models.problems import Problems, unlimited_warning
from stsmc_pin.models.urdf import read_model_bytes

#: MuJoCo's joint types: 0 free, 1 ball, 2 slide, 3 hinge.
_HINGE, _SLIDE = 3, 2
#: MuJoCo's transmission type of an actuator that drives one joint.
_TRN_JOINT = 0
#: MuJoCo's equality type coupling two joints.
_EQ_JOINT = 2


@dataclass
class MjcfInfo:
    """An MJCF arm, read.

    Attributes:
        model: Pinocchio's model, with effort limits, damping, friction and
            armature from MuJoCo.
        path: The file.
        coupled: Joint -> the joint an equality constraint makes it follow.
        warnings: Statements about the file that do not stop it.
        files: The file -> its SHA-256.
    """

    model: pin.Model
    path: Path
    coupled: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)


def _mujoco_model(path: Path) -> object:
    try:
        import mujoco
    except ImportError:
        raise MissingDependencyError(
            f'MJCF {path}: reading an MJCF needs MuJoCo: pip install "stsmc_pin[mujoco]"'
        ) from None
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise RobotModelError(
            f"MJCF {path}: MuJoCo cannot compile it ({one_line(str(exc))})"
        ) from None


def read_mjcf(path: Path) -> MjcfInfo:
    """Read an MJCF file into a Pinocchio model with MuJoCo's limits and joint effects.

    Raises:
        ModelProblemsError: Every problem at once: a free or ball joint, a
            joint Pinocchio and MuJoCo do not both know.
        RobotModelError: A missing or unsafe file (DOCTYPE), a file MuJoCo
            or Pinocchio cannot read.
        MissingDependencyError: MuJoCo is not installed.
    """
    raw = read_model_bytes(path, "MJCF")
    root = parse_xml(raw, f"MJCF {path}")
    if root.tag != "mujoco":
        raise RobotModelError(f"MJCF {path}: root element is <{root.tag}>, expected <mujoco>")
    mj = _mujoco_model(path)
    try:
        model = pin.buildModelFromMJCF(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(
            f"MJCF {path}: Pinocchio cannot build a model ({one_line(str(exc))})"
        ) from None
    problems = Problems(f"MJCF {path}")
    info = MjcfInfo(model=model, path=path, files={str(path): hashlib.sha256(raw).hexdigest()})
    effects = _joint_effects(mj, model, problems)
    info.coupled = _coupled_joints(mj)
    problems.raise_if_any()
    model.effortLimit = _actuator_efforts(mj, model)
    for name, values in effects.items():
        setattr(model, name, values)
    names = list(model.names)[1:]
    for label, values in (("effort", model.effortLimit), ("velocity", model.velocityLimit)):
        missing = [
            n for n, x in zip(names, np.asarray(values), strict=True) if not math.isfinite(x)
        ]
        if missing:
            info.warnings.append(unlimited_warning(path, label, missing))
    return info


def _joint_effects(mj: Any, model: pin.Model, problems: Problems) -> dict[str, np.ndarray]:
    """MuJoCo's damping, friction loss and armature per joint; other joint types are problems."""
    effects = {name: np.zeros(model.nv) for name in ("damping", "friction", "armature")}
    for j in range(mj.njnt):
        name = mj.joint(j).name
        jtype = int(mj.jnt_type[j])
        if jtype not in (_HINGE, _SLIDE):
            kind = {0: "free", 1: "ball"}.get(jtype, str(jtype))
            problems.add(f"joint '{name or j}' is a {kind} joint; only hinge and slide joints")
            continue
        if not model.existJointName(name):
            problems.add(
                f"joint '{name or j}' is not in Pinocchio's model (give every joint a name)"
            )
            continue
        iv = model.joints[model.getJointId(name)].idx_v
        dof = int(mj.jnt_dofadr[j])
        effects["damping"][iv] = mj.dof_damping[dof]
        effects["friction"][iv] = mj.dof_frictionloss[dof]
        effects["armature"][iv] = mj.dof_armature[dof]
    return effects


def _actuator_efforts(mj: Any, model: pin.Model) -> np.ndarray:
    """Each joint's torque bound [N m] from the actuators driving it (inf without one)."""
    effort = np.full(model.nv, math.inf)
    for a in range(mj.nu):
        if int(mj.actuator_trntype[a]) != _TRN_JOINT:
            continue
        joint = mj.joint(int(mj.actuator_trnid[a, 0])).name
        if not model.existJointName(joint):
            continue
        limit = _actuator_limit(mj, a)
        if limit is not None:
            iv = model.joints[model.getJointId(joint)].idx_v
            effort[iv] = min(effort[iv], limit)
    return effort


def _coupled_joints(mj: Any) -> dict[str, str]:
    """Joint equality constraints: follower to the joint it follows."""
    coupled: dict[str, str] = {}
    for e in range(mj.neq):
        if int(mj.eq_type[e]) == _EQ_JOINT and int(mj.eq_obj2id[e]) >= 0:
            coupled[mj.joint(int(mj.eq_obj1id[e])).name] = mj.joint(int(mj.eq_obj2id[e])).name
    return coupled


def _actuator_limit(mj: object, a: int) -> float | None:
    """The largest joint torque actuator ``a`` exerts [N m], or None if unlimited.

    ``forcerange`` when the actuator is force-limited; else for a motor
    (no bias, constant gain) ``ctrlrange`` times gain times ``gear``. The
    smaller side of an asymmetric range is taken (what both directions reach).
    """
    gear = abs(float(mj.actuator_gear[a, 0])) or 1.0  # type: ignore[attr-defined]
    if bool(mj.actuator_forcelimited[a]):  # type: ignore[attr-defined]
        lo, hi = mj.actuator_forcerange[a]  # type: ignore[attr-defined]
        return float(min(abs(lo), abs(hi))) * gear
    motor = int(mj.actuator_biastype[a]) == 0 and int(mj.actuator_gaintype[a]) == 0  # type: ignore[attr-defined]
    if motor and bool(mj.actuator_ctrllimited[a]):  # type: ignore[attr-defined]
        lo, hi = mj.actuator_ctrlrange[a]  # type: ignore[attr-defined]
        gain = abs(float(mj.actuator_gainprm[a, 0]))  # type: ignore[attr-defined]
        return float(min(abs(lo), abs(hi))) * gain * gear
    return None
