"""A straightforward closed loop around Pinocchio, written for clarity, not speed.

This is what a user would write first: each sample computes a computed-torque
law from ``crba`` and ``nonLinearEffects``, holds the torque (zero-order
hold) and advances the plant by classic RK4 steps (one per sample unless
asked) whose four stages each call ``aba``. It is the yardstick of the benchmarks and the reference that
``tests/test_fast_loop.py`` compares the package's loop against. It lives in
``benchmarks/`` only: the package never imports it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stsmc_pin import RobotModel

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


class ReferenceComputedTorque:
    """Computed-torque PD, ``tau = M(q) (a_ref - Kd de - Kp e) + C(q, v) v + G(q)``.

    Same call as the package's controllers: ``step(t, q, v, q_ref, v_ref, a_ref)``.

    Args:
        robot: The controller's model.
        kp: Position gain [1/s^2].
        kd: Velocity gain [1/s].
    """

    def __init__(self, robot: RobotModel, kp: float = 100.0, kd: float = 20.0) -> None:
        self.robot = robot
        self.kp = kp
        self.kd = kd

    def reset(self) -> None:
        """No internal state."""

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> np.ndarray:
        """One sample: torque [N m] from the state and the reference."""
        model, data = self.robot.model, self.robot.data
        e = q - q_ref
        de = v - v_ref
        M = pin.crba(model, data, q).copy()
        nle = pin.nonLinearEffects(model, data, q, v).copy()
        return M @ (a_ref - self.kd * de - self.kp * e) + nle


def rk4_step(
    plant: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    h: float,
    t: float = 0.0,
    disturbance: Callable[[float], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One classic RK4 step of ``dq/dt = v, dv/dt = aba(q, v, tau + d(t))``, tau held, from time t [s]."""
    model, data = plant.model, plant.data

    def f(s: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = tau if disturbance is None else tau + disturbance(t + s)
        return v, pin.aba(model, data, q, v, u).copy()

    k1q, k1v = f(0.0, q, v)
    k2q, k2v = f(0.5 * h, q + 0.5 * h * k1q, v + 0.5 * h * k1v)
    k3q, k3v = f(0.5 * h, q + 0.5 * h * k2q, v + 0.5 * h * k2v)
    k4q, k4v = f(h, q + h * k3q, v + h * k3v)
    q_next = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    v_next = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return q_next, v_next


@dataclass
class ReferenceRun:
    """Logged arrays on the sample grid: t (N,), q, v, tau (N, nv)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray


def reference_closed_loop(
    plant: RobotModel,
    controller: ReferenceComputedTorque,
    reference: Reference,
    q0: np.ndarray,
    v0: np.ndarray,
    dt: float,
    duration: float,
    substeps: int = 1,
    disturbance: Callable[[float], np.ndarray] | None = None,
) -> ReferenceRun:
    """Simulate the sampled closed loop: ZOH torque, ``substeps`` RK4 steps per sample.

    Args:
        plant: The simulated robot (may differ from the controller's model).
        controller: Anything with ``step(t, q, v, q_ref, v_ref, a_ref) -> tau``.
        reference: ``t -> (q_ref, v_ref, a_ref)``.
        q0: Initial positions [rad].
        v0: Initial velocities [rad/s].
        dt: Sample period [s].
        duration: Simulated time [s].
        substeps: RK4 steps per sample (of ``dt / substeps``).
        disturbance: ``t -> tau_d`` added to the torque at each stage's time.

    Returns:
        The state at each sample time (before the sample's step) and the
        torque applied from it.
    """
    n = round(duration / dt)
    t_log, q_log, v_log, tau_log = [], [], [], []
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    for k in range(n):
        t = k * dt
        q_ref, v_ref, a_ref = reference(t)
        tau = controller.step(t, q, v, q_ref, v_ref, a_ref)
        t_log.append(t)
        q_log.append(q)
        v_log.append(v)
        tau_log.append(np.array(tau))  # a controller may return its own buffer
        h = dt / substeps
        for j in range(substeps):
            q, v = rk4_step(plant, q, v, tau, h, t + j * h, disturbance)
    return ReferenceRun(np.array(t_log), np.array(q_log), np.array(v_log), np.array(tau_log))
