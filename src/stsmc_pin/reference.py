"""Reference trajectories: ``q_ref(t)``, ``v_ref(t)``, ``a_ref(t)``, all analytic.

Every reference has ``nv`` (its number of joints), ``sample(t)`` returning
``(q_ref, v_ref, a_ref)`` and ``describe()`` returning a plain-data record (for
configs and result files). ``sample`` writes into arrays owned by the
reference and returns them, so a call costs no allocation: copy the arrays to
keep them past the next call.

- :class:`PaperReference`: the paper's ``q_ref = [sin(pi t), cos(pi t)]``.
- :class:`SineReference`: ``q_ref = offset + amplitude sin(2 pi frequency t + phase)``
  per joint.
- :class:`QuinticReference`: rest-to-rest quintic from ``q0`` to ``q1`` over
  ``[t0, t1]``, at rest before and after.
- :class:`WaypointsReference`: joint-space waypoints at given times, through
  a cubic spline (SciPy's ``CubicSpline``), at rest before and after.
- :class:`BlendedReference` (:func:`blend_in`): any of them, started at rest
  from the robot's initial state when it would begin with a jump.

Task-space kinds (``"cartesian"``, ``"circle"``: a path of a frame, turned
into a joint reference by inverse kinematics) live in
:mod:`stsmc_pin.cartesian`; :func:`make_reference` builds them too, given the
robot instead of its number of joints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Protocol

import numpy as np
from pydantic import BeforeValidator, Field, ValidationInfo, field_validator
from typing_extensions import Self

from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import (
    NonNegative,
    Number,
    Params,
    PerJoint,
    PerJointNonNegative,
    Times,
    describe,
    expand,
    fail,
    joint_array,
    joint_values,
    parameter,
)
from stsmc_pin.fields import times as check_times
from stsmc_pin.registry import Registry
from stsmc_pin.robot import RobotModel

#: Default amplitude of the sine [rad] (and the quintic's default step).
DEFAULT_AMPLITUDE = 0.3
#: Spline end conditions accepted by :class:`WaypointsReference`.
WAYPOINT_BOUNDARY_CONDITIONS = ("clamped", "natural")
#: Default time over which a reference that would start with a jump is blended in [s].
DEFAULT_BLEND = 0.5
#: A start differing from the reference by more than this is a jump [rad, rad/s].
JUMP_TOLERANCE = 1e-9


class Reference(Protocol):
    """A joint-space reference trajectory.

    Attributes:
        nv: Number of joints.
    """

    nv: int

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s].

        Returns:
            ``(q_ref, v_ref, a_ref)`` [rad, rad/s, rad/s^2] (or m for prismatic
            joints), each of shape (nv,), owned by the reference and
            overwritten by the next call.
        """
        ...

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the reference (``kind`` plus its parameters)."""
        ...


def _infer_nv(nv: int | None, *values: float | Sequence[float] | np.ndarray) -> int:
    """``nv`` if given, else the length of the first non-scalar value."""
    if nv is not None:
        if isinstance(nv, bool) or not isinstance(nv, int | np.integer) or nv < 1:
            raise ParameterError(f"nv: expected a positive integer, got {nv!r}")
        return int(nv)
    for value in values:
        arr = np.asarray(value)
        if arr.ndim == 1:
            return int(arr.shape[0])
    raise ParameterError("nv: all parameters are scalars; give nv (the number of joints)")


class SineReference:
    """Per-joint sine: ``q_ref = offset + amplitude sin(2 pi frequency t + phase)``.

    Each parameter is a scalar (same for every joint) or one value per joint.

    Args:
        amplitude: Amplitude [rad or m].
        frequency: Frequency [Hz], >= 0.
        phase: Phase at t = 0 [rad].
        offset: Centre of the motion [rad or m], e.g. ``robot.home()``.
        nv: Number of joints; needed only when every parameter is a scalar.

    Raises:
        ParameterError: Wrong size, non-finite value or negative frequency.
    """

    def __init__(
        self,
        amplitude: float | Sequence[float] | np.ndarray,
        frequency: float | Sequence[float] | np.ndarray,
        phase: float | Sequence[float] | np.ndarray = 0.0,
        offset: float | Sequence[float] | np.ndarray = 0.0,
        nv: int | None = None,
    ) -> None:
        self.nv = _infer_nv(nv, amplitude, frequency, phase, offset)
        self.amplitude = joint_array(amplitude, self.nv, "amplitude")
        self.frequency = joint_array(frequency, self.nv, "frequency")
        self.phase = joint_array(phase, self.nv, "phase")
        self.offset = joint_array(offset, self.nv, "offset")
        if np.any(self.frequency < 0.0):
            raise ParameterError(f"frequency: must be >= 0 [Hz], got {self.frequency.tolist()}")
        self._omega = 2.0 * math.pi * self.frequency
        self._amp_v = self.amplitude * self._omega
        self._amp_a = -self.amplitude * self._omega**2
        self._arg = np.empty(self.nv)
        self._sin = np.empty(self.nv)
        self._cos = np.empty(self.nv)
        self._q = np.empty(self.nv)
        self._v = np.empty(self.nv)
        self._a = np.empty(self.nv)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s]; see :meth:`Reference.sample`."""
        np.multiply(self._omega, t, out=self._arg)
        self._arg += self.phase
        np.sin(self._arg, out=self._sin)
        np.cos(self._arg, out=self._cos)
        np.multiply(self.amplitude, self._sin, out=self._q)
        self._q += self.offset
        np.multiply(self._amp_v, self._cos, out=self._v)
        np.multiply(self._amp_a, self._sin, out=self._a)
        return self._q, self._v, self._a

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference on a time grid at once, the same numbers as :meth:`sample`.

        The simulator uses it to evaluate a block of samples in one go.

        Args:
            t: Times [s], shape (N,).

        Returns:
            New arrays ``(q_ref, v_ref, a_ref)``, each of shape (N, nv).
        """
        arg = np.multiply(self._omega, np.asarray(t, dtype=float)[:, None])
        arg += self.phase
        sin, cos = np.sin(arg), np.cos(arg)
        q_ref = np.multiply(self.amplitude, sin)
        q_ref += self.offset
        return q_ref, np.multiply(self._amp_v, cos), np.multiply(self._amp_a, sin)

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the reference."""
        return {
            "kind": "sine",
            "amplitude": self.amplitude.tolist(),
            "frequency": self.frequency.tolist(),
            "phase": self.phase.tolist(),
            "offset": self.offset.tolist(),
        }


