"""Baselines with the :class:`~stsmc_pin.control.base.Controller` interface.

* :class:`ComputedTorquePD`: ``tau = M0 (a_d - Kd de - Kp e) + nle0``.
* :class:`FixedGainSta`: the paper's eq. (19), the STA with constant gains on
  the same surface as the BF-STA, in any discretization.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    as_plain,
    check_keys,
    joint_array,
    per_joint,
)
from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.control.bfsta import (
    SlidingStaController,
    StaParams,
    check_dt,
)
from stsmc_pin.control.gains import FixedGainParams, FixedGains
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel


@dataclass(frozen=True)
class CtPdParams:
    """Computed-torque PD gains, per joint.

    Attributes:
        kp: Position gain, > 0 [1/s^2].
        kd: Velocity gain, > 0 [1/s].

    Raises:
        ParameterError: ``kp`` or ``kd`` a bool, not a real number or a 1-D
            list of reals, an empty list, non-finite or <= 0.
    """

    kp: PerJoint
    kd: PerJoint

    def __init__(self, kp: PerJointLike, kd: PerJointLike) -> None:
        object.__setattr__(self, "kp", per_joint(kp, "kp", lambda x: x > 0, "> 0 [1/s^2]"))
        object.__setattr__(self, "kd", per_joint(kd, "kd", lambda x: x > 0, "> 0 [1/s]"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :meth:`from_dict`."""
        return {"kp": as_plain(self.kp), "kd": as_plain(self.kd)}

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> CtPdParams:
        """Build from a dict with the keys kp, kd.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        check_keys(data, ("kp", "kd"), "ct-pd", required=True)
        return cls(**data)  # type: ignore[arg-type]


class ComputedTorquePD:
    """Computed torque with PD feedback: ``tau = M0 (a_d - Kd de - Kp e) + nle0``.

    The error dynamics on the nominal model are ``dde + Kd de + Kp e = 0``.
    Its signals stay at zero (no surface, no STA).

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: PD gains.

    Raises:
        ParameterError: Invalid ``dt`` or gains of the wrong length.
    """

    kind = "ct-pd"

    def __init__(self, robot: RobotModel, dt: float, params: CtPdParams) -> None:
        if not isinstance(params, CtPdParams):
            raise ParameterError(f"params: expected CtPdParams, got {params!r}")
        nv = robot.nv
        self.robot = robot
        self.dt = check_dt(dt)
        self.params = params
        self._neg_kp = -joint_array(params.kp, nv, "kp")
        self._neg_kd = -joint_array(params.kd, nv, "kd")
        self._e = np.zeros(nv)
        self._a = np.zeros(nv)
        self._tau = np.zeros(nv)
        self.signals = ControllerSignals.zeros(nv)

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray,
        a_d: np.ndarray,
    ) -> np.ndarray:
        """One control sample (see :class:`~stsmc_pin.control.base.Controller`).

        Returns:
            Torque [N m or N], shape (nv,); the controller's own buffer,
            overwritten by the next step.
        """
        e, a, tau = self._e, self._a, self._tau
        np.subtract(q, q_d, out=e)
        np.multiply(self._neg_kp, e, out=a)
        np.subtract(v, v_d, out=e)
        e *= self._neg_kd
        a += e
        a += a_d
        np.dot(self.robot.mass_matrix(q), a, out=tau)
        tau += self.robot.nle(q, v)
        return tau


class FixedStaParams(StaParams[FixedGainParams]):
    """Parameters of the fixed-gain STA baseline (constant gains).

    Raises:
        ParameterError: As :class:`~stsmc_pin.control.bfsta.StaParams`;
            ``gains`` must be :class:`~stsmc_pin.control.gains.FixedGainParams`.
    """

    gains_type = FixedGainParams
    kind = "fixed-sta"


class FixedGainSta(SlidingStaController):
    """The STA with constant gains on the BF-STA's surface (paper eq. 19).

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: Controller parameters.

    Raises:
        ParameterError: Invalid ``dt`` or a per-joint parameter whose length
            is not ``robot.nv``.
    """

    kind = "fixed-sta"
    params_type = FixedStaParams
    gains_law = FixedGains
