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
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
from pydantic import Field

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    check_keys,
    choice,
    per_joint,
    plain_fields,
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
from stsmc_pin.fields import Number, choice_field, joint_array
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
        return plain_fields(self)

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


STA_JOINT = np.dtype(
    [
        *((name, np.float64) for name in ("s", "k1", "k2", "w", "u", "u_prev", "u_prev2")),
        *((name, np.float64) for name in ("s_prev", "d", "a", "b_in", "a_req", "w_prev")),
        *((name, np.int64) for name in ("clamp_count", "saturation_count", "held")),
        *((name, np.bool_) for name in ("switched", "clamp_hit", "saturated")),
    ],
    align=True,
)
"""One joint's state in :class:`SlidingStaController`'s compiled step (a numpy record).

Fields:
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
    b_in: Input gain of the surface from ``u`` to ``a``.
    a_req: Acceleration requested before the torque limit [rad/s^2].
    w_prev: ``w`` before this sample's STA step.
    clamp_count: Samples with the clamp active since reset.
    saturation_count: Samples with a limited torque since reset.
    held: Samples the gain schedule was held (its clock is ``t - h held``).
    switched: Whether the gain schedule is on the barrier.
    clamp_hit: Whether the barrier clamp was active this sample.
    saturated: Whether the torque was at its limit this sample.
"""


class StaState(NamedTuple):
    """The state of :class:`SlidingStaController`'s compiled step.

    The per-joint scalars are one numpy record per joint: the compiled step
    reads and writes them through the record, with none of the reference
    counting an array per signal costs.

    Attributes:
        joints: One :data:`STA_JOINT` record per joint, shape (nv,).
        tau: Torque [N m], shape (nv,).
        work: (nv, nv) work array of the limited samples.
    """

    joints: np.ndarray
    tau: np.ndarray
    work: np.ndarray

    @classmethod
    def zeros(cls, nv: int) -> StaState:
        """The state of ``nv`` joints, all zero."""
        return cls(np.zeros(nv, dtype=STA_JOINT), np.zeros(nv), np.zeros((nv, nv)))


@jit
def _history(
    x: Any, s: float, h: float, delay_comp: bool, dc: bool, have_prev: bool
) -> tuple[float, float]:
    """Joint record ``x``'s history at this sample; ``(s0, d)``: where the STA step starts, and ``d``.

    With delay compensation ``s0`` is ``s`` predicted one sample on; for a
    scheme that uses the disturbance, ``d`` is measured over the last sample
    (0 before the first).
    """
    if delay_comp:
        x["u_prev2"] = x["u_prev"]
    if delay_comp or dc:
        x["u_prev"] = x["u"]  # u_(k-1), as applied
    d = 0.0
    if dc:
        if have_prev:
            applied = x["u_prev2"] if delay_comp else x["u_prev"]
            x["d"] = (s - x["s_prev"]) / h - applied
        d = x["d"]
        x["s_prev"] = s
    s0 = s
    if delay_comp:
        s0 = x["u_prev"] * h + s
        if dc:
            s0 = s0 + d * h
    return s0, d


@jit
def _joint_gains(
    gains: GainRecord, x: Any, j: int, t: float, h: float, abs_s0: float, held: bool
) -> tuple[float, float]:
    """Joint ``j``'s ``(k1, k2)`` this sample, kept from the last one while ``held``."""
    if held:
        x["clamp_hit"] = False
        x["held"] += 1
        return x["k1"], x["k2"]
    # the schedule's clock: elapsed time less the held samples
    k1, k2, switched, clamp_hit = gains_joint(gains, j, t - h * x["held"], abs_s0, x["switched"])
    x["k1"], x["k2"], x["switched"], x["clamp_hit"] = k1, k2, switched, clamp_hit
    x["clamp_count"] += clamp_hit
    return k1, k2


@jit
def _limit_torque(
    M: np.ndarray, nle: np.ndarray, tau_max: np.ndarray, h: float, x: StaState
) -> None:
    """The feasible torque, the rates it gives, the integrals conditioned to them."""
    joints = x.joints
    nv = joints.shape[0]
    for j in range(nv):
        joints[j]["a_req"] = joints[j]["a"]
    a, saturated = joints["a"], joints["saturated"]
    scale_into_limits(M, nle, a, x.tau, tau_max, saturated, x.work)
    for j in range(nv):
        r = joints[j]
        r["saturation_count"] += r["saturated"]
        u_sat = (r["a"] - r["a_req"]) / r["b_in"] + r["u"]
        r["w"] = condition(r["w_prev"], u_sat, r["k2"] * h)
        r["u"] = u_sat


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
    joints = x.joints
    nv = joints.shape[0]
    bad = check_sizes(nv, q, v, q_ref, v_ref, a_ref, M, nle)
    if bad:
        return bad
    surface, gains, scheme, delay_comp = law.surface, law.gains, law.scheme, law.delay_compensation
    h = scheme.h
    dc = uses_disturbance(scheme)
    have_prev = record.have_prev
    held = record.limited  # torque limited at the last sample: hold the schedule
    for j in range(nv):
        r = joints[j]
        s, a_eq, b_in = surface_terms(surface, j, q[j] - q_ref[j], v[j] - v_ref[j])
        r["s"], r["b_in"] = s, b_in
        s0, d = _history(r, s, h, delay_comp, dc, have_prev)
        k1, k2 = _joint_gains(gains, r, j, t, h, abs(s0), held)
        r["w_prev"] = r["w"]
        u, w = sta_update(scheme, s0, r["w"], k1, k2, d)
        r["u"], r["w"] = u, w
        r["a"] = command(a_ref[j], a_eq, b_in, u)
    if dc:
        record.have_prev = True
    computed_torque(M, joints["a"], nle, x.tau)
    limited = exceeds(x.tau, law.tau_max)
    if limited:
        _limit_torque(M, nle, law.tau_max, h, x)
    elif held:
        for j in range(nv):
            joints[j]["saturated"] = False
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
        self.signals = self._signals()
        self.reset()

    def reset(self, t0: float | None = None) -> None:
        """Back to the initial state: ``w = w0``, no history, gains unswitched.

        Args:
            t0: The controller's start [s]: the gain schedule runs on
                ``t - t0``. None: the time of the first step after the reset.
        """
        super().reset(t0)
        law, joints = self._law, self._state.joints
        joints["w"] = law.w0
        initial_gains(law.gains, joints["k1"], joints["k2"])

    def _signals(self) -> ControllerSignals:
        """The signals: views of the state's per-joint fields (and its torque)."""
        joints = self._state.joints
        return ControllerSignals(**{f.name: joints[f.name] for f in fields(ControllerSignals)})

    def __setstate__(self, state: dict[str, Any]) -> None:
        """The copy's record and signals, on the copy's own state."""
        super().__setstate__(state)
        self.signals = self._signals()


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