class PaperReference(SineReference):
    """The paper's reference for the 2-link arm: ``q_ref = [sin(pi t), cos(pi t)]`` [rad].

    A :class:`SineReference` with amplitude 1 rad, frequency 0.5 Hz and phases
    ``[0, pi/2]``.
    """

    def __init__(self) -> None:
        super().__init__(amplitude=1.0, frequency=0.5, phase=[0.0, 0.5 * math.pi], offset=0.0)

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the reference."""
        return {"kind": "paper"}


class QuinticReference:
    """Rest-to-rest quintic from ``q0`` to ``q1`` over ``[t0, t1]``.

    ``q_ref = q0 + (q1 - q0) p(x)``, ``x = (t - t0) / (t1 - t0)``,
    ``p(x) = 10 x^3 - 15 x^4 + 6 x^5``: zero velocity and acceleration at both
    ends; ``q_ref = q0`` before ``t0`` and ``q1`` after ``t1``.

    Args:
        q0: Start [rad or m], shape (nv,) (or a scalar with ``nv``).
        q1: Goal [rad or m], same shape.
        t1: End time [s], > t0.
        t0: Start time [s].
        nv: Number of joints; needed only when ``q0`` and ``q1`` are scalars.

    Raises:
        ParameterError: Mismatched sizes, non-finite values or ``t1 <= t0``.
    """

    def __init__(
        self,
        q0: float | Sequence[float] | np.ndarray,
        q1: float | Sequence[float] | np.ndarray,
        t1: float,
        t0: float = 0.0,
        nv: int | None = None,
    ) -> None:
        self.nv = _infer_nv(nv, q0, q1)
        self.q0 = joint_array(q0, self.nv, "q0")
        self.q1 = joint_array(q1, self.nv, "q1")
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
            raise ParameterError(f"t0, t1: need finite t0 < t1 [s], got t0 = {t0}, t1 = {t1}")
        self.t0 = float(t0)
        self.t1 = float(t1)
        self._delta = self.q1 - self.q0
        self._q = np.empty(self.nv)
        self._v = np.zeros(self.nv)
        self._a = np.zeros(self.nv)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s]; see :meth:`Reference.sample`."""
        if t <= self.t0:
            self._q[:] = self.q0
            self._v.fill(0.0)
            self._a.fill(0.0)
        elif t >= self.t1:
            self._q[:] = self.q1
            self._v.fill(0.0)
            self._a.fill(0.0)
        else:
            # Scalar polynomial in Python floats, then three vector scalings.
            T = self.t1 - self.t0
            x = (t - self.t0) / T
            x2 = x * x
            x3 = x2 * x
            p = x3 * (10.0 - 15.0 * x + 6.0 * x2)
            dp = 30.0 * x2 * (1.0 - 2.0 * x + x2) / T
            ddp = 60.0 * x * (1.0 - 3.0 * x + 2.0 * x2) / (T * T)
            np.multiply(self._delta, p, out=self._q)
            self._q += self.q0
            np.multiply(self._delta, dp, out=self._v)
            np.multiply(self._delta, ddp, out=self._a)
        return self._q, self._v, self._a

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the reference."""
        return {
            "kind": "quintic",
            "q0": self.q0.tolist(),
            "q1": self.q1.tolist(),
            "t0": self.t0,
            "t1": self.t1,
        }


class WaypointsReference:
    """Joint-space waypoints interpolated by a cubic spline (SciPy's ``CubicSpline``).

    The spline passes through every waypoint with continuous position,
    velocity and acceleration. Before the first time the reference holds the
    first waypoint and after the last it holds the last one, at rest: with
    ``bc_type="clamped"`` (zero velocity at both ends) that hold is smooth;
    with ``"natural"`` (zero acceleration at both ends) the velocity jumps to
    zero at the ends.

    A cubic spline can overshoot between waypoints: check it against the joint
    limits (the configuration loader does).

    Args:
        times: Waypoint times [s], strictly increasing, at least 2.
        positions: Waypoints [rad or m], shape (len(times), nv).
        bc_type: ``"clamped"`` (default) or ``"natural"``.

    Raises:
        ParameterError: Fewer than 2 waypoints, times not strictly increasing
            or not finite, positions of the wrong shape or not finite, or an
            unknown ``bc_type``.
    """

    def __init__(
        self,
        times: Sequence[float] | np.ndarray,
        positions: Sequence[Sequence[float]] | np.ndarray,
        bc_type: str = "clamped",
    ) -> None:
        t = np.array(parameter("times", check_times, times, low=None))
        try:
            p = np.array(positions, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("positions: expected a list of rows of numbers") from None
        if p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] < 1:
            raise ParameterError(
                f"positions: expected {t.shape[0]} rows (one per time) of one value per joint, "
                f"got shape {p.shape}"
            )
        if not np.all(np.isfinite(p)):
            raise ParameterError(f"positions: values must be finite, got {p.tolist()}")
        if bc_type not in WAYPOINT_BOUNDARY_CONDITIONS:
            raise ParameterError(
                f"bc_type: '{bc_type}' unknown; accepted: {', '.join(WAYPOINT_BOUNDARY_CONDITIONS)}"
            )
        self.nv = int(p.shape[1])
        self.times = t
        self.positions = p
        self.bc_type = bc_type
        from scipy.interpolate import CubicSpline  # SciPy loads slowly; only waypoints need it

        self._spline = CubicSpline(t, p, axis=0, bc_type=bc_type)
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._t0 = float(t[0])
        self._t1 = float(t[-1])
        self._q = np.empty(self.nv)
        self._v = np.zeros(self.nv)
        self._a = np.zeros(self.nv)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s]; see :meth:`Reference.sample`."""
        if t <= self._t0:
            self._q[:] = self.positions[0]
            self._v.fill(0.0)
            self._a.fill(0.0)
        elif t >= self._t1:
            self._q[:] = self.positions[-1]
            self._v.fill(0.0)
            self._a.fill(0.0)
        else:
            self._q[:] = self._spline(t)
            self._v[:] = self._d1(t)
            self._a[:] = self._d2(t)
        return self._q, self._v, self._a

    def describe(self) -> dict[str, Any]:
        """Plain-data record of the reference."""
        return {
            "kind": "waypoints",
            "times": self.times.tolist(),
            "positions": self.positions.tolist(),
            "bc_type": self.bc_type,
        }


@dataclass(frozen=True)
class ReferenceContext:
    """What a reference kind may need besides its own keys.

    Attributes:
        nv: Number of joints.
        robot: The robot (the task-space kinds need it), or None.
        q0: The run's initial positions [rad or m], or None.
        v0: The run's initial velocities [rad/s or m/s], or None.
        rate: Control rate [Hz] (the task-space kinds are solved at it).
        duration: The run's duration [s], or None.
        home: Where a kind centres its motion by default (``robot.home()`` in
            a configuration), or None (0).
    """

    nv: int
    robot: RobotModel | None = None
    q0: Sequence[float] | np.ndarray | None = None
    v0: Sequence[float] | np.ndarray | None = None
    rate: float | None = None
    duration: float | None = None
    home: Sequence[float] | np.ndarray | None = None


class ReferenceParams(Params):
    """Base of the reference kinds' records: the keys of ``[reference]``.

    A kind subclasses it, declares its keys as fields, is registered in
    :data:`REFERENCES` and implements :meth:`build` (and :meth:`resolved`
    when a default depends on the run).
    """

    #: Default of ``blend`` [s] for this kind.
    default_blend: ClassVar[float] = DEFAULT_BLEND
    #: Whether the kind needs the robot (a task-space kind), not only its joint count.
    needs_robot: ClassVar[bool] = False

    blend: NonNegative | None = Field(
        None,
        description="[s] (0.5; 0 for paper and the task-space kinds): a reference that would "
        "start away from the initial state is blended in from it over blend seconds; 0 turns "
        "it off",
    )

    def resolved(self, ctx: ReferenceContext) -> Self:
        """This record with every default the run decides filled in."""
        return self.model_copy(
            update={"blend": self.default_blend if self.blend is None else self.blend}
        )

    def build(self, ctx: ReferenceContext) -> Reference:
        """The reference (without the blend; :func:`make_reference` adds it)."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """Plain data, ``blend`` last."""
        data = super().to_dict()
        if "blend" in data:
            data["blend"] = data.pop("blend")
        return data


REFERENCES: Registry[type[ReferenceParams]] = Registry("reference")
"""Reference kinds (``[reference] kind``): name to parameter record."""


@REFERENCES.register("paper")
class PaperParams(ReferenceParams):
    """The paper's ``q_ref = [sin(pi t), cos(pi t)]`` (2 joints); keeps its own start."""

    default_blend: ClassVar[float] = 0.0

    def build(self, ctx: ReferenceContext) -> Reference:
        if ctx.nv != 2:
            raise ParameterError(
                f"kind: 'paper' is defined for 2 joints, the robot has {ctx.nv}; use 'sine'"
            )
        return PaperReference()


@REFERENCES.register("sine")
class SineParams(ReferenceParams):
    """:class:`SineReference`: ``offset + amplitude sin(2 pi frequency t + phase)`` per joint."""

    amplitude: PerJoint = Field(0.3, description="[rad]")
    frequency: PerJointNonNegative = Field(0.5, description="[Hz]")
    phase: PerJoint = Field(0.0, description="[rad]")
    offset: PerJoint | None = Field(None, description="[rad] (home)")

    def resolved(self, ctx: ReferenceContext) -> Self:
        offset = (
            self.offset if self.offset is not None else (ctx.home if ctx.home is not None else 0.0)
        )
        update = {
            k: expand(np.asarray(v, dtype=float).tolist(), ctx.nv)
            for k, v in (
                ("amplitude", self.amplitude),
                ("frequency", self.frequency),
                ("phase", self.phase),
                ("offset", offset),
            )
        }
        return super().resolved(ctx).model_copy(update=update)

    def build(self, ctx: ReferenceContext) -> Reference:
        offset = 0.0 if self.offset is None else self.offset
        return SineReference(self.amplitude, self.frequency, self.phase, offset, nv=ctx.nv)


@REFERENCES.register("quintic")
class QuinticParams(ReferenceParams):
    """:class:`QuinticReference`: rest to rest from ``q0`` to ``q1`` over ``[t0, t1]``."""

    q0: PerJoint | None = Field(None, description="start [rad] (initial_q)")
    q1: PerJoint | None = Field(None, description="goal [rad] (q0 + 0.3)")
    t0: NonNegative = Field(0.0, description="[s]")
    t1: Number | None = Field(None, description="[s] (t0 + half the duration)")

    def resolved(self, ctx: ReferenceContext) -> Self:
        q0 = self.q0 if self.q0 is not None else ctx.q0
        if q0 is None:
            raise ParameterError("q0: required (the start [rad])")
        q0 = expand(np.asarray(q0, dtype=float).tolist(), ctx.nv)
        q1 = self.q1 if self.q1 is not None else (np.array(q0) + DEFAULT_AMPLITUDE).tolist()
        t1 = self.t1
        if t1 is None:
            if ctx.duration is None:
                raise ParameterError("t1: required (the end time [s])")
            t1 = self.t0 + 0.5 * ctx.duration
        if t1 <= self.t0:
            raise ParameterError(f"t1: must be > reference.t0 = {self.t0:g}, got {t1:g}")
        update = {"q0": q0, "q1": expand(q1, ctx.nv), "t1": float(t1)}
        return super().resolved(ctx).model_copy(update=update)

    def build(self, ctx: ReferenceContext) -> Reference:
        if self.q0 is None or self.q1 is None or self.t1 is None:
            return self.resolved(ctx).build(ctx)
        return QuinticReference(self.q0, self.q1, self.t1, self.t0, nv=ctx.nv)


def _bc_type(value: object) -> str:
    if not isinstance(value, str):
        fail(f"expected a string, got {describe(value)}")
    if value not in WAYPOINT_BOUNDARY_CONDITIONS:
        fail(f"'{value}' unknown; accepted: {', '.join(WAYPOINT_BOUNDARY_CONDITIONS)}")
    return value


@REFERENCES.register("waypoints")
class WaypointsParams(ReferenceParams):
    """:class:`WaypointsReference`: joint positions at times, through a cubic spline."""

    times: Times = Field(description="[s], at least 2, increasing")
    positions: list[list[float]] = Field(description="[rad] one row of joint positions per time")
    bc_type: Annotated[Literal["clamped", "natural"], BeforeValidator(_bc_type)] = Field(
        "clamped", description="clamped: zero velocity at both ends; natural: zero acceleration"
    )

    @field_validator("positions", mode="before")
    @classmethod
    def _rows(cls, value: object, info: ValidationInfo) -> list[list[float]]:
        n = len(info.data["times"]) if "times" in info.data else None
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, list | tuple) or (n is not None and len(value) != n):
            fail(f"expected {n} rows (one per time), got {describe(value)}")
        nv = (info.context or {}).get("nv")
        out = []
        for i, row in enumerate(value):
            values = joint_values(row, nv, at=f"[{i}]")
            out.append(expand(values, nv) if nv is not None else expand(values, 1))
        return out

    def build(self, ctx: ReferenceContext) -> Reference:
        reference = WaypointsReference(self.times, self.positions, self.bc_type)
        if reference.nv != ctx.nv:
            raise ParameterError(
                f"positions: rows have {reference.nv} values, the robot has {ctx.nv} joints"
            )
        return reference


