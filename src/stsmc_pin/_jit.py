"""The compiler of the package's compiled code, and the scalar helpers it shares.

Every equation of the control law is written once, as a Numba function on
one joint's scalars (control/surface.py, gains.py, sta.py); a controller's
step is one compiled loop over its joints that calls them (control/bfsta.py,
baselines.py), and the array functions the tests and users call loop over
the same scalar functions. The law's parameters are named records
(``NamedTuple`` of per-joint arrays), and where the law has kinds (the
surface, the gain law, the STA discretization) the function that runs is
chosen by the type of the record (:func:`kind_function`): a new kind is a new
record type and its registered functions, not a new branch. The plant's Runge-Kutta stage arithmetic around Pinocchio's ABA
is compiled the same way (simulate.py). With ``NUMBA_DISABLE_JIT=1`` the
same code runs as plain Python.

``error_model="numpy"``: IEEE arithmetic (a division by zero gives inf or
nan, as numpy does) instead of raising; no fastmath, so every operation is
rounded as written. Compiled functions are cached on disk
(``__pycache__``, or Numba's user cache when the package folder is not
writable), so only the first run after an install compiles.

Numba keys a cached function on its own file only, but its machine code
includes every compiled function it calls, from other modules too: an edit to
``gains.py`` would leave ``bfsta.py``'s cached kernel running the old gains.
So each cache entry here is also keyed on the source of every file whose
compiled functions the function calls (transitively) and on the values of the
global constants they read, which Numba freezes into the machine code.
"""

from __future__ import annotations

import contextlib
import hashlib
import marshal
import math
import os
import pickle
import types
from collections.abc import Callable, Iterator
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba.core.caching import FunctionCache, IndexDataCacheFile
from numba.core.dispatcher import Dispatcher
from numba.extending import overload

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = not numba.config.DISABLE_JIT  # type: ignore[attr-defined]
"""False under ``NUMBA_DISABLE_JIT=1``: every compiled function is plain Python."""


def _codes(code: types.CodeType) -> Iterator[types.CodeType]:
    """``code`` and the code objects nested in it (inner functions, comprehensions)."""
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _codes(const)


def _callees(py_func: Callable[..., Any]) -> Iterator[tuple[str, object]]:
    """``(name, value)`` of each global that ``py_func``'s code reads (``mod.name`` too)."""
    names = {name for code in _codes(py_func.__code__) for name in code.co_names}
    scope = py_func.__globals__
    for name in sorted(names):
        if name in scope:
            value = scope[name]
            yield name, value
            yield from _kind_impls(name, value)
            if isinstance(value, types.ModuleType):
                for attr in sorted(names):
                    member = getattr(value, attr, None)
                    if isinstance(member, Dispatcher):
                        yield f"{name}.{attr}", member
                    yield from _kind_impls(f"{name}.{attr}", member)


def _kind_impls(name: str, value: object) -> Iterator[tuple[str, object]]:
    """The registered implementations of a :func:`kind_function` (none for anything else)."""
    if not isinstance(value, KindFunction):
        return
    for kind, impl in sorted(value.kinds.items(), key=lambda item: item[0].__qualname__):
        yield f"{name}[{kind.__module__}.{kind.__qualname__}]", impl


_FILE_HASHES: dict[tuple[str, int, int], str] = {}


def _file_hash(path: str) -> str:
    """sha256 of a source file, remembered while its mtime and size stay the same."""
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size)
    if key not in _FILE_HASHES:
        with open(path, "rb") as f:
            _FILE_HASHES[key] = hashlib.sha256(f.read()).hexdigest()
    return _FILE_HASHES[key]


def source_key(py_func: Callable[..., Any]) -> str:
    """A hash of everything compiled into ``py_func``'s machine code besides its bytecode.

    The source of ``py_func``'s file and of the file of every compiled
    function it calls, transitively (the code itself for a function without
    a file, defined by ``exec``), and the values of the numeric, string,
    tuple and array globals they read.
    """
    files: set[str] = set()
    constants: list[str] = []
    seen: set[int] = set()
    todo = [py_func]
    while todo:
        fn = todo.pop()
        if id(fn) in seen:
            continue
        seen.add(id(fn))
        if os.path.isfile(fn.__code__.co_filename):
            files.add(fn.__code__.co_filename)
        else:  # defined by exec: no file, its code instead
            digest = hashlib.sha256(marshal.dumps(fn.__code__)).hexdigest()
            constants.append(f"{fn.__module__}.{fn.__qualname__}:code={digest}")
        for name, value in _callees(fn):
            if isinstance(value, Dispatcher):
                todo.append(value.py_func)
            elif isinstance(value, np.ndarray):
                digest = hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()
                constants.append(f"{fn.__module__}.{name}={value.dtype}{value.shape}{digest}")
            elif isinstance(value, bool | int | float | complex | str | bytes | tuple):
                constants.append(f"{fn.__module__}.{name}={value!r}")
    hasher = hashlib.sha256()
    for path in sorted(files):
        hasher.update(f"{path}\0{_file_hash(path)}\0".encode())
    for constant in sorted(constants):
        hasher.update(f"{constant}\0".encode())
    return hasher.hexdigest()


