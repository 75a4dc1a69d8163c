"""The interface every controller shares, so the simulator knows only this."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stsmc_pin.robot import RobotModel


@dataclass
class ControllerSignals:
    """Internal signals of the last control step, for logging.

    Controllers without a sliding surface or STA gains leave the matching
    arrays at zero.

    Attributes:
        s: Sliding variable per joint [rad/s or m/s].
        k1: First STA gain per joint [(rad/s)^(1/2)/s or (m/s)^(1/2)/s].
        k2: Second STA gain per joint [rad/s^3 or m/s^3].
        w: STA integral state per joint [rad/s^2 or m/s^2].
        clamp_hit: Per joint, whether the barrier clamp was active this step.
        clamp_count: Per joint, number of steps with the clamp active since reset.
        switched: Per joint, whether the gain schedule has switched to the barrier.
        u: STA output per joint, the sliding rate ``ds/dt`` the step asks for
            [unit of s / s].
    """

    s: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    w: np.ndarray
    clamp_hit: np.ndarray
    clamp_count: np.ndarray
    switched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def zeros(cls, nv: int) -> ControllerSignals:
        """All-zero signals for ``nv`` joints."""
        return cls(
            s=np.zeros(nv),
            k1=np.zeros(nv),
            k2=np.zeros(nv),
            w=np.zeros(nv),
            clamp_hit=np.zeros(nv, dtype=bool),
            clamp_count=np.zeros(nv, dtype=np.int64),
            switched=np.zeros(nv, dtype=bool),
            u=np.zeros(nv),
        )


class Controller(Protocol):
    """A sampled joint-torque controller.

    Attributes:
        robot: The nominal model the controller uses (M0, C0, G0).
        dt: Sample period, fixed at construction [s].
        signals: Internal signals of the last :meth:`step`.
    """

    robot: RobotModel
    dt: float
    signals: ControllerSignals

    def reset(self) -> None:
        """Return to the initial internal state (w = 0, gain schedules unswitched)."""

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray,
        a_d: np.ndarray,
    ) -> np.ndarray:
        """One control sample.

        Args:
            t: Time of the sample [s].
            q: Measured positions [rad or m], shape (nv,).
            v: Measured velocities [rad/s or m/s], shape (nv,).
            q_d: Reference positions [rad or m], shape (nv,).
            v_d: Reference velocities [rad/s or m/s], shape (nv,).
            a_d: Reference accelerations [rad/s^2 or m/s^2], shape (nv,).

        Returns:
            Joint torques to hold until the next sample [N m or N], shape (nv,).
        """
        ...