def make_reference(
    kind: str,
    nv: int | RobotModel,
    *,
    start: tuple[Any, Any] | None = None,
    blend: float = DEFAULT_BLEND,
    **params: Any,
) -> Reference:
    """Build a reference by name, e.g. from a configuration file.

    Args:
        kind: A kind of :data:`REFERENCES`: ``"paper"`` (no parameters, nv =
            2), ``"sine"`` (:class:`SineParams`), ``"quintic"``
            (:class:`QuinticParams`), ``"waypoints"`` (:class:`WaypointsParams`),
            or a task-space kind: ``"cartesian"``
            (:class:`~stsmc_pin.cartesian.CartesianParams`) or ``"circle"``
            (:class:`~stsmc_pin.cartesian.CircleParams`).
        nv: Number of joints of the robot, or the robot itself
            (:class:`~stsmc_pin.robot.RobotModel`), which the task-space
            kinds need, e.g. ``make_reference("cartesian", robot, frame="tool0", ...)``.
        start: The robot's initial state ``(q0, v0)`` [rad, rad/s]: a
            reference that would start away from it is blended in from it
            over ``blend`` seconds (:func:`blend_in`). None: no blend.
        blend: Blend time [s] when ``start`` is given; 0 turns it off.
        **params: The kind's keys; for the task-space kinds also ``q0``
            (initial configuration), ``rate`` [Hz] and ``duration`` [s]
            (of the run), when they are not keys of the kind.

    Raises:
        ParameterError: Unknown kind, unknown or invalid parameter, a size
            that does not match ``nv``, a task-space kind given a number of
            joints, or an unreachable pose.
        MissingDependencyError: A task-space kind without pink installed.
    """
    record_type = REFERENCES.get(kind)
    robot = nv if isinstance(nv, RobotModel) else None
    n = nv.nv if isinstance(nv, RobotModel) else nv
    run = {
        k: params.pop(k)
        for k in ("q0", "rate", "duration")
        if k in params and k not in record_type.model_fields
    }
    try:
        record = record_type.from_dict(params, n)
    except ParameterError as exc:
        raise ParameterError(f"reference '{kind}': {exc}") from None
    ctx = ReferenceContext(nv=n, robot=robot, **run)
    reference = record.build(ctx)
    if start is None:
        return reference
    return blend_in(reference, start[0], start[1], blend)