class _TolerantIndexFile(IndexDataCacheFile):
    """Numba's cache index, read as empty when an entry cannot be unpickled.

    An entry's key holds the types of its arguments; a kind defined outside
    the package (a record type of a script or a test) is pickled by
    reference, and a process that cannot import it would otherwise fail at
    its first call. The index is rewritten at the next save.
    """

    def _load_index(self) -> dict[Any, Any]:
        try:
            return cast(dict[Any, Any], super()._load_index())
        except (ImportError, AttributeError, pickle.UnpicklingError):
            return {}


class _SourceKeyedCache(FunctionCache):
    """Numba's function cache, its index key extended by :func:`source_key`.

    The key is computed when an entry is looked up or saved (at the first
    call), by then every module the function calls is imported.
    """

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        self._cache_file = _TolerantIndexFile(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=self._impl.locator.get_source_stamp(),
        )

    def save_overload(self, sig: Any, data: Any) -> None:
        """Save a compiled entry, unless its key names a class pickle cannot find.

        A kind defined where pickle cannot name it (inside a function, or in
        code run by ``exec``) is compiled in each process instead.
        """
        with contextlib.suppress(pickle.PicklingError, AttributeError, TypeError):
            super().save_overload(sig, data)

    def _index_key(self, sig: Any, codegen: Any) -> tuple[Any, ...]:
        return (*super()._index_key(sig, codegen), source_key(self._py_func))


def jit(fn: F) -> F:
    """Compile ``fn`` in nopython mode (cached, IEEE arithmetic).

    The disk cache is keyed on the source of every compiled function ``fn``
    calls (see the module docstring). Where Numba finds no writable cache
    folder, ``fn`` is compiled in each process instead (about 2 s at its
    first call).
    """
    dispatcher = numba.njit(error_model="numpy")(fn)
    if not isinstance(dispatcher, Dispatcher):  # NUMBA_DISABLE_JIT=1: fn itself
        return cast(F, dispatcher)
    try:
        cache = _SourceKeyedCache(dispatcher.py_func)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return cast(F, dispatcher)
    # What Dispatcher.enable_caching() does, with this cache.
    dispatcher._cache = cache  # type: ignore[attr-defined]
    return cast(F, dispatcher)


@jit
def fmax(a: float, b: float) -> float:
    """``max(a, b)`` that returns nan if either is nan (as ``np.maximum``)."""
    return a if (a >= b or a != a) else b


@jit
def fmin(a: float, b: float) -> float:
    """``min(a, b)`` that returns nan if either is nan (as ``np.minimum``)."""
    return a if (a <= b or a != a) else b


@jit
def sign(x: float) -> float:
    """-1, 0 or 1 (nan for nan), as ``np.sign``."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 or nan


@jit
def sig(x: float, a: float) -> float:
    """``sig(x)^a = |x|^a sign(x)``, the power taken of ``|x|`` only."""
    return math.copysign(abs(x) ** a, x)


class KindFunction:
    """A compiled function whose implementation is chosen by the kind of its first argument.

    The first argument is a record (a ``NamedTuple``) whose type is the kind:
    ``@f.register(RecordType)`` gives the implementation for records of that
    type, a compiled function taking the record first. Called from compiled
    code, the implementation is chosen when the caller is compiled (one
    machine code per record type, no branch at run time); called from Python
    (or under ``NUMBA_DISABLE_JIT=1``), by the record's type.

    Args:
        stub: A function whose name, signature and docstring describe the
            operation (its body is not run).

    Attributes:
        kinds: The implementation of each record type.
    """

    def __init__(self, stub: Callable[..., Any]) -> None:
        self.__name__ = stub.__name__
        self.__qualname__ = stub.__qualname__
        self.__module__ = stub.__module__
        self.__doc__ = stub.__doc__
        self.kinds: dict[type, Callable[..., Any]] = {}
        if JIT_ENABLED:
            overload(self, jit_options={"error_model": "numpy"})(self._typer)

    def _typer(self, record: Any, *args: Any) -> Callable[..., Any] | None:
        """Numba's typing: the implementation for the record's type (None: no match)."""
        impl = self.kinds.get(getattr(record, "instance_class", None))  # type: ignore[arg-type]
        if impl is None:
            return None

        def call(record: Any, *args: Any) -> Any:  # Numba wants the typer's parameters
            return impl(record, *args)

        return call

    def register(self, kind: type) -> Callable[[F], F]:
        """Decorator: ``impl`` is the implementation for records of type ``kind``."""

        def add(impl: F) -> F:
            self.kinds[kind] = impl
            return impl

        return add

    def __call__(self, record: Any, *args: Any) -> Any:
        """The implementation of ``type(record)`` applied to ``(record, *args)``.

        Raises:
            TypeError: No implementation is registered for ``type(record)``.
        """
        impl = self.kinds.get(type(record))
        if impl is None:
            known = ", ".join(sorted(k.__name__ for k in self.kinds))
            raise TypeError(
                f"{self.__name__}: no implementation for {type(record).__name__} ({known})"
            )
        return impl(record, *args)


def kind_function(stub: Callable[..., Any]) -> KindFunction:
    """Decorator: ``stub`` becomes a :class:`KindFunction` (register its kinds next)."""
    return KindFunction(stub)
