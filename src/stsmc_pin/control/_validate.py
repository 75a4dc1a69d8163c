"""Validation helpers shared by the controller parameter records.

Parameter records store per-joint values as a float (same value on every
joint) or a tuple of floats (one per joint), so they stay hashable, printable
and independent of the robot; the joint count is checked when a controller is
built for a robot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from stsmc_pin.errors import ParameterError
from stsmc_pin.fields import joint_values, parameter

PerJoint = float | tuple[float, ...]
"""A per-joint parameter as stored: one value for all joints, or one per joint."""

PerJointLike = float | int | Sequence[float] | np.ndarray
"""What a per-joint parameter accepts on input."""


def per_joint(value: object, name: str, valid: Callable[[float], object], accepts: str) -> PerJoint:
    """Normalize a per-joint parameter and check its values (:func:`stsmc_pin.fields.joint_values`).

    Args:
        value: A real scalar or a 1-D sequence of reals.
        name: Parameter name, used in the error message.
        valid: Predicate on each value (each finite value, one at a time).
        accepts: What the predicate accepts, e.g. ``"> 0"``.

    Returns:
        A float for a scalar, a tuple of floats for a sequence.

    Raises:
        ParameterError: Not real, not 0-D/1-D, empty, non-finite or rejected
            by ``valid``.
    """
    values = parameter(name, joint_values, value, None, valid=valid, accepts=accepts)
    return tuple(values) if isinstance(values, list) else values


def scalar(value: object, name: str, valid: Callable[[float], bool], accepts: str) -> float:
    """Check a scalar parameter.

    Raises:
        ParameterError: Not a real number, non-finite or rejected by ``valid``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name}: expected a number {accepts}, got {value!r}")
    x = float(value)
    if not np.isfinite(x) or not valid(x):
        raise ParameterError(f"{name}: expected a finite number {accepts}, got {value!r}")
    return x


def choice(value: object, name: str, accepted: Sequence[str]) -> str:
    """Check a string option against its accepted values.

    Raises:
        ParameterError: ``value`` is not one of ``accepted`` (all are listed).
    """
    if not isinstance(value, str) or value not in accepted:
        raise ParameterError(f"{name}: expected one of {', '.join(accepted)}; got {value!r}")
    return value


def joint_vector(value: object, nv: int, name: str, writable: bool = False) -> np.ndarray:
    """A float array of shape (nv,) for the compiled kernels, checked.

    Returns ``value`` itself when it already is a contiguous float64 array of
    that shape (writable if asked), else a converted copy; an output
    (``writable``) must be such an array already.

    Raises:
        ParameterError: Naming ``name``: not numeric, or not of shape (nv,).
    """
    if (
        isinstance(value, np.ndarray)
        and value.dtype == np.float64
        and value.shape == (nv,)
        and value.flags.c_contiguous
        and (value.flags.writeable or not writable)
    ):
        return value
    if writable:
        raise ParameterError(f"{name}: expected a writable float64 array of shape ({nv},)")
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        raise ParameterError(f"{name}: expected {nv} numbers (one per joint), got {value!r}")
    if array.shape != (nv,):
        raise ParameterError(
            f"{name}: expected shape ({nv},) (one value per joint), got shape {array.shape}"
        )
    return np.ascontiguousarray(array, dtype=float)


def as_plain(value: PerJoint) -> float | list[float]:
    """A per-joint value as plain Python (float or list), for ``to_dict``."""
    return list(value) if isinstance(value, tuple) else value


def plain_fields(record: Any) -> dict[str, object]:
    """A parameter record's fields (a dataclass's, in order) as plain Python, for ``to_dict``.

    A nested record gives its own ``to_dict()``, a per-joint value a float or
    a list (:func:`as_plain`), anything else itself.
    """
    out: dict[str, object] = {}
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        out[f.name] = value.to_dict() if hasattr(value, "to_dict") else as_plain(value)
    return out


_RecordT = TypeVar("_RecordT")


def from_fields(cls: type[_RecordT], data: Mapping[str, object], where: str) -> _RecordT:
    """``cls(**data)`` once ``data`` has exactly the fields of the dataclass ``cls``.

    Raises:
        ParameterError: Missing or unknown key (named, with ``where``), or invalid value.
    """
    check_keys(data, [f.name for f in dataclasses.fields(cls)], where, required=True)  # type: ignore[arg-type]
    return cls(**data)


def check_keys(
    data: Mapping[str, object], accepted: Sequence[str], where: str, required: bool = False
) -> None:
    """Reject keys of ``data`` that are not in ``accepted`` (and, if ``required``, missing ones).

    Raises:
        ParameterError: Naming the unknown keys and listing the accepted ones,
            or naming the missing ones.
    """
    unknown = sorted(set(data) - set(accepted))
    if unknown:
        raise ParameterError(
            f"{where}: unknown parameter(s) {', '.join(unknown)}; accepted: {', '.join(accepted)}"
        )
    missing = [k for k in accepted if k not in data] if required else []
    if missing:
        raise ParameterError(f"{where}: missing parameter(s) {', '.join(missing)}")
