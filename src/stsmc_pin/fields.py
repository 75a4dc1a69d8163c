"""Typed configuration fields and parameter records (pydantic v2), with one-line messages.

Every key of a configuration is a field of a :class:`Params` model; the
field types here carry the checks, so that a bad value reads as it always
has: key first, then what is accepted, e.g.
``reference.amplitude: expected a number or 6 numbers, got 3``.

"A number, or one number per joint" has one validator, :func:`joint_values`
(the joint count comes from the validation context, ``{"nv": nv}``); the
API's arguments and the controllers' records use it too, through
:func:`joint_array` and :func:`parameter` (a ``ParameterError`` naming the
argument instead of a configuration key).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from typing import Annotated, Any, ClassVar, NoReturn, TypeVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo
from pydantic_core import PydanticCustomError

from stsmc_pin.errors import ParameterError, join_problems

P = TypeVar("P", bound="Params")
T = TypeVar("T")

#: Most problems one validation reports.
MAX_PROBLEMS = 10


def describe(value: object) -> str:
    """Short description of a configuration value for an error message."""
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return repr(value)


def fail(message: str, *, key: str | None = None, at: str = "") -> NoReturn:
    """Raise a field error; ``key`` replaces the field's name, ``at`` is appended (``[1]``)."""
    raise PydanticCustomError(
        "stsmc", "{message}", {"message": message, "key": key or "", "at": at}
    )


def _is_number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


def check_number(
    value: object,
    *,
    low: float | None = None,
    low_open: bool = False,
    valid: Callable[[float], object] | None = None,
    accepts: str = "",
    at: str = "",
) -> float:
    """A finite number, bounded below by ``low`` (strictly when ``low_open``).

    Args:
        value: The value to check.
        low: Lower bound, if any.
        low_open: ``low`` itself refused.
        valid: A further test of the number (e.g. ``lambda x: x <= 1``);
            ``accepts`` says in words what it accepts (``"in (0, 1]"``).
        accepts: See ``valid``.
        at: Appended to the key in the message (``"[2]"``).
    """
    if not _is_number(value):
        fail(f"expected a number, got {describe(value)}", at=at)
    x = float(value)  # type: ignore[arg-type]
    if not math.isfinite(x):
        fail(f"expected a finite number, got {x}", at=at)
    if low is not None and (x <= low if low_open else x < low):
        fail(f"expected a number {'>' if low_open else '>='} {low}, got {x}", at=at)
    if valid is not None and not valid(x):
        fail(f"expected a number {accepts}, got {x:g}", at=at)
    return x


def _nv(info: ValidationInfo | None) -> int | None:
    context = info.context if info is not None else None
    return context.get("nv") if isinstance(context, Mapping) else None


def joint_values(
    value: object, nv: int | None, *, at: str = "", **bounds: Any
) -> float | list[float]:
    """A number (every joint) or ``nv`` numbers (any length when ``nv`` is None), checked.

    The one validator of "a number or one per joint" (configuration keys,
    API arguments, controllers' records).

    Args:
        value: A number, or a list, tuple or 1-D array of numbers.
        nv: Joints; None accepts any non-empty list.
        at: Appended to the key in the message.
        **bounds: The checks of each number (:func:`check_number`: ``low``,
            ``low_open``, ``valid``, ``accepts``).

    Returns:
        The value as given: a float, or a list of floats.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        if nv is not None and len(value) != nv:
            fail(f"expected a number or {nv} numbers, got {len(value)}", at=at)
        if not value:
            fail("expected a number or a non-empty list of numbers", at=at)
        return [check_number(x, at=f"{at}[{i}]", **bounds) for i, x in enumerate(value)]
    if not _is_number(value):
        count = f"{nv} numbers" if nv is not None else "a list of numbers"
        fail(f"expected a number or {count}, got {describe(value)}", at=at)
    return check_number(value, at=at, **bounds)


def parameter(name: str, check: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``check(*args, **kwargs)``, its problem raised as a one-line ParameterError naming ``name``.

    For a check of this module used on an API argument rather than a
    configuration key (``parameter("q0", joint_values, q0, nv)``).

    Raises:
        ParameterError: ``"name: expected ..."`` (``"name[2]: ..."`` for an entry).
    """
    try:
        return check(*args, **kwargs)
    except PydanticCustomError as exc:
        ctx = exc.context or {}
        raise ParameterError(f"{name}{ctx.get('at', '')}: {ctx['message']}") from None


