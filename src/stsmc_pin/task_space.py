"""Task space of a run: where a frame of the robot is, and how far from where it should be.

A task-space reference (:mod:`stsmc_pin.cartesian`) names a frame of the
model (e.g. the UR5's ``tool0``); its joint reference ``q_ref`` puts that
frame on the Cartesian path (within the IK tolerance), so the desired pose of
the frame at every sample is the forward kinematics of ``q_ref`` and the
achieved pose that of ``q``. This module needs Pinocchio only (not pink):
metrics, figures and the replay use it on any saved run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from stsmc_pin.errors import ParameterError
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel


def frame_names(model: pin.Model) -> list[str]:
    """Names of the model's frames, in model order, each once (``universe`` left out)."""
    return list(dict.fromkeys(f.name for f in model.frames if f.name != "universe"))


def frame_id(model: pin.Model, frame: str) -> int:
    """Index of the frame ``frame`` of ``model``.

    Raises:
        ParameterError: No such frame; the one-line message lists the frames.
    """
    if not isinstance(frame, str) or frame == "universe" or not model.existFrame(frame):
        raise ParameterError(
            f"frame: '{frame}' is not a frame of the model; frames: {', '.join(frame_names(model))}"
        )
    return int(model.getFrameId(frame))


def reference_frame(meta: Mapping[str, Any]) -> str | None:
    """The frame a run's reference is defined on (``meta["reference"]["frame"]``), or None."""
    record = meta.get("reference")
    frame = record.get("frame") if isinstance(record, Mapping) else None
    return frame if isinstance(frame, str) else None


def frame_poses(model: pin.Model, frame: str, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Placement of ``frame`` in the world at each configuration.

    Args:
        model: The robot's Pinocchio model.
        frame: A frame of the model.
        q: Configurations [rad or m], shape (N, nq).

    Returns:
        Positions [m], shape (N, 3), and rotation matrices, shape (N, 3, 3).

    Raises:
        ParameterError: Unknown frame.
    """
    fid = frame_id(model, frame)
    data = model.createData()
    rows = np.atleast_2d(q)
    p = np.empty((rows.shape[0], 3))
    rot = np.empty((rows.shape[0], 3, 3))
    for k, qk in enumerate(rows):
        pin.forwardKinematics(model, data, qk)
        placement = pin.updateFramePlacement(model, data, fid)
        p[k] = placement.translation
        rot[k] = placement.rotation
    return p, rot


def rotation_angles(r_desired: np.ndarray, r_actual: np.ndarray) -> np.ndarray:
    """Angle of the rotation from each desired to each actual orientation [rad], shape (N,).

    The angle of ``R_d^T R`` from its trace, with the arc-sine of its
    skew part near zero (where the arc-cosine of the trace loses digits).
    """
    rel = np.einsum("nji,njk->nik", r_desired, r_actual)
    cos = np.clip(0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    skew = 0.5 * np.stack(
        [rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]],
        axis=1,
    )
    sin = np.linalg.norm(skew, axis=1)
    return np.arctan2(sin, cos)


@dataclass(frozen=True)
class TaskErrors:
    """Task-space tracking errors of a frame along a run.

    Attributes:
        frame: The frame's name.
        p_ref: Desired positions (forward kinematics of ``q_ref``) [m], shape (N, 3).
        p: Achieved positions (of ``q``) [m], shape (N, 3).
        position: Position error ``p - p_ref`` in the world frame [m], shape (N, 3).
        orientation: Angle between the achieved and desired orientations [rad], shape (N,).
    """

    frame: str
    p_ref: np.ndarray
    p: np.ndarray
    position: np.ndarray
    orientation: np.ndarray

    @property
    def position_norm(self) -> np.ndarray:
        """Distance between the achieved and desired positions [m], shape (N,)."""
        return np.linalg.norm(self.position, axis=1)


def task_errors(model: pin.Model, frame: str, q: np.ndarray, q_ref: np.ndarray) -> TaskErrors:
    """Position and orientation errors of ``frame`` for logged ``q`` against ``q_ref``.

    Args:
        model: The robot's Pinocchio model.
        frame: A frame of the model.
        q: Achieved configurations [rad or m], shape (N, nq).
        q_ref: Reference configurations, same shape.

    Raises:
        ParameterError: Unknown frame, or ``q`` and ``q_ref`` of different shapes.
    """
    if np.shape(q) != np.shape(q_ref):
        raise ParameterError(f"q, q_ref: shapes differ ({np.shape(q)} and {np.shape(q_ref)})")
    p, rot = frame_poses(model, frame, q)
    p_ref, rot_ref = frame_poses(model, frame, q_ref)
    return TaskErrors(frame, p_ref, p, p - p_ref, rotation_angles(rot_ref, rot))


def result_task_errors(result: Result, robot: RobotModel | None = None) -> TaskErrors | None:
    """Task-space errors of a run whose reference names a frame; None for a joint-space one.

    Args:
        result: A logged run.
        robot: Its robot model; default: rebuilt from ``result.robot``.

    Raises:
        RobotModelError: The robot cannot be rebuilt.
        ParameterError: The recorded frame is not in the model.
    """
    frame = reference_frame(result.meta)
    if frame is None:
        return None
    model = (robot if robot is not None else RobotModel.from_source(result.robot)).model
    return task_errors(model, frame, result.q, result.q_ref)
