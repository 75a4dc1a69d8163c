"""Continuous joints as angles: one coordinate per joint, the error taken the short way.

Pinocchio models a continuous (unbounded revolute) joint with ``nq = 2``
coordinates ``(cos theta, sin theta)`` and ``nv = 1``. Its motion subspace,
and therefore ``M``, ``C`` and ``G``, are those of a revolute joint about the
same axis at the angle ``theta``. :func:`angle_model` replaces each such
joint by that revolute joint with no position limits, so that ``q`` is an
angle everywhere (references, limits, metrics, replay, result files) and
``nq == nv``; the only place where the topology of the circle matters is the
tracking error, which :func:`wrap_error` takes the short way across
``+-pi``: it equals ``pin.difference`` on the original model.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

_AXES = {"JointModelRUBX": pin.JointModelRX, "JointModelRUBY": pin.JointModelRY}
_AXES["JointModelRUBZ"] = pin.JointModelRZ
_UNALIGNED = "JointModelRevoluteUnboundedUnaligned"


def is_unbounded(joint: pin.JointModel) -> bool:
    """Whether ``joint`` is one of Pinocchio's continuous revolute joints."""
    return str(joint.shortname()) in _AXES or str(joint.shortname()) == _UNALIGNED


def _revolute(joint: pin.JointModel) -> pin.JointModel:
    name = str(joint.shortname())
    if name in _AXES:
        return pin.JointModel(_AXES[name]())
    # The unaligned joint does not expose its axis: read it from its motion subspace.
    jdata = joint.createData()
    joint.calc(jdata, np.array([1.0, 0.0]))
    axis = np.asarray(jdata.S).reshape(6, -1)[3:6, 0]
    return pin.JointModel(pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)))


def angle_model(model: pin.Model) -> tuple[pin.Model, list[str]]:
    """``model`` with each continuous joint replaced by an unlimited revolute one.

    Joint, body and frame indices, placements, inertias, limits and joint
    effects (damping, friction, armature) are kept, so a geometry model built
    on ``model`` is valid on the result.

    Returns:
        ``(model, names)``: the new model (``model`` itself if it has no
        continuous joint) and the names of the joints replaced.
    """
    unbounded = [i for i in range(1, model.njoints) if is_unbounded(model.joints[i])]
    if not unbounded:
        return model, []
    out = pin.Model()
    out.name = model.name
    for i in range(1, model.njoints):
        joint = model.joints[i]
        iq, iv, nq, nv = joint.idx_q, joint.idx_v, joint.nq, joint.nv
        vs, qs = slice(iv, iv + nv), slice(iq, iq + nq)
        if i in unbounded:
            new = _revolute(joint)
            lower, upper = np.array([-math.inf]), np.array([math.inf])
        else:
            new = joint
            lower = np.array(model.lowerPositionLimit[qs])
            upper = np.array(model.upperPositionLimit[qs])
        j = out.addJoint(
            int(model.parents[i]),
            new,
            model.jointPlacements[i],
            model.names[i],
            np.array(model.effortLimit[vs]),
            np.array(model.velocityLimit[vs]),
            lower,
            upper,
        )
        out.appendBodyToJoint(j, model.inertias[i], pin.SE3.Identity())
    for name in ("damping", "friction", "armature", "rotorInertia", "rotorGearRatio"):
        setattr(out, name, np.array(getattr(model, name), dtype=float))
    for frame in list(model.frames)[1:]:
        out.addFrame(pin.Frame(frame), False)  # the inertias are already in the bodies
    out.gravity = pin.Motion(model.gravity)
    return out, [str(model.names[i]) for i in unbounded]


def wrap_error(e: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``e`` with the entries of ``mask`` wrapped into ``[-pi, pi)`` [rad] (the short way).

    Args:
        e: Errors ``q - q_ref``, shape (..., nv) [rad or m].
        mask: Which joints are continuous, shape (nv,) of bool.
    """
    if not np.any(mask):
        return e
    out = np.array(e, dtype=float, copy=True)
    out[..., mask] = np.mod(out[..., mask] + math.pi, 2.0 * math.pi) - math.pi
    return out


def nearest_winding(q_ref: np.ndarray, q: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``q_ref`` moved by whole turns, on continuous joints, to lie within ``pi`` of ``q``.

    Then ``q - result`` is the wrapped error, so a control law that computes
    ``q - q_ref`` takes the short way without knowing the joints' type.
    """
    return q - wrap_error(q - q_ref, mask)
