"""Baselines with the :class:`~stsmc_pin.control.base.Controller` interface.

* :class:`ComputedTorquePD`: ``tau = M0 (a_d - Kd de - Kp e) + nle0``.
* :class:`FixedGainSta`: the paper's eq. (19), the STA with constant gains on
  the same surface as the BF-STA, in any discretization.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    as_plain,
    check_keys,
    joint_array,
    per_joint,
)
from stsmc_pin.control.base import (
    CompiledController,
    ControllerSignals,
    check_sizes,
    computed_torque,
)
from stsmc_pin.control.bfsta import (
    SlidingStaController,
    StaParams,
    check_dt,
)
from stsmc_pin.control.gains import FixedGainParams
from stsmc_pin.control.kinds import (
    CONTROLLERS,
    ControllerParams,
    StaKeys,
    override_surface,
    paper_surface,
    preset_gain,
    sta_options,
)
from stsmc_pin.control.limits import TorqueLimit, clip_torque, torque_limits
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import PerJointPositive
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


class ComputedTorquePD(CompiledController):
    """Computed torque with PD feedback: ``tau = M0 (a_d - Kd de - Kp e) + nle0``.

    The error dynamics on the nominal model are ``dde + Kd de + Kp e = 0``.
    With ``tau_max`` the torque is clipped to it (the law has no state to
    condition). Its signals stay at zero (no surface, no STA) but for the
    saturation flags and counts.

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: PD gains.
        tau_max: Torque limits, as for
            :class:`~stsmc_pin.control.bfsta.SlidingStaController`.

    Raises:
        ParameterError: Invalid ``dt``, gains of the wrong length or an
            invalid ``tau_max``.
    """

    kind = "ct-pd"

    def __init__(
        self, robot: RobotModel, dt: float, params: CtPdParams, tau_max: TorqueLimit = None
    ) -> None:
        if not isinstance(params, CtPdParams):
            raise ParameterError(f"params: expected CtPdParams, got {params!r}")
        nv = robot.nv
        self.params = params
        par = np.stack(
            [
                joint_array(params.kp, nv, "kp"),
                joint_array(params.kd, nv, "kd"),
                torque_limits(tau_max, robot),
            ]
        )
        state = np.zeros((2, nv))  # a, tau
        flags, ints = np.zeros((1, nv), dtype=bool), np.zeros(nv, dtype=np.int64)  # saturation
        super().__init__(robot, check_dt(dt), _ct_pd_step, par, state, flags, ints, 1)
        self.tau_max = par[2]
        self.signals = ControllerSignals.zeros(nv)
        self.signals.saturated, self.signals.saturation_count = flags[0], ints

    def reset(self, t0: float | None = None) -> None:
        """No state but the saturation counts (zeroed) and the start time ``t0`` [s]."""
        self._flags.fill(False)
        self._ints.fill(0)
        self._start(t0)


@jit
def _ct_pd_step(
    t: float,
    h: float,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    v_d: np.ndarray,
    a_d: np.ndarray,
    M: np.ndarray,
    nle: np.ndarray,
    par: np.ndarray,
    state: np.ndarray,
    flags: np.ndarray,
    ints: np.ndarray,
) -> int:
    """``a = a_d - Kd de - Kp e``, ``tau = M a + nle`` into ``state[1]``, clipped to ``tau_max``.

    ``par``: kp, kd, tau_max; ``flags[0]``: clipped this step; ``ints``: clip counts.

    Returns:
        0, or the 1-based position among ``q, v, q_d, v_d, a_d, M, nle`` of
        an argument of the wrong size (nothing is changed then).
    """
    nv = par.shape[1]
    bad = check_sizes(nv, q, v, q_d, v_d, a_d, M, nle)
    if bad:
        return bad
    for j in range(nv):
        state[0, j] = (-par[0, j] * (q[j] - q_d[j]) + -par[1, j] * (v[j] - v_d[j])) + a_d[j]
    computed_torque(M, state[0], nle, state[1])
    if clip_torque(state[1], par[2], flags[0]):
        for j in range(nv):
            ints[j] += flags[0, j]
    return 0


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


# The kinds "fixed-sta" and "ct-pd": their [controller] keys, presets and builders.
@CONTROLLERS.register("fixed-sta")
class FixedStaKeys(StaKeys):
    """``[controller]`` keys of ``"fixed-sta"`` (unset: the preset's)."""

    record_type: ClassVar[type] = FixedStaParams
    controller_type: ClassVar[Any] = FixedGainSta

    k1: PerJointPositive | None = Field(None, description="first STA gain")
    k2: PerJointPositive | None = Field(None, description="second STA gain")

    @classmethod
    def preset(cls, preset: str, nv: int) -> FixedStaParams:
        """The BF-STA preset's barrier values at ``s = 0`` (the gains it settles to)."""
        gains = FixedGainParams(
            k1=preset_gain("k1", 2, preset, nv), k2=preset_gain("k2", 2, preset, nv)
        )
        return FixedStaParams(paper_surface(nv), gains)

    @classmethod
    def merged(cls, base: Any, overrides: Mapping[str, Any], nv: int) -> FixedStaParams:
        over = dict(overrides)
        surface = override_surface(base.surface, over)
        sta = sta_options(over)
        gains = FixedGainParams(k1=over.pop("k1", base.gains.k1), k2=over.pop("k2", base.gains.k2))
        return FixedStaParams(surface, gains, **sta)


@CONTROLLERS.register("ct-pd")
class CtPdKeys(ControllerParams):
    """``[controller]`` keys of ``"ct-pd"`` (unset: the preset's)."""

    record_type: ClassVar[type] = CtPdParams
    controller_type: ClassVar[Any] = ComputedTorquePD

    kp: PerJointPositive | None = Field(None, description="position gain [1/s^2] (400)")
    kd: PerJointPositive | None = Field(None, description="velocity gain [1/s] (40)")

    @classmethod
    def preset(cls, preset: str, nv: int) -> CtPdParams:
        """Critically damped at 20 rad/s, the bandwidth of the presets' surface."""
        return CtPdParams(kp=400.0, kd=40.0)

    @classmethod
    def merged(cls, base: Any, overrides: Mapping[str, Any], nv: int) -> CtPdParams:
        return CtPdParams(kp=overrides.get("kp", base.kp), kd=overrides.get("kd", base.kd))
