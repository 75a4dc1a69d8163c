"""Expand a xacro file into URDF text in this process (the PyPI package ``xacro``; no ROS).

What a vendor's xacro needs works: ``<xacro:include>``, ``<xacro:arg>`` given
by ``xacro_args``, ``$(arg NAME)``, ``$(find PKG)`` and
``xacro.load_yaml(...)``. ``$(find PKG)`` is the folder ``DIR/PKG`` of the
first ``DIR`` of ``package_dirs`` that has it (or a ``DIR`` that is itself
named ``PKG``), the xacro file's folder and its parents first when no
``package_dirs`` are given.

A xacro file is a small program; its expansion must not read what the
robot's files do not hold. So every file it opens (includes, YAML) must lie
in the xacro's folder, a ``package_dirs`` folder or a package folder
``$(find ...)`` resolved, XML files are checked by :mod:`defusedxml` (no
DOCTYPE or entity) before xacro reads them, ``$(env NAME)`` is refused and
``$(optenv NAME DEFAULT)`` is always ``DEFAULT`` (the environment is not
the robot's). xacro keeps its state in module globals: one expansion runs
at a time.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from stsmc_pin.errors import MissingDependencyError, RobotModelError, one_line
from stsmc_pin.meshes import inside, parse_xml
from stsmc_pin.models.urdf import MAX_MODEL_BYTES, default_package_dirs

#: File name endings read as xacro (``[robot] urdf`` and ``stsmc-pin check``).
XACRO_SUFFIXES = (".xacro", ".urdf.xacro")
_LOCK = threading.Lock()


def is_xacro(path: str | Path) -> bool:
    """Whether ``path`` names a xacro file (by its ending)."""
    return str(path).lower().endswith(XACRO_SUFFIXES)


def find_package(name: str, package_dirs: Sequence[str]) -> Path | None:
    """The folder ``$(find name)`` stands for, or None.

    ``DIR/name`` for the first ``DIR`` that has it, or a ``DIR`` named ``name``.
    """
    for d in package_dirs:
        base = Path(d)
        if (base / name).is_dir():
            return base / name
        if base.name == name and base.is_dir():
            return base
    return None


class _Expansion:
    """The hooks one expansion installs in xacro, and what it saw."""

    def __init__(self, path: Path, package_dirs: Sequence[str]) -> None:
        self.path = path
        self.search = [str(path.parent), *package_dirs]
        self.roots = [path.parent, *(Path(d) for d in package_dirs)]
        #: Every file the expansion read -> its SHA-256.
        self.files: dict[str, str] = {}

    def find(self, pkg: str) -> str:
        found = find_package(pkg, self.search)
        if found is None:
            raise RobotModelError(
                f"xacro {self.path}: $(find {pkg}): no folder '{pkg}' in package_dirs "
                f"{self.search}; add the folder that holds {pkg} to package_dirs"
            )
        self.roots.append(found)
        return str(found)

    def open(self, file: Any, *args: Any, **kwargs: Any) -> IO[Any]:
        """xacro's ``open``: only the robot's files, XML checked by defusedxml."""
        path = Path(str(file))
        if not path.is_absolute():
            path = self.path.parent / path
        if not inside(path, self.roots):
            raise RobotModelError(
                f"xacro {self.path}: reads {path.resolve()}, outside the robot's folders "
                f"({', '.join(str(r) for r in self.roots)}); add its folder to package_dirs"
            )
        real = path.resolve()
        if real.is_file() and real.stat().st_size > MAX_MODEL_BYTES:
            raise RobotModelError(f"xacro {self.path}: {real} is larger than a model file")
        raw = real.read_bytes()
        self.files[str(real)] = hashlib.sha256(raw).hexdigest()
        if raw.lstrip()[:1] == b"<":
            parse_xml(raw, f"xacro {real}")
            return io.BytesIO(raw)
        return io.StringIO(raw.decode("utf-8"))


@contextlib.contextmanager
def _hooks(expansion: _Expansion) -> Iterator[Any]:
    try:
        import xacro
        import xacro.substitution_args as subst
    except ImportError:  # pragma: no cover - a dependency of the package
        raise MissingDependencyError(
            "a .xacro robot needs the package 'xacro': pip install xacro"
        ) from None

    def no_env(resolved: str, a: str, args: list[str], context: dict[str, Any]) -> str:
        raise RobotModelError(
            f"xacro {expansion.path}: $({a}) reads the environment; give the value as an "
            "argument instead (xacro_args)"
        )

    def default_only(resolved: str, a: str, args: list[str], context: dict[str, Any]) -> str:
        return resolved.replace(f"$({a})", " ".join(args[1:]))

    saved = (subst._eval_find, subst._env, subst._optenv, getattr(xacro, "open", None))
    subst._eval_find = expansion.find
    subst._env, subst._optenv = no_env, default_only
    # xacro's parse() and load_yaml() call open() from its module globals.
    xacro.open = expansion.open
    try:
        yield xacro
    finally:
        subst._eval_find, subst._env, subst._optenv = saved[:3]
        if saved[3] is None:
            del xacro.open
        else:
            xacro.open = saved[3]


def expand_xacro(
    path: Path, args: Mapping[str, str] | None = None, package_dirs: Sequence[str] | None = None
) -> tuple[str, dict[str, str]]:
    """The URDF text a xacro file expands to, and the files it read.

    Args:
        path: The xacro file (resolved).
        args: Values of its ``<xacro:arg>`` arguments (strings).
        package_dirs: Folders ``$(find PKG)`` searches; None: the xacro's
            folder and its parents.

    Returns:
        ``(urdf_text, {file: sha256})`` for the xacro and every file it read.

    Raises:
        RobotModelError: A missing file, a package not found, a file outside
            the robot's folders, an XML DOCTYPE, ``$(env ...)``, or any error
            xacro reports (one line, naming the xacro).
    """
    dirs = default_package_dirs(path) if package_dirs is None else list(package_dirs)
    expansion = _Expansion(path, dirs)
    mappings = {str(k): str(v) for k, v in (args or {}).items()}
    sink = io.StringIO()
    with _LOCK, _hooks(expansion) as xacro, contextlib.redirect_stderr(sink):
        try:
            doc = xacro.process_file(str(path), mappings=mappings)
            text = doc.toprettyxml(indent="  ")
        except RobotModelError:
            raise
        except Exception as exc:  # xacro raises its own, and what its expressions raise
            cause = getattr(exc, "exc", None) or exc
            raise RobotModelError(
                f"xacro {path}: {one_line(str(cause) or type(cause).__name__)}"
            ) from None
    if len(text) > MAX_MODEL_BYTES:
        raise RobotModelError(f"xacro {path}: expands to more than a model file holds")
    return text, expansion.files
