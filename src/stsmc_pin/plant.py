"""The simulated plant: forward dynamics ``a = f(q, v, tau)`` with joint effects.

A real arm loses torque in its joints and drives its links through geared
motors. The plant honours three joint effects, per joint:

- viscous damping ``d`` [N m s/rad or N s/m];
- Coulomb friction ``f`` [N m or N], smoothed as ``f tanh(v / v_s)`` with the
  velocity scale ``v_s`` (:data:`DEFAULT_FRICTION_VELOCITY`, 0.01 rad/s:
  at ``|v| = 3 v_s`` the friction is within 0.5 % of ``f``);
- armature ``I_a`` [kg m^2 or kg]: the rotor inertia reflected through the
  gear, added to the diagonal of ``M``.

so that the plant's equation of motion is::

    (M(q) + diag(I_a)) a + C(q, v) v + G(q) + d v + f tanh(v / v_s) = tau

The effects live in the Pinocchio model of a :class:`~stsmc_pin.robot.RobotModel`
(``model.damping``, ``model.friction``, ``model.armature``), set by
:meth:`~stsmc_pin.robot.RobotModel.with_joint_effects`; a model loaded from a
file is rigid and keeps the file's values (the URDF's ``<dynamics damping
friction>``) in ``file_joint_effects``. Pinocchio's CRBA, RNEA and ABA
honour the armature (checked against ``M + diag(I_a)`` in the tests), and
the robot's ``nle``, ``rnea`` and ``aba`` add the damping and friction. So a
controller whose model carries the effects sees them in its
``mass_matrix`` and ``nle`` with no change to its law, and a controller
whose model leaves them out (the configuration's default) does not know
them.

:func:`forward_dynamics` is the one function the simulator's integrator
calls per stage.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from stsmc_pin._jit import jit

if TYPE_CHECKING:
    from stsmc_pin.robot import RobotModel

#: Velocity scale ``v_s`` of the smoothed Coulomb friction ``f tanh(v / v_s)`` [rad/s or m/s].
DEFAULT_FRICTION_VELOCITY = 0.01
#: The joint effects, in the order of the configuration's ``[plant]`` keys.
JOINT_EFFECTS = ("damping", "friction", "armature")

ForwardDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``a = fd(q, v, tau)`` [rad/s^2]; ``a`` is a buffer overwritten by the next call."""


@jit
def joint_loss(
    v: np.ndarray, damping: np.ndarray, friction: np.ndarray, v_s: float, out: np.ndarray
) -> np.ndarray:
    """The torque the joints lose, ``d v + f tanh(v / v_s)``, into ``out`` [N m].

    Args:
        v: Joint velocities [rad/s].
        damping: Viscous damping ``d`` per joint [N m s/rad].
        friction: Coulomb friction ``f`` per joint [N m].
        v_s: Velocity scale of the smoothed friction [rad/s], > 0.
        out: Output buffer, shape (nv,).
    """
    for i in range(v.shape[0]):
        out[i] = damping[i] * v[i] + friction[i] * math.tanh(v[i] / v_s)
    return out


@jit
def _net_torque(
    tau: np.ndarray,
    v: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    v_s: float,
    out: np.ndarray,
) -> np.ndarray:
    """``tau - d v - f tanh(v / v_s)`` into ``out`` [N m]: what drives the links."""
    joint_loss(v, damping, friction, v_s, out)
    for i in range(v.shape[0]):
        out[i] = tau[i] - out[i]
    return out


def forward_dynamics(robot: RobotModel) -> ForwardDynamics:
    """The plant's forward dynamics ``a = fd(q, v, tau)`` on ``robot``'s own data.

    ABA (world convention, the same accelerations as the default local one to
    round-off and faster on 6-7 joint arms) on ``tau`` less the joint loss;
    the armature is in the model, so ABA honours it. A robot with no damping
    and no friction calls ABA directly: the same numbers as ``pin.aba``.

    Args:
        robot: The plant (its ``data`` buffer is used; build one function per
            plant and do not share the robot with another loop meanwhile).

    Returns:
        ``fd(q, v, tau) -> a`` [rad/s^2]; ``a`` is Pinocchio's buffer, valid
        until the next call.
    """
    model, data, world = robot.model, robot.data, pin.Convention.WORLD
    aba = pin.aba
    # Zero external forces: the same accelerations, bit for bit, through the
    # overload Boost.Python tries first (the other is matched on a second pass
    # over the arguments, which costs more than the forces' subtraction).
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    if not robot.dissipative:

        def fd_rigid(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
            return aba(model, data, q, v, tau, fext, world)

        return fd_rigid
    damping, friction, v_s = robot.damping, robot.friction, robot.friction_velocity
    u = np.empty(robot.nv)
    net = _net_torque

    def fd(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return aba(model, data, q, v, net(tau, v, damping, friction, v_s, u), fext, world)

    return fd
