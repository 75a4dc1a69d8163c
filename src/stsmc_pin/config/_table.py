"""A key-by-key reader of one plain table, for the tables not yet declared as models.

The ``[tune]`` tables (:mod:`stsmc_pin.tune.spec`) read their keys with it;
its checks and messages are those of :mod:`stsmc_pin.fields`. New tables
should be :class:`~stsmc_pin.fields.Params` models instead
(:func:`~stsmc_pin.config.schema.validated`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from pydantic_core import PydanticCustomError

from stsmc_pin.errors import ConfigError
from stsmc_pin.fields import check_number, describe

T = TypeVar("T")


class _Table:
    """One table: typed getters whose errors name ``table.key``; :meth:`finish` refuses the rest."""

    def __init__(self, name: str, data: object) -> None:
        if not isinstance(data, dict):
            raise ConfigError(f"{name}: expected a table ([{name}]), got {describe(data)}")
        self.name = name
        self.data: dict[str, Any] = data
        self.valid: list[str] = []

    def key(self, key: str) -> str:
        return f"{self.name}.{key}"

    def has(self, key: str) -> bool:
        if key not in self.valid:
            self.valid.append(key)
        return key in self.data

    def raw(self, key: str) -> Any:
        self.has(key)
        return self.data.get(key)

    def _checked(self, key: str, check: Callable[[], T]) -> T:
        try:
            return check()
        except PydanticCustomError as exc:
            ctx = exc.context or {}
            raise ConfigError(f"{self.key(key)}{ctx.get('at', '')}: {ctx['message']}") from None

    def number(
        self, key: str, default: float, *, low: float | None = None, low_open: bool = False
    ) -> float:
        """A finite number; ``low`` bounds it below (strictly when ``low_open``)."""
        if not self.has(key):
            return float(default)
        value = self.data[key]
        return self._checked(key, lambda: check_number(value, low=low, low_open=low_open))

    def integer(self, key: str, default: int, *, low: int) -> int:
        """An integer >= ``low``."""
        if not self.has(key):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.key(key)}: expected an integer, got {describe(value)}")
        if value < low:
            raise ConfigError(f"{self.key(key)}: expected an integer >= {low}, got {value}")
        return int(value)

    def string(self, key: str, default: str, choices: Sequence[str] | None = None) -> str:
        """A string, one of ``choices`` when given."""
        value: object = self.data[key] if self.has(key) else default
        if not isinstance(value, str):
            raise ConfigError(f"{self.key(key)}: expected a string, got {describe(value)}")
        if choices is not None and value not in choices:
            raise ConfigError(f"{self.key(key)}: '{value}' unknown; accepted: {', '.join(choices)}")
        return value

    def finish(self) -> None:
        """Refuse keys no getter asked for."""
        unknown = [k for k in self.data if k not in self.valid]
        if unknown:
            valid = ", ".join(self.valid) if self.valid else "none"
            raise ConfigError(f"{self.key(unknown[0])}: unknown key; valid keys here: {valid}")