class BlendedReference:
    """A reference started from the robot's initial state: ``q_ref = q_r + delta`` on ``[0, T]``.

    ``q_r`` is the wrapped reference and ``delta`` a quintic per joint, in
    ``x = t / T``::

        delta(x) = (1 - x)^3 (A + B x + C x^2)
        A = q0 - q_r(0),  B = 3 A + T (v0 - v_r(0)),  C = 6 A + 3 T (v0 - v_r(0)) - T^2 a_r(0) / 2

    so that ``q_ref(0) = q0``, ``v_ref(0) = v0``, ``a_ref(0) = 0`` (the arm starts
    where it is, with the velocity it has and no acceleration asked), and
    ``delta``, its velocity and its acceleration are zero at ``t = T``: the
    blended reference joins ``q_r`` with continuous position, velocity and
    acceleration and is ``q_r`` itself (the same numbers) from ``T`` on.
    During the blend it follows the shape of ``q_r``, offset by a correction
    that fades out smoothly.

    Args:
        reference: The reference to start from the initial state.
        q0: Initial positions [rad or m], shape (nv,).
        v0: Initial velocities [rad/s or m/s], shape (nv,).
        duration: Blend time ``T`` [s], > 0.

    Raises:
        ParameterError: Sizes that differ from ``reference.nv``, non-finite
            values or ``duration <= 0``.
    """

    def __init__(
        self,
        reference: Reference,
        q0: float | Sequence[float] | np.ndarray,
        v0: float | Sequence[float] | np.ndarray,
        duration: float,
    ) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ParameterError(f"blend: expected a finite time > 0 [s], got {duration!r}")
        self.reference = reference
        self.nv = reference.nv
        self.q0 = joint_array(q0, self.nv, "q0")
        self.v0 = joint_array(v0, self.nv, "v0")
        self.duration = T = float(duration)
        q_r, v_r, a_r = (x.copy() for x in reference.sample(0.0))
        A = self.q0 - q_r
        dv = T * (self.v0 - v_r)
        B = 3.0 * A + dv
        C = 6.0 * A + 3.0 * dv - 0.5 * T * T * a_r
        # delta(x) = sum c_k x^k: (1 - 3x + 3x^2 - x^3)(A + B x + C x^2), highest first.
        self._coef = np.stack(
            [-C, 3.0 * C - B, -3.0 * C + 3.0 * B - A, C - 3.0 * B + 3.0 * A, B - 3.0 * A, A]
        )
        self._dcoef = self._coef[:-1] * np.arange(5, 0, -1)[:, None] / T
        self._ddcoef = self._dcoef[:-1] * np.arange(4, 0, -1)[:, None] / T
        self._q = np.empty(self.nv)
        self._v = np.empty(self.nv)
        self._a = np.empty(self.nv)

    def _delta(self, x: np.ndarray, coef: np.ndarray) -> np.ndarray:
        """Horner's rule: ``sum coef[k] x^(n - k)`` for each row of ``x`` (shape (N, 1))."""
        out = np.broadcast_to(coef[0], (x.shape[0], self.nv)).copy()
        for c in coef[1:]:
            out *= x
            out += c
        return out

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference at time ``t`` [s]; see :meth:`Reference.sample`."""
        q_r, v_r, a_r = self.reference.sample(t)
        if not 0.0 <= t < self.duration:
            return q_r, v_r, a_r
        x = np.array([[t / self.duration]])
        np.add(q_r, self._delta(x, self._coef)[0], out=self._q)
        np.add(v_r, self._delta(x, self._dcoef)[0], out=self._v)
        np.add(a_r, self._delta(x, self._ddcoef)[0], out=self._a)
        return self._q, self._v, self._a

    def sample_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference on a time grid at once, the same numbers as :meth:`sample`.

        Args:
            t: Times [s], shape (N,).

        Returns:
            New arrays ``(q_ref, v_ref, a_ref)``, each of shape (N, nv).
        """
        times = np.asarray(t, dtype=float)
        many = getattr(self.reference, "sample_many", None)
        if many is not None:
            q_ref, v_ref, a_ref = (np.array(x, dtype=float) for x in many(times))
        else:
            rows = [tuple(x.copy() for x in self.reference.sample(float(tk))) for tk in times]
            q_ref, v_ref, a_ref = (
                np.array([r[i] for r in rows]).reshape(-1, self.nv) for i in range(3)
            )
        inside = (times >= 0.0) & (times < self.duration)
        if np.any(inside):
            x = (times[inside] / self.duration)[:, None]
            q_ref[inside] += self._delta(x, self._coef)
            v_ref[inside] += self._delta(x, self._dcoef)
            a_ref[inside] += self._delta(x, self._ddcoef)
        return q_ref, v_ref, a_ref

    def describe(self) -> dict[str, Any]:
        """Plain-data record: the wrapped reference's, plus the blend."""
        return {
            **self.reference.describe(),
            "blend": self.duration,
            "blend_q0": self.q0.tolist(),
            "blend_v0": self.v0.tolist(),
        }


