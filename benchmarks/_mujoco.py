"""The same URDF in MuJoCo, for the peer comparison (needs the ``bench`` extra).

The model is the package's :func:`stsmc_pin.mujoco_plant.mujoco_model`
without damping or armature, so MuJoCo and the Pinocchio plant integrate the
same dynamics (``<dynamics>`` removed, locked joints fixed, no geometry, no
constraints); the integrator is RK4 with one step per sample.
"""

from __future__ import annotations

import mujoco
import numpy as np

from stsmc_pin import RobotModel
from stsmc_pin.control import Controller
from stsmc_pin.mujoco_plant import mujoco_model as mujoco_model
from stsmc_pin.reference import Reference


def max_acceleration_gap(robot: RobotModel, model: mujoco.MjModel, seed: int = 0) -> float:
    """Largest |a_MuJoCo - a_Pinocchio| over a few random states: the models agree."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    gap = 0.0
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, robot.nv)
        v = rng.uniform(-1.0, 1.0, robot.nv)
        tau = rng.uniform(-5.0, 5.0, robot.nv)
        data.qpos[:] = q
        data.qvel[:] = v
        data.qfrc_applied[:] = tau
        mujoco.mj_forward(model, data)
        a = robot.aba(q, v, tau)
        gap = max(gap, float(np.max(np.abs(data.qacc - a))))
    return gap


def mujoco_closed_loop(
    model: mujoco.MjModel,
    controller: Controller,
    reference: Reference,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive MuJoCo with a package controller, one ``mj_step`` per sample.

    The loop does what the package's simulator does per sample, the way a
    careful MuJoCo user would write it: sample the reference, call the
    controller on the current state, apply the torque as ``qfrc_applied``,
    log q, v and tau into preallocated arrays, step.

    Returns:
        Logged q, v (sample grid, N + 1 rows) and tau (N rows).
    """
    dt = controller.dt
    n = round(duration / dt)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    data.qvel[:] = v0
    qpos, qvel, qfrc = data.qpos, data.qvel, data.qfrc_applied
    q_log = np.empty((n + 1, model.nv))
    v_log = np.empty((n + 1, model.nv))
    tau_log = np.empty((n, model.nv))
    step, sample, mj_step = controller.step, reference.sample, mujoco.mj_step
    controller.reset()
    for k in range(n):
        t = k * dt
        q_ref, v_ref, a_ref = sample(t)
        tau = step(t, qpos, qvel, q_ref, v_ref, a_ref)
        q_log[k] = qpos
        v_log[k] = qvel
        tau_log[k] = tau
        qfrc[:] = tau
        mj_step(model, data)
    q_log[n] = qpos
    v_log[n] = qvel
    return q_log, v_log, tau_log
