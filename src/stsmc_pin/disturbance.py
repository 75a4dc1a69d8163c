"""External disturbance torques ``tau_d(t)`` [N m], added to the plant's input.

Every disturbance has ``nv``, ``is_zero`` (the simulator skips a zero one),
``__call__(t)`` returning ``tau_d`` in an array it owns (overwritten by the
next call: copy it to keep it) and ``describe()``. The package's own also
have ``sample_many(t)``, ``tau_d`` at many times at once (the same numbers:
both evaluate one compiled formula). The simulator's integrators call
``__call__`` at each Runge-Kutta stage's time, which an adaptive step
only knows when it takes it.

- :class:`PaperDisturbance` (``"paper"``): ``[sin(20 / (pi t)), cos(20 / (pi t))]``,
  the paper's printed disturbance, singular at t = 0: its argument is held at
  its value for t = 1 ms when t < 1 ms. For ``nv != 2`` joint ``i`` (from 0)
  gets the sine when ``i`` is even and the cosine when ``i`` is odd.
- :class:`SineDisturbance` (``"sine"``): ``amplitude sin(2 pi frequency t + phase)``.
- :class:`NoDisturbance` (``"none"``): zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from pydantic import Field

from stsmc_pin._jit import fmax, jit
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import Params, PerJoint, PerJointNonNegative, joint_array
from stsmc_pin.registry import Registry

#: Below this time the paper disturbance's argument is held [s].
PAPER_HOLD_TIME = 1e-3


class Disturbance(Protocol):
    """An external joint torque as a function of time.

    A disturbance may also offer ``sample_many(t) -> (len(t), nv)`` with the
    same numbers as ``__call__`` at each time, to evaluate many times in
    one call.

    Attributes:
        nv: Number of joints.
        is_zero: True when the disturbance is identically zero.
    """

    nv: int
    is_zero: bool

    def __call__(self, t: float) -> np.ndarray:
        """``tau_d(t)`` [N m], shape (nv,), owned by the disturbance."""
        ...

    def describe(self) -> dict[str, Any]:
        """Plain-data record (``kind`` plus parameters)."""
        ...


def _check_nv(nv: int) -> int:
    if isinstance(nv, bool) or not isinstance(nv, int | np.integer) or nv < 1:
        raise ParameterError(f"nv: expected a positive integer, got {nv!r}")
    return int(nv)


class NoDisturbance:
    """Zero disturbance.

    Args:
        nv: Number of joints.

    Raises:
        ParameterError: ``nv`` is not a positive integer (a bool is refused).
    """

    is_zero = True

    def __init__(self, nv: int) -> None:
        self.nv = _check_nv(nv)
        self._out = np.zeros(self.nv)

    def __call__(self, t: float) -> np.ndarray:
        """Zeros, shape (nv,) [N m]."""
        return self._out

    def describe(self) -> dict[str, Any]:
        """Plain-data record."""
        return {"kind": "none"}


class PaperDisturbance:
    """The paper's disturbance ``amplitude [sin(20 / (pi t)), cos(20 / (pi t))]`` [N m].

    For t < 1 ms the argument is held at ``20 / (pi 1e-3)`` (the printed
    formula is singular at t = 0). For ``nv != 2`` joint ``i`` (from 0) gets
    the sine when ``i`` is even and the cosine when ``i`` is odd.

    Args:
        nv: Number of joints.
        amplitude: Amplitude per joint or for all [N m] (1 in the paper).

    Raises:
        ParameterError: ``nv`` is not a positive integer (a bool is refused),
            or ``amplitude`` is not a real scalar or ``nv`` reals, or is not
            finite.
    """

    is_zero = False

    def __init__(self, nv: int = 2, amplitude: float | Sequence[float] | np.ndarray = 1.0) -> None:
        self.nv = _check_nv(nv)
        self.amplitude = joint_array(amplitude, self.nv, "amplitude")
        self._t = np.zeros(1)
        self._out2 = np.empty((1, self.nv))
        self._out = self._out2[0]

    def __call__(self, t: float) -> np.ndarray:
        """``tau_d(t)`` [N m], shape (nv,)."""
        self._t[0] = t
        _paper_many(self._t, self.amplitude, self._out2)
        return self._out

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """``tau_d`` at each time of ``t`` [s], shape (len(t), nv) [N m]."""
        t = np.ascontiguousarray(t, dtype=float)
        out = np.empty((t.shape[0], self.nv))
        _paper_many(t, self.amplitude, out)
        return out

    def describe(self) -> dict[str, Any]:
        """Plain-data record."""
        return {"kind": "paper", "amplitude": self.amplitude.tolist()}


@jit
def _paper_many(t: np.ndarray, amplitude: np.ndarray, out: np.ndarray) -> None:
    for i in range(t.shape[0]):
        arg = 20.0 / (math.pi * fmax(t[i], PAPER_HOLD_TIME))
        s, c = math.sin(arg), math.cos(arg)
        for j in range(amplitude.shape[0]):
            out[i, j] = amplitude[j] * (s if j % 2 == 0 else c)


class SineDisturbance:
    """``tau_d = amplitude sin(2 pi frequency t + phase)`` per joint [N m].

    Args:
        nv: Number of joints.
        amplitude: Amplitude [N m], scalar or per joint.
        frequency: Frequency [Hz], >= 0, scalar or per joint.
        phase: Phase [rad], scalar or per joint (``[0, pi/2]`` gives a sine and
            a cosine, like the paper's).

    Raises:
        ParameterError: ``nv`` is not a positive integer; an amplitude,
            frequency or phase that is not a real scalar or ``nv`` reals, or
            is not finite; or a negative frequency.
    """

    is_zero = False

    def __init__(
        self,
        nv: int,
        amplitude: float | Sequence[float] | np.ndarray = 1.0,
        frequency: float | Sequence[float] | np.ndarray = 10.0,
        phase: float | Sequence[float] | np.ndarray = 0.0,
    ) -> None:
        self.nv = _check_nv(nv)
        self.amplitude = joint_array(amplitude, self.nv, "amplitude")
        self.frequency = joint_array(frequency, self.nv, "frequency")
        self.phase = joint_array(phase, self.nv, "phase")
        if np.any(self.frequency < 0.0):
            raise ParameterError(f"frequency: must be >= 0 [Hz], got {self.frequency.tolist()}")
        self._omega = 2.0 * math.pi * self.frequency
        self._t = np.zeros(1)
        self._out2 = np.empty((1, self.nv))
        self._out = self._out2[0]

    def __call__(self, t: float) -> np.ndarray:
        """``tau_d(t)`` [N m], shape (nv,)."""
        self._t[0] = t
        _sine_many(self._t, self._omega, self.phase, self.amplitude, self._out2)
        return self._out

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """``tau_d`` at each time of ``t`` [s], shape (len(t), nv) [N m]."""
        t = np.ascontiguousarray(t, dtype=float)
        out = np.empty((t.shape[0], self.nv))
        _sine_many(t, self._omega, self.phase, self.amplitude, out)
        return out

    def describe(self) -> dict[str, Any]:
        """Plain-data record."""
        return {
            "kind": "sine",
            "amplitude": self.amplitude.tolist(),
            "frequency": self.frequency.tolist(),
            "phase": self.phase.tolist(),
        }


@jit
def _sine_many(
    t: np.ndarray, omega: np.ndarray, phase: np.ndarray, amplitude: np.ndarray, out: np.ndarray
) -> None:
    for i in range(t.shape[0]):
        for j in range(omega.shape[0]):
            out[i, j] = amplitude[j] * math.sin(omega[j] * t[i] + phase[j])


class DisturbanceParams(Params):
    """Base of the disturbance kinds' records: the keys of ``[disturbance]``."""

    def build(self, nv: int) -> Disturbance:
        """The disturbance on an ``nv``-joint arm."""
        raise NotImplementedError


DISTURBANCES: Registry[type[DisturbanceParams]] = Registry("disturbance")
"""Disturbance kinds (``[disturbance] kind``): name to parameter record."""


@DISTURBANCES.register("paper")
class PaperDisturbanceParams(DisturbanceParams):
    """:class:`PaperDisturbance`."""

    amplitude: PerJoint = Field(1.0, description="[N m]")

    def build(self, nv: int) -> Disturbance:
        return PaperDisturbance(nv, self.amplitude)


@DISTURBANCES.register("sine")
class SineDisturbanceParams(DisturbanceParams):
    """:class:`SineDisturbance`."""

    amplitude: PerJoint = Field(1.0, description="[N m]")
    frequency: PerJointNonNegative = Field(10.0, description="[Hz]")
    phase: PerJoint = Field(0.0, description="[rad]")

    def build(self, nv: int) -> Disturbance:
        return SineDisturbance(nv, self.amplitude, self.frequency, self.phase)


@DISTURBANCES.register("none")
class NoDisturbanceParams(DisturbanceParams):
    """:class:`NoDisturbance`."""

    def build(self, nv: int) -> Disturbance:
        return NoDisturbance(nv)


def make_disturbance(kind: str, nv: int, **params: Any) -> Disturbance:
    """Build a disturbance by name, e.g. from a configuration file.

    Args:
        kind: A kind of :data:`DISTURBANCES`: ``"paper"``, ``"sine"`` or ``"none"``.
        nv: Number of joints of the robot.
        **params: The kind's keys (``amplitude``, ``frequency``, ``phase``;
            none for ``"none"``).

    Raises:
        ParameterError: Unknown kind, unknown or invalid parameter.
    """
    record_type = DISTURBANCES.get(kind)
    try:
        record = record_type.from_dict(params, _check_nv(nv))
    except ParameterError as exc:
        raise ParameterError(f"disturbance '{kind}': {exc}") from None
    return record.build(nv)


def __getattr__(name: str) -> tuple[str, ...]:
    """``DISTURBANCE_KINDS``: the kinds of :data:`DISTURBANCES` when asked."""
    if name == "DISTURBANCE_KINDS":
        return DISTURBANCES.names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
