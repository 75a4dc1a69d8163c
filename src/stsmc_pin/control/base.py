"""The interface every controller shares, so the simulator knows only this.

Also the last stage every controller of the package shares, compiled:
``tau = M0(q) a + nle0(q, v)``, and the checks of a step's arguments.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np
from numba.core.errors import TypingError

from stsmc_pin._jit import jit
from stsmc_pin.control._validate import joint_vector
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

STEP_ARGUMENTS = ("q", "v", "q_d", "v_d", "a_d", "M", "nle")
"""Array arguments of the compiled steps, in order (``M`` and ``nle`` from the robot)."""


@jit
def check_sizes(
    nv: int,
    q: np.ndarray,
    v: np.ndarray,
    q_d: np.ndarray,
    v_d: np.ndarray,
    a_d: np.ndarray,
    M: np.ndarray,
    nle: np.ndarray,
) -> int:
    """0 if every argument has ``nv`` entries (``M``: nv x nv), else the 1-based
    position in :data:`STEP_ARGUMENTS` of the first that has not."""
    if q.shape[0] != nv:
        return 1
    if v.shape[0] != nv:
        return 2
    if q_d.shape[0] != nv:
        return 3
    if v_d.shape[0] != nv:
        return 4
    if a_d.shape[0] != nv:
        return 5
    if M.shape[0] != nv or M.shape[1] != nv:
        return 6
    if nle.shape[0] != nv:
        return 7
    return 0


@jit
def computed_torque(M: np.ndarray, a: np.ndarray, nle: np.ndarray, tau: np.ndarray) -> None:
    """``tau = M a + nle`` [N m], reading only the upper triangle of the symmetric ``M``."""
    n = a.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += (M[i, j] if i <= j else M[j, i]) * a[j]
        tau[i] = acc + nle[i]


def as_step_arrays(nv: int, *args: object) -> tuple[np.ndarray, ...]:
    """The arguments of a step (:data:`STEP_ARGUMENTS`, or their first ones) as float arrays.

    Raises:
        ParameterError: Naming the first argument that is not numeric or not
            of shape (nv,) (``M``: (nv, nv)).
    """
    out = []
    for name, value in zip(STEP_ARGUMENTS, args, strict=False):
        if name == "M":
            array = np.asarray(value, dtype=float) if isinstance(value, np.ndarray) else None
            if array is None or array.shape != (nv, nv):
                raise ParameterError(f"M: expected a ({nv}, {nv}) float array, got {value!r}")
            out.append(array)
        else:
            out.append(joint_vector(value, nv, name))
    return tuple(out)


def size_error(bad: int, nv: int, args: tuple[object, ...]) -> ParameterError:
    """The error for the argument a compiled step reported (``bad``, 1-based)."""
    name, value = STEP_ARGUMENTS[bad - 1], args[bad - 1]
    shape = np.shape(cast(Any, value))
    expected = f"({nv}, {nv})" if name == "M" else f"({nv},) (one value per joint)"
    return ParameterError(f"{name}: expected shape {expected}, got shape {shape}")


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
        u: STA output per joint, the sliding rate ``ds/dt`` the step applies
            (with a torque limit binding: the rate the clipped torque gives on
            the model) [unit of s / s].
        saturated: Per joint, whether the torque was clipped to ``tau_max`` this step.
        saturation_count: Per joint, number of steps with a clipped torque since reset.
    """

    s: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    w: np.ndarray
    clamp_hit: np.ndarray
    clamp_count: np.ndarray
    switched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    saturation_count: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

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
            saturated=np.zeros(nv, dtype=bool),
            saturation_count=np.zeros(nv, dtype=np.int64),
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

    def reset(self, t0: float | None = None) -> None:
        """Return to the initial internal state (w = 0, gain schedules unswitched).

        Args:
            t0: The controller's start [s]; its time-varying parts (the gain
                ramp) run on ``t - t0``. None: the time of the first step.
        """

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
            t: Time of the sample [s], on any clock (the controller uses the
                time since its start, see :meth:`reset`).
            q: Measured positions [rad or m], shape (nv,).
            v: Measured velocities [rad/s or m/s], shape (nv,).
            q_d: Reference positions [rad or m], shape (nv,).
            v_d: Reference velocities [rad/s or m/s], shape (nv,).
            a_d: Reference accelerations [rad/s^2 or m/s^2], shape (nv,).

        Returns:
            Joint torques to hold until the next sample [N m or N], shape (nv,).
        """
        ...


Kernel = Callable[..., int]
"""A compiled step: ``kernel(t, h, q, v, q_d, v_d, a_d, M, nle, par, state, flags, ints)``
returns 0, or the 1-based position in :data:`STEP_ARGUMENTS` of an argument of
the wrong size (leaving the state unchanged)."""


class CompiledController:
    """A controller whose step is ``M0``, ``nle0`` from the robot, then one compiled kernel.

    Subclasses build the kernel's parameter and state arrays and call
    ``__init__``; :meth:`step` is shared. Each step calls
    ``robot.mass_matrix`` and ``robot.nle`` once and allocates no array.

    Time: the kernel receives ``t - t0``, the time since the controller's
    start, ``t0`` given to :meth:`reset` or else the time of the first step
    after it; so ``t`` may be any clock (e.g. ``time.monotonic()``).

    The returned torque is the controller's own buffer, the same array at
    every step and overwritten by the next one: send or copy it before
    calling :meth:`step` again.

    Args:
        robot: Nominal model (M0, C0, G0).
        dt: Sample period [s] (validated by the subclass).
        kernel: The compiled step (:data:`Kernel`).
        par: Parameters, float (rows, nv), read-only.
        state: Float state (rows, nv); ``state[tau_row]`` receives the torque.
        flags: Boolean state (rows, nv).
        ints: Integer state and codes.
        tau_row: Row of ``state`` holding the torque.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        kernel: Kernel,
        par: np.ndarray,
        state: np.ndarray,
        flags: np.ndarray,
        ints: np.ndarray,
        tau_row: int,
    ) -> None:
        self.robot = robot
        self.dt = dt
        par.flags.writeable = False
        self._kernel = kernel
        self._par, self._state, self._flags, self._ints = par, state, flags, ints
        self._tau = state[tau_row]
        self._t0: float | None = None

    def _start(self, t0: float | None) -> None:
        """Set the controller's start time (None: the next step's time)."""
        self._t0 = None if t0 is None else float(t0)

    def warm_up(self) -> None:
        """Compile (or load from Numba's cache) the step, then :meth:`reset`.

        One step at ``robot.home()`` at rest, on a reference at rest there;
        call it before a real-time loop so its first sample is not the one
        that compiles (about 1-2 s without a cache).
        """
        q = self.robot.home()
        zero = np.zeros(self.robot.nv)
        self.step(0.0, q, zero, q, zero, zero)
        self.reset()

    def reset(self, t0: float | None = None) -> None:
        """Back to the initial state; ``t0``: the controller's start [s] (None: first step)."""
        self._start(t0)

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_d: np.ndarray,
        v_d: np.ndarray,
        a_d: np.ndarray,
    ) -> np.ndarray:
        """One control sample (see :class:`Controller`).

        Returns:
            Torque [N m or N], shape (nv,). The array is the controller's own
            buffer, overwritten by the next step: copy it to keep it.

        Raises:
            ParameterError: An argument that is not numeric or not of size nv.
        """
        robot = self.robot
        if self._t0 is None:
            self._t0 = float(t)
        t = float(t) - self._t0
        try:
            M, nle = robot.mass_matrix(q), robot.nle(q, v)
        except (TypeError, ValueError, RuntimeError):  # Pinocchio refused q or v
            q, v = as_step_arrays(robot.nv, q, v)  # or raises naming the argument
            M, nle = robot.mass_matrix(q), robot.nle(q, v)
        try:
            bad = self._kernel(
                t, self.dt, q, v, q_d, v_d, a_d, M, nle, self._par, self._state,
                self._flags, self._ints,
            )  # fmt: skip
        except TypingError:  # not float arrays: convert, or say which argument is wrong
            q, v, q_d, v_d, a_d, M, nle = as_step_arrays(robot.nv, q, v, q_d, v_d, a_d, M, nle)
            bad = self._kernel(
                t, self.dt, q, v, q_d, v_d, a_d, M, nle, self._par, self._state,
                self._flags, self._ints,
            )  # fmt: skip
        if bad:
            raise size_error(bad, robot.nv, (q, v, q_d, v_d, a_d, M, nle))
        return self._tau
