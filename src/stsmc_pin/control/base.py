"""The interface every controller shares, so the simulator knows only this.

Also the last stage every controller of the package shares, compiled:
``tau = M0(q) a + nle0(q, v)``, the checks of a step's arguments, and the
record a compiled step reads and writes (:class:`ControllerRecord`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, cast

import numpy as np
from numba.core import types
from numba.core.errors import TypingError
from numba.experimental import structref
from numba.extending import typeof_impl

from stsmc_pin._jit import JIT_ENABLED, jit
from stsmc_pin.control._validate import joint_vector
from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

STEP_ARGUMENTS = ("q", "v", "q_ref", "v_ref", "a_ref", "M", "nle")
"""Array arguments of the compiled steps, in order (``M`` and ``nle`` from the robot)."""


@jit
def check_sizes(
    nv: int,
    q: np.ndarray,
    v: np.ndarray,
    q_ref: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    M: np.ndarray,
    nle: np.ndarray,
) -> int:
    """0 if every argument has ``nv`` entries (``M``: nv x nv), else the 1-based
    position in :data:`STEP_ARGUMENTS` of the first that has not."""
    if q.shape[0] != nv:
        return 1
    if v.shape[0] != nv:
        return 2
    if q_ref.shape[0] != nv:
        return 3
    if v_ref.shape[0] != nv:
        return 4
    if a_ref.shape[0] != nv:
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


#: The former keywords of a step, by their new name.
OLD_REFERENCE_NAMES = {"q_d": "q_ref", "v_d": "v_ref", "a_d": "a_ref"}


def renamed_reference(
    q_ref: np.ndarray | None,
    v_ref: np.ndarray | None,
    a_ref: np.ndarray | None,
    old_names: dict[str, np.ndarray],
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """The reference of a step called with the old keywords ``q_d``, ``v_d``, ``a_d``.

    Raises:
        TypeError: An unknown keyword, or one reference given under both names.
    """
    given = {"q_ref": q_ref, "v_ref": v_ref, "a_ref": a_ref}
    for old, value in old_names.items():
        new = OLD_REFERENCE_NAMES.get(old)
        if new is None:
            raise TypeError(f"step() got an unexpected keyword argument '{old}'")
        if given[new] is not None:
            raise TypeError(f"step() got {new} and its old name {old}: give {new} alone")
        given[new] = value
    renamed = ", ".join(f"{old} is now {OLD_REFERENCE_NAMES[old]}" for old in old_names)
    warnings.warn(f"step(): the keyword {renamed}", DeprecationWarning, stacklevel=3)
    return given["q_ref"], given["v_ref"], given["a_ref"]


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
        q_ref: np.ndarray,
        v_ref: np.ndarray,
        a_ref: np.ndarray,
    ) -> np.ndarray:
        """One control sample.

        Args:
            t: Time of the sample [s], on any clock (the controller uses the
                time since its start, see :meth:`reset`).
            q: Measured positions [rad or m], shape (nv,).
            v: Measured velocities [rad/s or m/s], shape (nv,).
            q_ref: Reference positions [rad or m], shape (nv,).
            v_ref: Reference velocities [rad/s or m/s], shape (nv,).
            a_ref: Reference accelerations [rad/s^2 or m/s^2], shape (nv,).

        Returns:
            Joint torques to hold until the next sample [N m or N], shape (nv,).
        """
        ...


@structref.register
class ControllerRecordType(types.StructRef):
    """Numba's type of a :class:`ControllerRecord`: one per type of its law and state."""

    def preprocess_fields(self, fields: Any) -> tuple[tuple[str, Any], ...]:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


_RECORD_FIELDS = ("law", "state", "have_prev", "limited")


class _PlainRecord:
    """:class:`ControllerRecord` under ``NUMBA_DISABLE_JIT=1``: the same fields, in Python."""

    def __init__(self, law: NamedTuple, state: NamedTuple, have_prev: bool, limited: bool) -> None:
        self.law, self.state, self.have_prev, self.limited = law, state, have_prev, limited


class _TypedProxy(structref.StructRefProxy):
    """A ``StructRef`` proxy whose Numba type is a slot, read in C at each call.

    Numba's dispatcher types an argument it has no fast path for by reading
    its ``_numba_type_``; the base class's is a property, Python code run at
    every call of a compiled function that takes the record.
    """

    __slots__ = ("_numba_type_",)

    @classmethod
    def _numba_box_(cls, ty: types.StructRef, mi: Any) -> Any:  # noqa: D102
        instance = super()._numba_box_(ty, mi)
        instance._numba_type_ = ty
        return instance