def joint_array(value: object, nv: int, name: str, **bounds: Any) -> np.ndarray:
    """An API argument that is a number (every joint) or ``nv`` numbers, as an (nv,) array.

    Args:
        value: A number, or ``nv`` numbers (list, tuple or array).
        nv: Joints.
        name: The argument, for the message.
        **bounds: As :func:`joint_values`.

    Raises:
        ParameterError: One line naming ``name`` (:func:`joint_values`' checks).
    """
    values = parameter(name, joint_values, value, nv, **bounds)
    return np.array(expand(values, nv), dtype=float)


def expand(value: float | Sequence[float], nv: int) -> list[float]:
    """A per-joint value as ``nv`` numbers."""
    if isinstance(value, int | float | np.integer | np.floating):
        return [float(value)] * nv
    return [float(x) for x in value]


def _joint_field(value: object, info: ValidationInfo, **bounds: Any) -> float | list[float]:
    return joint_values(value, _nv(info), **bounds)


def _number_field(value: object, **bounds: Any) -> float:
    return check_number(value, **bounds)


def _integer(value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        fail(f"expected an integer, got {describe(value)}")
    if value < low:
        fail(f"expected an integer >= {low}, got {value}")
    return int(value)


def _flag(value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        fail(f"expected true or false, got {describe(value)}")
    return bool(value)


def _text(value: object) -> str:
    if not isinstance(value, str):
        fail(f"expected a string, got {describe(value)}")
    return value


def _texts(value: object) -> list[str]:
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        fail(f"expected a list of strings, got {describe(value)}")
    return list(value)


def times(value: object, *, low: float | None = 0.0) -> list[float]:
    """At least two finite, strictly increasing times [s], each >= ``low`` (none when None)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or len(value) < 2:
        fail(f"expected a list of at least 2 numbers [s], got {describe(value)}")
    t = [check_number(x, low=low, at=f"[{i}]") for i, x in enumerate(value)]
    if any(b <= a for a, b in zip(t, t[1:], strict=False)):
        fail(f"must be strictly increasing, got {t}")
    return t


Times = Annotated[list[float], BeforeValidator(times)]
"""At least two strictly increasing times >= 0 [s]."""


def point(value: object) -> list[float]:
    """Three finite numbers ``[x, y, z]``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or len(value) != 3:
        fail(f"expected 3 numbers [x, y, z], got {describe(value)}")
    return [check_number(x, at=f"[{i}]") for i, x in enumerate(value)]


def rows(value: object, width: int | None, what: str, n: int | None = None) -> list[list[float]]:
    """``n`` rows (at least one when None) of ``width`` numbers (any when None)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or not value or (n is not None and len(value) != n):
        count = f"{n} rows" if n is not None else "a list of rows"
        fail(f"expected {count} of {width} numbers ({what}), got {describe(value)}")
    out = []
    for i, row in enumerate(value):
        if isinstance(row, np.ndarray):
            row = row.tolist()
        if not isinstance(row, list | tuple) or (width is not None and len(row) != width):
            fail(f"expected {width} numbers ({what}), got {describe(row)}", at=f"[{i}]")
        out.append([check_number(x, at=f"[{i}][{j}]") for j, x in enumerate(row)])
    return out


def _choice(value: object, choices: Iterable[str]) -> str:
    if not isinstance(value, str):
        fail(f"expected a string, got {describe(value)}")
    names = list(choices)
    if value not in names:
        fail(f"'{value}' unknown; accepted: {', '.join(names)}")
    return value


def choice_field(choices: Iterable[str]) -> Any:
    """The type of a key that is one of ``choices`` (strings).

    ``choices`` is read each time a value is checked and a JSON Schema made,
    so a registry (:class:`~stsmc_pin.registry.Registry`) given here accepts
    the kinds declared after the field (plugins').
    """
    return Annotated[
        str,
        Field(json_schema_extra=lambda schema: schema.update(enum=list(choices))),
        BeforeValidator(partial(_choice, choices=choices)),
    ]


Number = Annotated[float, BeforeValidator(_number_field)]
"""A finite number."""
NonNegative = Annotated[float, Field(ge=0.0), BeforeValidator(partial(_number_field, low=0.0))]
"""A finite number >= 0."""
Positive = Annotated[
    float, Field(gt=0.0), BeforeValidator(partial(_number_field, low=0.0, low_open=True))
]
"""A finite number > 0."""
Count = Annotated[int, Field(ge=0), BeforeValidator(partial(_integer, low=0))]
"""An integer >= 0."""
PositiveCount = Annotated[int, Field(ge=1), BeforeValidator(partial(_integer, low=1))]
"""An integer >= 1."""
Flag = Annotated[bool, BeforeValidator(_flag)]
"""``true`` or ``false``."""
Text = Annotated[str, BeforeValidator(_text)]
"""A string."""
Texts = Annotated[list[str], BeforeValidator(_texts)]
"""A list of strings."""
Point = Annotated[list[float], Field(min_length=3, max_length=3), BeforeValidator(point)]
"""Three numbers ``[x, y, z]``."""
PerJoint = Annotated[float | list[float], BeforeValidator(_joint_field)]
"""A number (every joint) or one number per joint."""
PerJointNonNegative = Annotated[
    float | list[float], BeforeValidator(partial(_joint_field, low=0.0))
]
"""A number >= 0 (every joint) or one per joint."""
PerJointPositive = Annotated[
    float | list[float], BeforeValidator(partial(_joint_field, low=0.0, low_open=True))
]
"""A number > 0 (every joint) or one per joint."""


class Params(BaseModel):
    """A parameter record: its fields are configuration keys; immutable, unknown keys refused.

    Subclasses registered in a :class:`~stsmc_pin.registry.Registry` get the
    class attribute ``kind``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=False)

    kind: ClassVar[str] = ""

    @classmethod
    def key_names(cls) -> tuple[str, ...]:
        """The configuration keys of this record, in declaration order."""
        return tuple(cls.model_fields)

    @classmethod
    def from_dict(cls: type[P], data: Mapping[str, Any], nv: int | None = None) -> P:
        """Validate plain data (as TOML parses it); ``nv`` checks per-joint lengths.

        Raises:
            ParameterError: The first invalid key, named (``amplitude: expected ...``).
        """
        return validate(cls, data, nv)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (unset optional keys left out), which :meth:`from_dict` reads back."""
        return self.model_dump(exclude_none=True)


def validate(model: type[P], data: object, nv: int | None = None, where: str = "") -> P:
    """``model`` validated from ``data``.

    Raises:
        ParameterError: The problems, one line each (:func:`problems`), the
            first line the count when there are several.
    """
    try:
        return model.model_validate(data, context={"nv": nv})
    except ValidationError as exc:
        raise ParameterError(joined(problems(exc, model, where))) from None


joined = join_problems


def _sub_model(model: type[BaseModel] | None, key: object) -> type[BaseModel] | None:
    if model is None or not isinstance(key, str) or key not in model.model_fields:
        return None
    annotation = model.model_fields[key].annotation
    candidates = getattr(annotation, "__args__", (annotation,))
    for c in candidates:
        if isinstance(c, type) and issubclass(c, BaseModel):
            return c
    return None


def problems(
    exc: ValidationError, model: type[BaseModel] | None = None, where: str = ""
) -> list[str]:
    """One line per error of ``exc`` (at most :data:`MAX_PROBLEMS`), key first.

    Args:
        exc: The validation error.
        model: The model validated, to list the valid keys beside an unknown one.
        where: Prefix of every key (a table name, ``"reference"``).
    """
    lines: list[str] = []
    for error in exc.errors(include_url=False):
        loc = [p for p in error["loc"] if not (isinstance(p, str) and p.startswith("function-"))]
        # A union reports each branch; keep the first.
        loc = [p for p in loc if p not in ("float", "list[float]", "list[list[float]]")]
        ctx = error.get("ctx") or {}
        if ctx.get("key"):
            loc = [*loc[:-1], ctx["key"]] if loc else [ctx["key"]]
        sub: type[BaseModel] | None = model
        for part in loc[:-1]:
            sub = _sub_model(sub, part)
        path = ".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in loc).replace(".[", "[")
        name = ".".join(x for x in (where, path) if x) + str(ctx.get("at", ""))
        kind = error["type"]
        if kind == "stsmc":
            text = str(ctx["message"])
        elif kind == "extra_forbidden":
            valid = ", ".join(sub.model_fields) if sub is not None else ""
            text = f"unknown key; valid keys here: {valid or 'none'}"
        elif kind == "missing":
            text = "required"
        elif kind in ("model_type", "dict_type", "model_attributes_type"):
            text = f"expected a table, got {describe(error.get('input'))}"
        else:
            text = f"{error['msg']}, got {describe(error.get('input'))}"
        line = f"{name}: {text}" if name else text
        if line not in lines:
            lines.append(line)
        if len(lines) == MAX_PROBLEMS:
            break
    return lines
