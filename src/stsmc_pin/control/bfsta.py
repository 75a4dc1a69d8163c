"""The BF-STA-TSMC controller: sliding surface + STA gains + sampled STA step.

One sample, per joint (the equations of docs/theory.md)::

    e = q - q_d, de = v - v_d, s = phi(e, de)          (surface.py)
    k1, k2 = gain law at (t, s)                        (gains.py)
    u, w = STA step from (s, w)                        (sta.py)
    a = a_d + a_eq(e, de) + b_in(e, de) u              (surface.py)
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

Use delay compensation only when the loop really has that sample of delay.
Measured on the paper's case at 1 kHz (RK4 plant, paper disturbance): with a
one-sample delay, "implicit" without compensation hits the clamp and
diverges, with it the RMS error after 1 s is about 3e-5 rad; without delay,
compensation makes the deadbeat inner loop ``u_k = -s_k / h - u_(k-1)``
unstable (root -1.618) and the run diverges. On a delayed plant the
compensated "implicit" level is about ``2 h |delta|`` (the prediction ignores
the disturbance), "implicit-dc" keeps about ``h^2 |d delta / dt|``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np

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
from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.control.gains import BarrierGainParams, BarrierGains, FixedGainParams, FixedGains
from stsmc_pin.control.sta import DISCRETIZATIONS, StaStep
from stsmc_pin.control.surface import SurfaceParams, make_surface, surface_params_from_dict
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

DEFAULT_DISCRETIZATION = "implicit"
"""The STA discretization used unless one is given. Chosen over
``"implicit-dc"`` by closed-loop measurement: implicit-dc is far more accurate
(RMS error after 1 s of about 2e-8 rad against 1e-5 on the paper's case, 2e-7
against 1e-4 on the Panda with a 20 % heavier plant) but it differentiates s,
so it amplifies measurement noise (2.5x the torque ripple), and it diverges
when the model is more than about 4/3 of the plant's inertia, where implicit
holds to about 2x. The default favours robustness; pick implicit-dc for
accuracy on a well-measured arm whose model is not heavier than the plant."""


def check_dt(dt: object) -> float:
    """Validate a sample period [s] (finite, > 0).

    Raises:
        ParameterError: Naming ``dt``.
    """
    return scalar(dt, "dt", lambda x: x > 0, "> 0 [s]")


def check_discretization(discretization: object) -> str:
    """Validate an STA discretization name.

    Raises:
        ParameterError: Listing the accepted names.
    """
    return choice(discretization, "discretization", DISCRETIZATIONS)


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


class SlidingStaController:
    """Surface + gain law + sampled STA + computed torque on the nominal model.

    Implements :class:`~stsmc_pin.control.base.Controller`. Each
    :meth:`step` calls ``robot.mass_matrix`` and ``robot.nle`` once and
    allocates no array.

    Subclasses set :attr:`params_type` (their parameter record) and
    :attr:`gains_law` (the runtime gain law built from ``params.gains``).

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s].
        params: The controller's parameter record (:attr:`params_type`).

    Attributes:
        signals: Signals of the last step. Its arrays are the controller's own
            buffers, updated in place: copy them to keep them.

    Raises:
        ParameterError: Invalid ``dt``, a record of the wrong type, or a
            per-joint parameter whose length is not ``robot.nv``.
    """

    kind: ClassVar[str]
    params_type: ClassVar[type[StaParams[Any]]]
    gains_law: ClassVar[type[BarrierGains] | type[FixedGains]]

    def __init__(self, robot: RobotModel, dt: float, params: StaParams[Any]) -> None:
        if not isinstance(params, self.params_type):
            raise ParameterError(f"params: expected {self.params_type.__name__}, got {params!r}")
        self.params = params
        discretization = params.discretization
        gains = self.gains_law(params.gains, robot.nv)
        nv = robot.nv
        self.robot = robot
        self.dt = check_dt(dt)
        self.discretization = discretization
        self.delay_compensation = params.delay_compensation
        self.surface = make_surface(params.surface, nv)
        self.gains = gains
        self._w0 = joint_array(params.w0, nv, "w0")
        self._sta = StaStep(nv)
        self._implicit = discretization != "explicit"
        self._dc = discretization == "implicit-dc"
        self._e = np.zeros(nv)
        self._de = np.zeros(nv)
        self._s0 = np.zeros(nv)  # s the step starts from (predicted with delay compensation)
        self._s_prev = np.zeros(nv)
        self._d = np.zeros(nv)
        self._w = self._w0.copy()
        self._u = np.zeros(nv)
        self._u_prev = np.zeros(nv)
        self._u_prev2 = np.zeros(nv)
        self._a = np.zeros(nv)
        self._tau = np.zeros(nv)
        self._have_prev = False
        self.signals = ControllerSignals(
            s=self.surface.s,
            k1=gains.k1,
            k2=gains.k2,
            w=self._w,
            clamp_hit=gains.clamp_hit,
            clamp_count=gains.clamp_count,
            switched=gains.switched,
            u=self._u,
        )

    def reset(self) -> None:
        """Back to the initial state: ``w = w0``, no history, gains unswitched."""
        np.copyto(self._w, self._w0)
        for buf in (self._u, self._u_prev, self._u_prev2, self._s_prev, self._d, self.surface.s):
            buf.fill(0.0)
        self._have_prev = False
        self.gains.reset()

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
            Torque [N m or N], shape (nv,). The array is the controller's own
            buffer, overwritten by the next step: copy it to keep it.
        """
        h = self.dt
        np.subtract(q, q_d, out=self._e)
        np.subtract(v, v_d, out=self._de)
        surf = self.surface
        surf.update(self._e, self._de)
        s = surf.s
        u = self._u
        if self.delay_compensation:
            np.copyto(self._u_prev2, self._u_prev)
        if self.delay_compensation or self._dc:
            np.copyto(self._u_prev, u)  # u_(k-1); u is overwritten below
        d: np.ndarray | None = None
        if self._dc:
            d = self._d
            if self._have_prev:
                np.subtract(s, self._s_prev, out=d)
                d /= h
                d -= self._u_prev2 if self.delay_compensation else self._u_prev
            np.copyto(self._s_prev, s)
            self._have_prev = True
        s0 = s
        if self.delay_compensation:
            s0 = self._s0
            np.multiply(self._u_prev, h, out=s0)
            s0 += s
            if d is not None:
                np.multiply(d, h, out=self._a)  # _a is free until surf.command
                s0 += self._a
        gains = self.gains
        gains.update(t, s0)
        if self._implicit:
            self._sta.implicit(s0, self._w, h, gains.k1, gains.k2, u, self._w, d=d)
        else:
            self._sta.explicit(s0, self._w, h, gains.k1, gains.k2, u, self._w)
        a = surf.command(a_d, u, self._a)
        tau = self._tau
        np.dot(self.robot.mass_matrix(q), a, out=tau)  # before nle, which shares data
        tau += self.robot.nle(q, v)
        return tau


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
    gains_law = BarrierGains
