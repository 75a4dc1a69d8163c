"""STA gains: the ramp-then-barrier schedule of BF-STA, and constant gains.

For each joint and each STA gain ``k_j`` (j = 1, 2):

    k_j = rho_j t + zeta_j                          before the switch
    k_j = eps_j b_j / (eps_j - min(|s|, (1 - delta) eps_j))   after it

The switch is per joint and shared by both gains. With
``eps_sw = min(eps_1, eps_2)`` (so both barriers are finite at the switch):

* ``"latch"`` (default): a joint switches at the first sample with
  ``t >= t1`` and ``|s| < eps_sw``, and keeps the ramp until then;
* ``"time"``: every joint switches at ``t >= t1``, whatever ``|s|``;
* ``"event"`` (Obeid et al., Automatica 2018): a joint switches at the first
  sample with ``|s| <= eps_sw / 2``; ``t1`` is not used.

Once switched a joint stays switched until ``reset()`` (in ``"time"`` mode
this is the same as ``t >= t1`` for increasing ``t``). Inside the barrier
``|s|`` is clamped at ``(1 - delta) eps_j`` so the gain stays finite; the
clamp is reported per joint and counted.

Gains are in the units of the sliding variable: with the terminal surface
(``s`` in [rad/s]) ``k1`` is in [(rad/s)^(1/2) / s] and ``k2`` in [rad/s^3],
acceleration units, hence independent of the robot's inertia.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from stsmc_pin._jit import fmin, jit, kind_function
from stsmc_pin.control._validate import (
    PerJoint,
    PerJointLike,
    check_keys,
    choice,
    from_fields,
    joint_vector,
    per_joint,
    plain_fields,
    scalar,
)
from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_array

SWITCH_MODES = ("latch", "time", "event")
"""Accepted values of :attr:`BarrierGainParams.mode`."""


@dataclass(frozen=True)
class GainScheduleParams:
    """Ramp-then-barrier schedule of one STA gain, per joint.

    Attributes:
        rho: Ramp slope, >= 0 [gain unit / s] (the paper's L1).
        zeta: Ramp intercept, > 0 [gain unit] (the paper's L0).
        b: Barrier value at ``s = 0``, > 0 [gain unit].
        eps: Barrier half-width, > 0 [unit of s].

    Each value is a number (every joint) or a list with one per joint; the
    list's length is checked against the robot when the gains are built.

    Raises:
        ParameterError: A value that is a bool, not a real number or a 1-D
            list of reals, an empty list, non-finite, or out of its range
            (``rho < 0``, or ``zeta``, ``b`` or ``eps`` <= 0); the message
            names the parameter.
    """

    rho: PerJoint
    zeta: PerJoint
    b: PerJoint
    eps: PerJoint

    def __init__(
        self, rho: PerJointLike, zeta: PerJointLike, b: PerJointLike, eps: PerJointLike
    ) -> None:
        object.__setattr__(self, "rho", per_joint(rho, "rho", lambda x: x >= 0, ">= 0"))
        object.__setattr__(self, "zeta", per_joint(zeta, "zeta", lambda x: x > 0, "> 0"))
        object.__setattr__(self, "b", per_joint(b, "b", lambda x: x > 0, "> 0"))
        object.__setattr__(self, "eps", per_joint(eps, "eps", lambda x: x > 0, "> 0"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :meth:`from_dict`."""
        return plain_fields(self)

    @classmethod
    def from_dict(
        cls, data: Mapping[str, object], where: str = "gain schedule"
    ) -> GainScheduleParams:
        """Build from a dict with the keys rho, zeta, b, eps.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        return from_fields(cls, data, where)


@dataclass(frozen=True)
class BarrierGainParams:
    """The BF-STA gain law: one schedule per STA gain, the switch and the clamp.

    Attributes:
        k1: Schedule of the first STA gain.
        k2: Schedule of the second STA gain.
        t1: Earliest switch time of the ``"latch"`` and ``"time"`` modes, >= 0 [s].
        mode: ``"latch"``, ``"time"`` or ``"event"`` (see the module docstring).
        delta: Clamp margin, ``|s| <= (1 - delta) eps`` in the barrier,
            0 < delta < 1.

    Raises:
        ParameterError: ``k1`` or ``k2`` not a :class:`GainScheduleParams`, ``t1``
            not a finite number >= 0, ``mode`` not one of
            :data:`SWITCH_MODES`, or ``delta`` not a finite number in (0, 1).
    """

    k1: GainScheduleParams
    k2: GainScheduleParams
    t1: float = 0.5
    mode: str = "latch"
    delta: float = 0.01

    def __init__(
        self,
        k1: GainScheduleParams,
        k2: GainScheduleParams,
        t1: float = 0.5,
        mode: str = "latch",
        delta: float = 0.01,
    ) -> None:
        for name, sched in (("k1", k1), ("k2", k2)):
            if not isinstance(sched, GainScheduleParams):
                raise ParameterError(f"{name}: expected a GainScheduleParams, got {sched!r}")
        object.__setattr__(self, "k1", k1)
        object.__setattr__(self, "k2", k2)
        object.__setattr__(self, "t1", scalar(t1, "t1", lambda x: x >= 0, ">= 0 [s]"))
        object.__setattr__(self, "mode", choice(mode, "mode", SWITCH_MODES))
        object.__setattr__(self, "delta", scalar(delta, "delta", lambda x: 0 < x < 1, "in (0, 1)"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :meth:`from_dict`."""
        return plain_fields(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> BarrierGainParams:
        """Build from a dict such as :meth:`to_dict` returns.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        check_keys(data, ("k1", "k2", "t1", "mode", "delta"), "barrier gains")
        fields = dict(data)
        for name in ("k1", "k2"):
            sched = fields.get(name)
            if not isinstance(sched, Mapping):
                raise ParameterError(f"{name}: expected a table with rho, zeta, b, eps")
            fields[name] = GainScheduleParams.from_dict(sched, name)
        return cls(**fields)  # type: ignore[arg-type]


@dataclass(frozen=True)
class FixedGainParams:
    """Constant STA gains (the paper's eq. 19), per joint.

    Attributes:
        k1: First STA gain, > 0 [(rad/s)^(1/2)/s] with the terminal surface
            (``s`` in [rad/s]); [rad^(1/2)/s] with the non-singular surface
            (``s`` in [rad]); m instead of rad on prismatic joints.
        k2: Second STA gain, > 0 [rad/s^3] with the terminal surface;
            [rad/s^2] with the non-singular surface; m instead of rad on
            prismatic joints.

    Raises:
        ParameterError: ``k1`` or ``k2`` a bool, not a real number or a 1-D
            list of reals, an empty list, non-finite or <= 0.
    """

    k1: PerJoint
    k2: PerJoint

    def __init__(self, k1: PerJointLike, k2: PerJointLike) -> None:
        object.__setattr__(self, "k1", per_joint(k1, "k1", lambda x: x > 0, "> 0"))
        object.__setattr__(self, "k2", per_joint(k2, "k2", lambda x: x > 0, "> 0"))

    def to_dict(self) -> dict[str, object]:
        """Plain-Python form, accepted back by :meth:`from_dict`."""
        return plain_fields(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> FixedGainParams:
        """Build from a dict with the keys k1, k2.

        Raises:
            ParameterError: Missing or unknown key, or invalid value.
        """
        return from_fields(cls, data, "fixed gains")


class GainScheduleRecord(NamedTuple):
    """One STA gain's ramp-then-barrier schedule, packed for the compiled step.

    Attributes:
        rho: Ramp slope per joint [gain unit / s].
        zeta: Ramp intercept per joint [gain unit].
        b: Barrier value at ``s = 0`` per joint [gain unit].
        eps: Barrier half-width per joint [unit of s].
    """

    rho: np.ndarray
    zeta: np.ndarray
    b: np.ndarray
    eps: np.ndarray


class BarrierGainRecord(NamedTuple):
    """The ramp-then-barrier gain law, packed for the compiled step (a gain-law kind).

    Attributes:
        k1: Schedule of the first STA gain.
        k2: Schedule of the second STA gain.
        t1: Earliest switch time of the ``"latch"`` and ``"time"`` modes [s].
        delta: Clamp margin, ``|s| <= (1 - delta) eps`` in the barrier.
        mode: Position of the switch mode in :data:`SWITCH_MODES`.
    """

    k1: GainScheduleRecord
    k2: GainScheduleRecord
    t1: float
    delta: float
    mode: int


class FixedGainRecord(NamedTuple):
    """Constant STA gains, packed for the compiled step (a gain-law kind).

    Attributes:
        k1: First STA gain per joint [gain unit of the surface].
        k2: Second STA gain per joint [gain unit of the surface].
    """

    k1: np.ndarray
    k2: np.ndarray


GainRecord = BarrierGainRecord | FixedGainRecord
"""The gain-law kinds of the compiled step."""

_TIME, _EVENT = SWITCH_MODES.index("time"), SWITCH_MODES.index("event")


def gain_record(params: BarrierGainParams | FixedGainParams, nv: int) -> GainRecord:
    """The gain law's parameters as the record of its kind, one value per joint.

    Raises:
        ParameterError: A per-joint value given as a list whose length is not
            ``nv`` (named as e.g. ``k1.rho``).
    """
    if isinstance(params, FixedGainParams):
        return FixedGainRecord(joint_array(params.k1, nv, "k1"), joint_array(params.k2, nv, "k2"))
    k1, k2 = (
        GainScheduleRecord(
            *(joint_array(getattr(sched, f), nv, f"{name}.{f}") for f in GainScheduleRecord._fields)
        )
        for name, sched in (("k1", params.k1), ("k2", params.k2))
    )
    return BarrierGainRecord(k1, k2, params.t1, params.delta, SWITCH_MODES.index(params.mode))


@kind_function
def gains_joint(
    law: GainRecord, j: int, t: float, abs_s: float, switched: bool
) -> tuple[float, float, bool, bool]:
    """One joint's STA gains at time ``t`` [s] and ``|s|`` [unit of s], by the law's kind.

    Args:
        law: The gain law's record.
        j: Joint index.
        t: Time of the sample [s].
        abs_s: ``|s|`` at the sample [unit of s].
        switched: Whether the joint was already on the barrier.

    Returns:
        ``(k1, k2, switched, clamp_hit)`` after this sample.
    """
    raise NotImplementedError  # the function registered for the record's type runs instead


@gains_joint.register(FixedGainRecord)
@jit
def fixed_gains_joint(
    law: FixedGainRecord, j: int, t: float, abs_s: float, switched: bool
) -> tuple[float, float, bool, bool]:
    """:func:`gains_joint` of constant gains: they never switch."""
    return law.k1[j], law.k2[j], False, False


@gains_joint.register(BarrierGainRecord)
@jit
def barrier_gains_joint(
    law: BarrierGainRecord, j: int, t: float, abs_s: float, switched: bool
) -> tuple[float, float, bool, bool]:
    """:func:`gains_joint` of the ramp-then-barrier law (see the module docstring)."""
    g1, g2 = law.k1, law.k2
    eps1, eps2 = g1.eps[j], g2.eps[j]
    eps_sw = fmin(eps1, eps2)  # both barriers finite at the switch
    if not switched:
        if law.mode == _EVENT:
            switched = abs_s <= 0.5 * eps_sw
        elif t >= law.t1:
            switched = law.mode == _TIME or abs_s < eps_sw  # time, or latch
    if not switched:
        return g1.rho[j] * t + g1.zeta[j], g2.rho[j] * t + g2.zeta[j], False, False
    margin = 1.0 - law.delta
    k1 = (eps1 * g1.b[j]) / (eps1 - fmin(abs_s, margin * eps1))
    k2 = (eps2 * g2.b[j]) / (eps2 - fmin(abs_s, margin * eps2))
    return k1, k2, True, abs_s > margin * eps_sw


@kind_function
def initial_gains(law: GainRecord, k1: np.ndarray, k2: np.ndarray) -> None:
    """Set the gains before the first sample, by the law's kind."""
    raise NotImplementedError  # the function registered for the record's type runs instead


@initial_gains.register(FixedGainRecord)
@jit
def _fixed_initial_gains(law: FixedGainRecord, k1: np.ndarray, k2: np.ndarray) -> None:
    """The constants."""
    k1[:] = law.k1
    k2[:] = law.k2


@initial_gains.register(BarrierGainRecord)
@jit
def _barrier_initial_gains(law: BarrierGainRecord, k1: np.ndarray, k2: np.ndarray) -> None:
    """Zero: the schedule gives the gains from the first sample on."""
    k1[:] = 0.0
    k2[:] = 0.0


@jit
def _update(
    law: GainRecord,
    t: float,
    s: np.ndarray,
    k: np.ndarray,
    flags: np.ndarray,
    count: np.ndarray,
) -> None:
    for j in range(s.shape[0]):
        k[0, j], k[1, j], flags[0, j], flags[1, j] = gains_joint(law, j, t, abs(s[j]), flags[0, j])
        count[j] += flags[1, j]


class GainLaw:
    """Runtime state of an STA gain law for ``nv`` joints.

    Call :meth:`update` once per sample; the attributes then hold the gains
    and flags of that sample (arrays updated in place). The evaluator of the
    compiled :func:`gains_joint` over arrays (the controllers call the same
    function from their own compiled step).

    Args:
        params: The gain law.
        nv: Number of joints.

    Attributes:
        record: The law's parameters as the compiled step reads them
            (:func:`gain_record`).
        k1: First STA gain per joint [gain unit of the surface: see the
            module docstring].
        k2: Second STA gain per joint [gain unit of the surface].
        switched: Per joint, whether the schedule is on the barrier.
        clamp_hit: Per joint, whether ``|s|`` was clamped this sample.
        clamp_count: Per joint, samples with the clamp active since reset.

    Raises:
        ParameterError: A per-joint value given as a list whose length is not
            ``nv`` (named as e.g. ``k1.rho``).
    """

    def __init__(self, params: BarrierGainParams | FixedGainParams, nv: int) -> None:
        self.params = params
        self.nv = nv
        self.record = gain_record(params, nv)
        self._k = np.zeros((2, nv))
        self._flags = np.zeros((2, nv), dtype=bool)
        self.k1, self.k2 = self._k
        self.switched, self.clamp_hit = self._flags
        self.clamp_count = np.zeros(nv, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Unswitch every joint and zero the clamp counters."""
        initial_gains(self.record, self.k1, self.k2)
        self._flags.fill(False)
        self.clamp_count.fill(0)

    def update(self, t: float, s: np.ndarray) -> None:
        """Evaluate the gains at time ``t`` [s] and sliding variable ``s`` [unit of s].

        Raises:
            ParameterError: ``s`` not of shape (nv,).
        """
        s = joint_vector(s, self.nv, "s")
        _update(self.record, float(t), s, self._k, self._flags, self.clamp_count)


class BarrierGainLaw(GainLaw):
    """The ramp-then-barrier gain law of BF-STA (see the module docstring).

    Args:
        params: The gain law.
        nv: Number of joints.

    Raises:
        ParameterError: A per-joint schedule value given as a list whose
            length is not ``nv`` (named as e.g. ``k1.rho``).
    """

    def __init__(self, params: BarrierGainParams, nv: int) -> None:
        if not isinstance(params, BarrierGainParams):
            raise ParameterError(f"params: expected BarrierGainParams, got {params!r}")
        super().__init__(params, nv)


class FixedGainLaw(GainLaw):
    """Constant STA gains, with the interface of :class:`BarrierGainLaw`.

    Args:
        params: The gains.
        nv: Number of joints.

    Raises:
        ParameterError: ``k1`` or ``k2`` given as a list whose length is not
            ``nv``.
    """

    def __init__(self, params: FixedGainParams, nv: int) -> None:
        if not isinstance(params, FixedGainParams):
            raise ParameterError(f"params: expected FixedGainParams, got {params!r}")
        super().__init__(params, nv)


# Former names, kept so that code written against them still runs.
GainSchedule = GainScheduleParams
BarrierGains = BarrierGainLaw
FixedGains = FixedGainLaw
