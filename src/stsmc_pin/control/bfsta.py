"""The BF-STA-TSMC controller: sliding surface + STA gains + sampled STA step.

One sample, per joint (the equations of docs/theory.md)::

    e = q - q_ref, de = v - v_ref, s = phi(e, de)          (surface.py)
    k1, k2 = gain law at (t, s)                        (gains.py)
    u, w = STA step from (s, w)                        (sta.py)
    a = a_ref + a_eq(e, de) + b_in(e, de) u              (surface.py)
    tau = M0(q) a + nle0(q, v)

so that ``ds/dt = u`` on the nominal model: one decoupled super-twisting loop
per joint, gains in the units of ``s`` (acceleration units for the terminal
surface), whatever the robot.

:class:`SlidingStaController` is that loop for any gain law; the BF-STA
(:class:`BfStaController`) gives it the ramp-then-barrier schedule, the
fixed-gain baseline (:class:`~stsmc_pin.control.baselines.FixedGainSta`)
constant gains.

Delay compensation (option): when the torque computed at sample k is applied
one sample late, the step starts from the predicted ``s_k + h u_(k-1)``
instead of ``s_k`` (the gains are evaluated there too). For
``"implicit-dc"`` the disturbance estimate is
``d_k = (s_k - s_(k-1)) / h - u_applied`` where ``u_applied`` is the rate in
force over the last sample (``u_(k-1)``, or ``u_(k-2)`` with delay
compensation); with delay compensation the prediction also adds ``h d_k``.
``d = 0`` at the first sample after a reset.

Use delay compensation only when the loop really has that sample of delay:
without one it makes the deadbeat inner loop unstable. docs/theory.md
(section 5, "One sample of computation delay") derives why, and
docs/robustness.md gives the measured runs with and without a delay.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
from pydantic import Field

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    as_plain,
    check_keys,
    choice,
    joint_array,
    per_joint,
    scalar,
)
from stsmc_pin.control.base import (
    CompiledController,
    ControllerRecord,
    ControllerSignals,
    check_sizes,
    computed_torque,
)
from stsmc_pin.control.gains import (
    SWITCH_MODES,
    BarrierGainParams,
    FixedGainParams,
    GainRecord,
    gain_record,
    gains_joint,
    initial_gains,
)
from stsmc_pin.control.kinds import (
    CONTROLLERS,
    ScheduleKeys,
    StaKeys,
    override_schedule,
    override_surface,
    paper_surface,
    preset_schedule,
    sta_options,
)
from stsmc_pin.control.limits import (
    TorqueLimit,
    condition,
    exceeds,
    scale_into_limits,
    torque_limits,
)
from stsmc_pin.control.sta import (
    SCHEMES,
    StaStep,
    sta_step,
    sta_update,
    uses_disturbance,
)
from stsmc_pin.control.surface import (
    SurfaceParams,
    SurfaceRecord,
    command,
    surface_params_from_dict,
    surface_record,
    surface_terms,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import Number, choice_field
from stsmc_pin.robot import RobotModel

DEFAULT_DISCRETIZATION = "implicit"
"""The STA discretization used unless one is given: the more robust of the two
implicit schemes (docs/theory.md, "Which scheme is the default", gives the
measurements behind the choice)."""


def check_dt(dt: object) -> float:
    """Validate a sample period [s] (finite, > 0).

    Raises:
        ParameterError: Naming ``dt``.
    """
    return scalar(dt, "dt", lambda x: x > 0, "> 0 [s]")


def check_discretization(discretization: object) -> str:
    """Validate an STA discretization name (one declared in :data:`~stsmc_pin.control.sta.SCHEMES`).

    Raises:
        ParameterError: Listing the accepted names.
    """
    return choice(discretization, "discretization", SCHEMES.names())


def check_bool(value: object, name: str) -> bool:
    """Validate a boolean option.

    Raises:
        ParameterError: ``value`` is not a bool.
    """
    if not isinstance(value, bool):
        raise ParameterError(f"{name}: expected true or false, got {value!r}")
    return value


GainParamsT = TypeVar("GainParamsT", BarrierGainParams, FixedGainParams)


@dataclass(frozen=True, init=False)
class StaParams(Generic[GainParamsT]):
    """Parameters shared by the STA controllers; subclasses fix the gain law.

    Attributes:
        surface: Sliding surface parameters.
        gains: The gain law's parameters (:attr:`gains_type`).
        discretization: ``"explicit"``, ``"implicit"`` or ``"implicit-dc"``.
        delay_compensation: Start each step from ``s_k + h u_(k-1)``.
        w0: Initial STA integral state per joint [unit of s / s].

    Raises:
        ParameterError: ``gains`` not of :attr:`gains_type`,
            ``discretization`` not one of ``"explicit"``, ``"implicit"``,
            ``"implicit-dc"``, ``delay_compensation`` not a bool, or ``w0``
            not a finite real number or a non-empty 1-D list of them.
    """

    gains_type: ClassVar[type[BarrierGainParams] | type[FixedGainParams]]
    kind: ClassVar[str]

    surface: SurfaceParams
    gains: GainParamsT
    discretization: str = DEFAULT_DISCRETIZATION
    delay_compensation: bool = False
    w0: PerJoint = 0.0

    def __init__(
        self,
        surface: SurfaceParams,
        gains: GainParamsT,
        discretization: str = DEFAULT_DISCRETIZATION,
        delay_compensation: bool = False,
        w0: PerJointLike = 0.0,
    ) -> None:
        if not isinstance(gains, self.gains_type):
            raise ParameterError(f"gains: expected {self.gains_type.__name__}, got {gains!r}")
        object.__setattr__(self, "surface", surface)
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "discretization", check_discretization(discretization))
        object.__setattr__(
            self, "delay_compensation", check_bool(delay_compensation, "delay_compensation")
        )
        object.__setattr__(self, "w0", per_joint(w0, "w0", np.isfinite, "(any real)"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :meth:`from_dict`."""
        return {
            "surface": self.surface.to_dict(),
            "gains": self.gains.to_dict(),
            "discretization": self.discretization,
            "delay_compensation": self.delay_compensation,
            "w0": as_plain(self.w0),
        }

    @classmethod
    def from_dict(cls: type[_StaParamsT], data: Mapping[str, object]) -> _StaParamsT:
        """Build from a dict such as :meth:`to_dict` returns.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        check_keys(
            data, ("surface", "gains", "discretization", "delay_compensation", "w0"), cls.kind
        )
        fields = dict(data)
        surface, gains = fields.pop("surface", None), fields.pop("gains", None)
        if not isinstance(surface, Mapping) or not isinstance(gains, Mapping):
            raise ParameterError(f"{cls.kind}: 'surface' and 'gains' must both be given as tables")
        return cls(
            surface_params_from_dict(dict(surface)),
            cls.gains_type.from_dict(gains),
            **fields,  # type: ignore[arg-type]
        )


_StaParamsT = TypeVar("_StaParamsT", bound=StaParams)


class BfStaParams(StaParams[BarrierGainParams]):
    """Parameters of the BF-STA-TSMC controller (ramp-then-barrier gains).

    Raises:
        ParameterError: As :class:`StaParams`; ``gains`` must be
            :class:`~stsmc_pin.control.gains.BarrierGainParams`.
    """

    gains_type = BarrierGainParams
    kind = "bf-sta"


class StaLaw(NamedTuple):
    """The parameters of :class:`SlidingStaController`'s compiled step.

    Attributes:
        surface: The surface's record (its type is the surface kind).
        gains: The gain law's record (its type is the gain-law kind).
        scheme: The STA step object (its type is the discretization; it
            holds the sample period ``h`` [s]).
        delay_compensation: Start each step from ``s_k + h u_(k-1)``.
        w0: Initial STA integral state per joint [unit of s / s].
        tau_max: Torque limit per joint [N m] (``inf``: none).
    """

    surface: SurfaceRecord
    gains: GainRecord
    scheme: StaStep
    delay_compensation: bool
    w0: np.ndarray
    tau_max: np.ndarray


class StaState(NamedTuple):
    """The state of :class:`SlidingStaController`'s compiled step, per joint.

    Attributes:
        s: Sliding variable [unit of s].
        k1: First STA gain.
        k2: Second STA gain.
        w: STA integral state [unit of s / s].
        u: Sliding rate applied over the sample [unit of s / s].
        u_prev: ``u`` of the previous sample.
        u_prev2: ``u`` of the sample before (delay compensation).
        s_prev: ``s`` of the previous sample (``"implicit-dc"``).
        d: Disturbance rate measured over the last sample [unit of s / s].
        a: Commanded acceleration [rad/s^2].
        tau: Torque [N m].
        b_in: Input gain of the surface from ``u`` to ``a``.
        a_req: Acceleration requested before the torque limit [rad/s^2].
        w_prev: ``w`` before this sample's STA step.
        work: (nv, nv) work array of the limited samples.
        switched: Whether the gain schedule is on the barrier.
        clamp_hit: Whether the barrier clamp was active this sample.
        saturated: Whether the torque was at its limit this sample.
        clamp_count: Samples with the clamp active since reset.
        saturation_count: Samples with a limited torque since reset.
        held: Samples the gain schedule was held (its clock is ``t - h held``).
    """

    s: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    w: np.ndarray
    u: np.ndarray
    u_prev: np.ndarray
    u_prev2: np.ndarray
    s_prev: np.ndarray
    d: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    b_in: np.ndarray
    a_req: np.ndarray
    w_prev: np.ndarray
    work: np.ndarray
    switched: np.ndarray
    clamp_hit: np.ndarray
    saturated: np.ndarray
    clamp_count: np.ndarray
    saturation_count: np.ndarray
    held: np.ndarray

    @classmethod
    def zeros(cls, nv: int) -> StaState:
        """The state of ``nv`` joints, all zero."""
        floats = [np.zeros(nv) for _ in range(14)]
        flags = [np.zeros(nv, dtype=bool) for _ in range(3)]
        counts = [np.zeros(nv, dtype=np.int64) for _ in range(3)]
        return cls._make([*floats, np.zeros((nv, nv)), *flags, *counts])


@jit
def _sliding_sta_step(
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
    """One sample of :class:`SlidingStaController`, all joints (see the module docstring).

    ``t``: time since the controller's start [s]. ``record.law`` is a
    :class:`StaLaw`, ``record.state`` a :class:`StaState`; the kinds of the
    surface, the gain law and the STA step object choose the functions that
    run (one machine code per combination).

    Returns:
        0, or the 1-based position among ``q, v, q_ref, v_ref, a_ref, M, nle`` of
        an argument of the wrong size (nothing is changed then).
    """
    law, x = record.law, record.state
    nv = x.s.shape[0]
    bad = check_sizes(nv, q, v, q_ref, v_ref, a_ref, M, nle)
    if bad:
        return bad
    scheme = law.scheme
    h = scheme.h
    delay_comp = law.delay_compensation
    dc = uses_disturbance(scheme)
    have_prev = record.have_prev
    held = record.limited  # torque limited at the last sample: hold the schedule
    for j in range(nv):
        s, a_eq, b_in = surface_terms(law.surface, j, q[j] - q_ref[j], v[j] - v_ref[j])
        x.s[j] = s
        x.b_in[j] = b_in
        if delay_comp:
            x.u_prev2[j] = x.u_prev[j]
        if delay_comp or dc:
            x.u_prev[j] = x.u[j]  # u_(k-1), as applied
        d = 0.0
        if dc:
            if have_prev:
                applied = x.u_prev2[j] if delay_comp else x.u_prev[j]
                x.d[j] = (s - x.s_prev[j]) / h - applied
            d = x.d[j]
            x.s_prev[j] = s
        s0 = s  # where the step starts: predicted one sample on with delay compensation
        if delay_comp:
            s0 = x.u_prev[j] * h + s
            if dc:
                s0 = s0 + d * h
        if held:
            k1, k2 = x.k1[j], x.k2[j]
            x.clamp_hit[j] = False
            x.held[j] += 1
        else:  # the schedule's clock: elapsed time less the held samples
            k1, k2, switched, clamp_hit = gains_joint(
                law.gains, j, t - h * x.held[j], abs(s0), x.switched[j]
            )
            x.k1[j], x.k2[j], x.switched[j], x.clamp_hit[j] = k1, k2, switched, clamp_hit
            x.clamp_count[j] += clamp_hit
        x.w_prev[j] = x.w[j]
        u, w = sta_update(scheme, s0, x.w[j], k1, k2, d)
        x.u[j], x.w[j] = u, w
        x.a[j] = command(a_ref[j], a_eq, b_in, u)
    if dc:
        record.have_prev = True
    computed_torque(M, x.a, nle, x.tau)
    limited = exceeds(x.tau, law.tau_max)
    if limited:  # feasible torque, the rates it gives, the integrals conditioned to them
        x.a_req[:] = x.a
        scale_into_limits(M, nle, x.a, x.tau, law.tau_max, x.saturated, x.work)
        for j in range(nv):
            x.saturation_count[j] += x.saturated[j]
            u_sat = (x.a[j] - x.a_req[j]) / x.b_in[j] + x.u[j]
            x.w[j] = condition(x.w_prev[j], u_sat, x.k2[j] * h)
            x.u[j] = u_sat
    elif held:
        x.saturated[:] = False
    record.limited = limited
    return 0


class SlidingStaController(CompiledController):
    """Surface + gain law + sampled STA + computed torque on the nominal model.

    Implements :class:`~stsmc_pin.control.base.Controller`. Each
    :meth:`step` calls ``robot.mass_matrix`` and ``robot.nle`` once, then
    one compiled function for the rest, and allocates no array.

    Subclasses set :attr:`params_type`, their parameter record.

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: The controller's parameter record (:attr:`params_type`).
        tau_max: Actuator torque limits (:func:`~stsmc_pin.control.limits.torque_limits`):
            None (none), ``"urdf"`` (``robot.effort_limit``), one bound or one
            per joint [N m]. The returned torque stays within them and the
            STA is conditioned while they bind (module control/limits.py).

    Attributes:
        signals: Signals of the last step. Its arrays are the controller's own
            buffers, updated in place: copy them to keep them.
        tau_max: The torque limits per joint [N m] (``inf``: none), read-only.

    Raises:
        ParameterError: Invalid ``dt``, a record of the wrong type, a
            per-joint parameter whose length is not ``robot.nv``, or an
            invalid ``tau_max`` (named).
    """

    kind: ClassVar[str]
    params_type: ClassVar[type[StaParams[Any]]]
    _law: StaLaw
    _state: StaState

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        params: StaParams[Any],
        tau_max: TorqueLimit = None,
    ) -> None:
        if not isinstance(params, self.params_type):
            raise ParameterError(f"params: expected {self.params_type.__name__}, got {params!r}")
        nv = robot.nv
        self.params = params
        self.discretization = params.discretization
        self.delay_compensation = params.delay_compensation
        surface, gains = surface_record(params.surface, nv), gain_record(params.gains, nv)
        w0, limits = joint_array(params.w0, nv, "w0"), torque_limits(tau_max, robot)
        scheme = sta_step(self.discretization, check_dt(dt))
        law = StaLaw(surface, gains, scheme, self.delay_compensation, w0, limits)
        state = StaState.zeros(nv)
        super().__init__(robot, law.scheme.h, _sliding_sta_step, law, state)
        self.tau_max = law.tau_max
        self.signals = ControllerSignals(
            s=state.s,
            k1=state.k1,
            k2=state.k2,
            w=state.w,
            clamp_hit=state.clamp_hit,
            clamp_count=state.clamp_count,
            switched=state.switched,
            u=state.u,
            saturated=state.saturated,
            saturation_count=state.saturation_count,
        )
        self.reset()

    def reset(self, t0: float | None = None) -> None:
        """Back to the initial state: ``w = w0``, no history, gains unswitched.

        Args:
            t0: The controller's start [s]: the gain schedule runs on
                ``t - t0``. None: the time of the first step after the reset.
        """
        super().reset(t0)
        law, state = self._law, self._state
        state.w[:] = law.w0
        initial_gains(law.gains, state.k1, state.k2)


class BfStaController(SlidingStaController):
    """The BF-STA-TSMC controller (ramp-then-barrier STA gains).

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: Controller parameters.

    Raises:
        ParameterError: Invalid ``dt`` or a per-joint parameter whose length
            is not ``robot.nv``.
    """

    kind = "bf-sta"
    params_type = BfStaParams


# The kind "bf-sta": its [controller] keys, its presets and its builder.
@CONTROLLERS.register("bf-sta")
class BfStaKeys(StaKeys):
    """``[controller]`` keys of ``"bf-sta"`` (unset: the preset's)."""

    record_type: ClassVar[type] = BfStaParams
    controller_type: ClassVar[Any] = BfStaController

    k1: ScheduleKeys | None = Field(None, description="[controller.k1]: schedule of the first gain")
    k2: ScheduleKeys | None = Field(
        None, description="[controller.k2]: schedule of the second gain"
    )
    t1: Number | None = Field(None, description="earliest switch time, >= 0 [s] (0.5)")
    mode: choice_field(SWITCH_MODES) | None = Field(  # type: ignore[valid-type]
        None, description="latch, time or event (latch)"
    )
    delta: Number | None = Field(None, description="clamp margin, in (0, 1) (0.01)")

    @classmethod
    def preset(cls, preset: str, nv: int) -> BfStaParams:
        k1, k2 = (preset_schedule(name, preset, nv) for name in ("k1", "k2"))
        return BfStaParams(paper_surface(nv), BarrierGainParams(k1, k2, t1=0.5))

    @classmethod
    def merged(cls, base: Any, overrides: Mapping[str, Any], nv: int) -> BfStaParams:
        over = dict(overrides)
        surface = override_surface(base.surface, over)
        sta = sta_options(over)
        g = base.gains
        gains = BarrierGainParams(
            k1=override_schedule(g.k1, over.pop("k1", g.k1), "k1"),
            k2=override_schedule(g.k2, over.pop("k2", g.k2), "k2"),
            t1=over.pop("t1", g.t1),
            mode=over.pop("mode", g.mode),
            delta=over.pop("delta", g.delta),
        )
        return BfStaParams(surface, gains, **sta)
