"""Registries of kinds: one per axis (controllers, references, disturbances, discretizations, faults).

A kind is declared once, next to its code, by registering its parameter
record (a :class:`~stsmc_pin.fields.Params` model: its fields are the
kind's configuration keys, with types, defaults and units)::

    from stsmc_pin.reference import REFERENCES, ReferenceParams

    @REFERENCES.register("ramp")
    class RampParams(ReferenceParams):
        slope: PerJoint = 0.1  # [rad/s]

        def build(self, ctx): ...

The configuration schema, the factories (:func:`~stsmc_pin.reference.make_reference`,
:func:`~stsmc_pin.control.make_controller`, ...), the CLI's choices and the
docs' key tables iterate the registries; nothing else lists the kinds.

Kinds declared outside the package are loaded with :func:`load_plugins`
(``stsmc-pin --plugin MODULE_OR_FILE``, docs/extending.md).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Generic, TypeVar

from stsmc_pin.errors import ParameterError

T = TypeVar("T")


class Registry(Generic[T]):
    """The kinds of one axis, by name, in declaration order.

    Args:
        axis: What the kinds are, for messages (``"controller"``, ``"reference"``).
    """

    def __init__(self, axis: str) -> None:
        self.axis = axis
        self._kinds: dict[str, T] = {}

    def add(self, name: str, entry: T, *, replace: bool = False) -> T:
        """Declare kind ``name``.

        Raises:
            ParameterError: ``name`` is already declared and ``replace`` is false.
        """
        if not isinstance(name, str) or not name:
            raise ParameterError(f"{self.axis} kind: expected a non-empty name, got {name!r}")
        if name in self._kinds and not replace:
            raise ParameterError(
                f"{self.axis} kind '{name}': already declared (pass replace=True to redefine it)"
            )
        self._kinds[name] = entry
        if isinstance(entry, type):
            entry.kind = name  # type: ignore[attr-defined]
        return entry

    def register(self, name: str, *, replace: bool = False) -> Callable[[T], T]:
        """Decorator form of :meth:`add` (sets the class attribute ``kind`` of a class)."""

        def decorate(entry: T) -> T:
            return self.add(name, entry, replace=replace)

        return decorate

    def remove(self, name: str) -> None:
        """Forget kind ``name`` (for tests that declare a kind for a while)."""
        self._kinds.pop(name, None)

    def get(self, name: str) -> T:
        """The entry of kind ``name``.

        Raises:
            ParameterError: Unknown kind (the message lists the declared ones).
        """
        try:
            return self._kinds[name]
        except (KeyError, TypeError):
            raise ParameterError(
                f"{self.axis} kind '{name}' unknown; accepted: {', '.join(self._kinds)}"
            ) from None

    __getitem__ = get

    def names(self) -> tuple[str, ...]:
        """The declared kinds, in declaration order."""
        return tuple(self._kinds)

    def items(self) -> Iterator[tuple[str, T]]:
        return iter(list(self._kinds.items()))

    def __contains__(self, name: object) -> bool:
        return name in self._kinds

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._kinds))

    def __len__(self) -> int:
        return len(self._kinds)

    def __repr__(self) -> str:
        return f"Registry({self.axis!r}: {', '.join(self._kinds)})"


def load_plugin(spec: str) -> ModuleType:
    """Import a module that declares kinds: a dotted module name or a ``.py`` file.

    A file is imported under the name of its stem (once: loading it again
    returns the module already loaded).

    Raises:
        ParameterError: No such module or file; an error raised while
            importing it is named with the plugin.
    """
    path = Path(spec)
    if spec.endswith(".py") or path.is_file():
        path = path.resolve()
        if not path.is_file():
            raise ParameterError(f"plugin: no such file {spec}")
        name = f"stsmc_pin_plugin_{path.stem}"
        loaded = sys.modules.get(name)
        if loaded is not None and getattr(loaded, "__file__", None) == str(path):
            return loaded
        module_spec = importlib.util.spec_from_file_location(name, path)
        if module_spec is None or module_spec.loader is None:
            raise ParameterError(f"plugin: cannot import {spec}")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module
        try:
            module_spec.loader.exec_module(module)
        except Exception as exc:
            sys.modules.pop(name, None)
            raise ParameterError(f"plugin: importing {spec} failed ({exc})") from exc
        return module
    try:
        return importlib.import_module(spec)
    except ModuleNotFoundError as exc:
        raise ParameterError(f"plugin: no module named {spec!r} ({exc})") from None
    except Exception as exc:
        raise ParameterError(f"plugin: importing {spec} failed ({exc})") from exc


def load_plugins(specs: Iterable[str]) -> list[ModuleType]:
    """:func:`load_plugin` for each of ``specs``, in order."""
    return [load_plugin(s) for s in specs]
