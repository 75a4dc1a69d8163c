"""Baselines with the :class:`~stsmc_pin.control.base.Controller` interface.

* :class:`ComputedTorquePD`: ``tau = M0 (a_ref - Kd de - Kp e) + nle0``.
* :class:`FixedGainSta`: the paper's eq. (19), the STA with constant gains on
  the same surface as the BF-STA, in any discretization.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np
from pydantic import Field

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    from_fields,
    per_joint,
    plain_fields,
)
from stsmc_pin.control.base import (
    CompiledController,
    ControllerRecord,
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
from stsmc_pin.fields import PerJointPositive, joint_array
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
        return plain_fields(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> CtPdParams:
        """Build from a dict with the keys kp, kd.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        return from_fields(cls, data, "ct-pd")


class ComputedTorquePD(CompiledController):
    """Computed torque with PD feedback: ``tau = M0 (a_ref - Kd de - Kp e) + nle0``.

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
        kp, kd = joint_array(params.kp, nv, "kp"), joint_array(params.kd, nv, "kd")
        law = CtPdLaw(kp, kd, torque_limits(tau_max, robot))
        state = CtPdState(
            np.zeros(nv), np.zeros(nv), np.zeros(nv, dtype=bool), np.zeros(nv, dtype=np.int64)
        )
        super().__init__(robot, check_dt(dt), _ct_pd_step, law, state)
        self.tau_max = law.tau_max
        self.signals = ControllerSignals.zeros(nv)
        self.signals.saturated, self.signals.saturation_count = (
            state.saturated,
            state.saturation_count,
        )
        self.reset()


class CtPdLaw(NamedTuple):
    """The parameters of :class:`ComputedTorquePD`'s compiled step.

    Attributes:
        kp: Position gain per joint [1/s^2].
        kd: Velocity gain per joint [1/s].
        tau_max: Torque limit per joint [N m] (``inf``: none).
    """

    kp: np.ndarray
    kd: np.ndarray
    tau_max: np.ndarray


class CtPdState(NamedTuple):
    """The state of :class:`ComputedTorquePD`'s compiled step, per joint.

    Attributes:
        a: Commanded acceleration [rad/s^2].
        tau: Torque [N m].
        saturated: Whether the torque was clipped this sample.
        saturation_count: Samples with a clipped torque since reset.
    """

    a: np.ndarray
    tau: np.ndarray
    saturated: np.ndarray
    saturation_count: np.ndarray


@jit
def _ct_pd_step(
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    q_ref: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    M: np.ndarray,
    nle: np.ndarray,
    record: ControllerRecord,
) -> int:
    """``a = a_ref - Kd de - Kp e``, ``tau = M a + nle``, clipped to ``tau_max``.

    ``record.law`` is a :class:`CtPdLaw`, ``record.state`` a :class:`CtPdState`.

    Returns:
        0, or the 1-based position among ``q, v, q_ref, v_ref, a_ref, M, nle`` of
        an argument of the wrong size (nothing is changed then).
    """
    law, x = record.law, record.state
    nv = x.a.shape[0]
    bad = check_sizes(nv, q, v, q_ref, v_ref, a_ref, M, nle)
    if bad:
        return bad
    for j in range(nv):
        x.a[j] = (-law.kp[j] * (q[j] - q_ref[j]) + -law.kd[j] * (v[j] - v_ref[j])) + a_ref[j]
    computed_torque(M, x.a, nle, x.tau)
    if clip_torque(x.tau, law.tau_max, x.saturated):
        for j in range(nv):
            x.saturation_count[j] += x.saturated[j]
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