class ControllerRecord(_TypedProxy):
    """What a compiled step reads and writes, passed to it by reference.

    A Numba ``StructRef`` (a plain object under ``NUMBA_DISABLE_JIT=1``),
    so a step's call costs one argument however many fields it has; its
    Numba type is that of its fields, so each kind of law (surface, gain law,
    STA step object) has its own machine code. Built as
    ``ControllerRecord(law, state)``.

    Attributes:
        law: The law's parameters, a ``NamedTuple`` of records and per-joint
            arrays (read only).
        state: The law's state, a ``NamedTuple`` of arrays the step updates
            in place (the controller keeps the same arrays for its signals).
        have_prev: Whether a previous sample exists (its history is valid).
        limited: Whether the torque was limited at the last sample.
    """

    law: Any
    state: Any
    have_prev: bool
    limited: bool

    def __new__(cls, law: NamedTuple, state: NamedTuple) -> ControllerRecord:  # noqa: D102
        if JIT_ENABLED:
            return cast(ControllerRecord, _new_record(law, state))
        return cast(ControllerRecord, _PlainRecord(law, state, False, False))


structref.define_proxy(ControllerRecord, ControllerRecordType, list(_RECORD_FIELDS))


@typeof_impl.register(ControllerRecord)
def _typeof_record(val: ControllerRecord, c: object) -> ControllerRecordType:
    """The record's Numba type, straight away (Numba's generic lookup tries other protocols first)."""
    return val._type  # type: ignore[attr-defined]


@jit
def _new_record(law: NamedTuple, state: NamedTuple) -> ControllerRecord:
    """The record, built compiled (so that its constructor is cached on disk too)."""
    return ControllerRecord(law, state, False, False)  # type: ignore[call-arg]


@jit
def set_history(record: ControllerRecord, have_prev: bool, limited: bool) -> None:
    """Set the record's flags (``False, False``: forget the previous sample)."""
    record.have_prev = have_prev
    record.limited = limited


@jit
def history(record: ControllerRecord) -> tuple[bool, bool]:
    """The record's flags ``(have_prev, limited)``."""
    return record.have_prev, record.limited


def _freeze(record: tuple[Any, ...]) -> None:
    """Make every array of a record, nested records too, read-only."""
    for value in record:
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
        elif isinstance(value, tuple):
            _freeze(value)


Kernel = Callable[..., int]
"""A compiled step: ``kernel(t, q, v, q_ref, v_ref, a_ref, M, nle, record)`` (``record``: a
:class:`ControllerRecord`) returns 0, or the 1-based position in
:data:`STEP_ARGUMENTS` of an argument of the wrong size (leaving the state unchanged)."""


class CompiledController:
    """A controller whose step is ``M0``, ``nle0`` from the robot, then one compiled kernel.

    Subclasses build the kernel's law and state records and call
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
        law: The law's parameters (a ``NamedTuple``), read-only.
        state: The law's state (a ``NamedTuple`` of arrays); ``state.tau``
            receives the torque.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        kernel: Kernel,
        law: NamedTuple,
        state: NamedTuple,
    ) -> None:
        self.robot = robot
        self.dt = dt
        _freeze(law)
        self._kernel = kernel
        self._law, self._state = law, state
        self._record = ControllerRecord(law, state)
        self._tau: np.ndarray = state.tau  # type: ignore[attr-defined]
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
        """Back to the initial state; ``t0``: the controller's start [s] (None: first step).

        Every array of the state is zeroed and the history forgotten;
        subclasses then set their own initial values.
        """
        for array in self._state:
            array[...] = 0
        set_history(self._record, False, False)
        self._start(t0)

    def __getstate__(self) -> dict[str, Any]:
        """For copy and pickle: everything but the record, which refers to the law and state."""
        state = dict(self.__dict__)
        state["_record"] = history(state["_record"])
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """The copy's record, built on the copy's own law and state arrays."""
        flags = state.pop("_record")
        self.__dict__.update(state)
        _freeze(self._law)
        self._record = ControllerRecord(self._law, self._state)
        set_history(self._record, *flags)

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        q_ref: np.ndarray | None = None,
        v_ref: np.ndarray | None = None,
        a_ref: np.ndarray | None = None,
        **old_names: np.ndarray,
    ) -> np.ndarray:
        """One control sample (see :class:`Controller`).

        The former keywords ``q_d``, ``v_d``, ``a_d`` still work for
        ``q_ref``, ``v_ref``, ``a_ref``, with a DeprecationWarning.

        Returns:
            Torque [N m or N], shape (nv,). The array is the controller's own
            buffer, overwritten by the next step: copy it to keep it.

        Raises:
            ParameterError: An argument that is not numeric or not of size nv.
            TypeError: An unknown keyword, or a reference given under both names.
        """
        if old_names:
            q_ref, v_ref, a_ref = renamed_reference(q_ref, v_ref, a_ref, old_names)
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
            bad = self._kernel(t, q, v, q_ref, v_ref, a_ref, M, nle, self._record)
        except TypingError:  # not float arrays: convert, or say which argument is wrong
            q, v, q_ref, v_ref, a_ref, M, nle = as_step_arrays(
                robot.nv, q, v, q_ref, v_ref, a_ref, M, nle
            )
            bad = self._kernel(t, q, v, q_ref, v_ref, a_ref, M, nle, self._record)
        if bad:
            raise size_error(bad, robot.nv, (q, v, q_ref, v_ref, a_ref, M, nle))
        return self._tau