def starts_with_jump(
    reference: Reference,
    q0: float | Sequence[float] | np.ndarray,
    v0: float | Sequence[float] | np.ndarray = 0.0,
) -> bool:
    """Whether ``reference`` starts away from ``(q0, v0)`` (by more than :data:`JUMP_TOLERANCE`)."""
    q_r, v_r, _ = reference.sample(0.0)
    q = joint_array(q0, reference.nv, "q0")
    v = joint_array(v0, reference.nv, "v0")
    return bool(
        np.max(np.abs(q_r - q)) > JUMP_TOLERANCE or np.max(np.abs(v_r - v)) > JUMP_TOLERANCE
    )


def blend_in(
    reference: Reference,
    q0: float | Sequence[float] | np.ndarray,
    v0: float | Sequence[float] | np.ndarray = 0.0,
    duration: float = DEFAULT_BLEND,
) -> Reference:
    """Start ``reference`` at the robot's initial state, if it would start with a jump.

    Args:
        reference: Any reference.
        q0: Initial positions [rad or m].
        v0: Initial velocities [rad/s or m/s] (default at rest).
        duration: Blend time [s] (:data:`DEFAULT_BLEND`); 0 turns the blend off.

    Returns:
        A :class:`BlendedReference` when ``reference`` starts away from
        ``(q0, v0)`` in position or velocity and ``duration > 0``, else
        ``reference`` itself.

    Raises:
        ParameterError: Wrong sizes, non-finite values or a negative duration.
    """
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ParameterError(f"blend: expected a finite time >= 0 [s], got {duration!r}")
    if duration == 0.0 or not starts_with_jump(reference, q0, v0):
        return reference
    return BlendedReference(reference, q0, v0, duration)


# The task-space kinds ("cartesian", "circle") are declared next to their code.
from stsmc_pin import cartesian as _cartesian  # noqa: E402, F401


def __getattr__(name: str) -> tuple[str, ...]:
    """``JOINT_KINDS``, ``TASK_KINDS``, ``REFERENCE_KINDS``: read from :data:`REFERENCES` when asked."""
    if name == "REFERENCE_KINDS":
        return REFERENCES.names()
    if name == "JOINT_KINDS":
        return tuple(k for k, p in REFERENCES.items() if not p.needs_robot)
    if name == "TASK_KINDS":
        return tuple(k for k, p in REFERENCES.items() if p.needs_robot)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
