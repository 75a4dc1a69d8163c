"""A ``run.npz`` checked before it is loaded: sizes, shapes, types, times, metadata.

A run file is something users share and ``stsmc-pin replay`` opens, so
nothing in it is trusted before it is checked:

1. From the zip headers and each array's ``.npy`` header alone (nothing is
   decompressed beyond those few bytes): the total uncompressed size is at
   most ``max_bytes`` (:data:`MAX_RESULT_BYTES` by default), each array's
   declared shape and type account exactly for its stored size, the types
   are real numbers (``t`` and the joint arrays), text (``joint_names``,
   ``meta``), never objects, and the shapes agree: ``t`` (N,) with N >= 1,
   every joint array (N, nv), ``joint_names`` (nv,), ``meta`` a scalar.
   Loading then needs at most ``max_bytes`` of memory, whatever the file.
2. After loading: ``t`` finite and strictly increasing; ``meta`` a JSON object
   nested at most :data:`MAX_META_DEPTH` deep whose ``robot``, ``status`` and
   ``message`` have the types :class:`~stsmc_pin.result.Result` needs.

Every refusal is a :class:`~stsmc_pin.errors.ResultFileError` naming the
file and what is wrong.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stsmc_pin.errors import ResultFileError

#: Largest total uncompressed size of a run file's arrays [bytes]: 1 GiB, a
#: 7-joint arm logged for 2 million samples (33 min at 1 kHz).
MAX_RESULT_BYTES = 1 << 30
#: Deepest nesting of lists and objects accepted in ``meta``.
MAX_META_DEPTH = 64
#: Robot source kinds a run file may name (as :class:`~stsmc_pin.robot.RobotSource`).
ROBOT_KINDS = ("default", "urdf", "xacro", "mjcf", "example", "pinocchio")


def _header(handle: Any) -> tuple[tuple[int, ...], np.dtype[Any]]:
    version = np.lib.format.read_magic(handle)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
    else:
        raise ValueError(f"unknown .npy format version {version}")
    return tuple(int(n) for n in shape), dtype


def inspect_archive(
    path: Path, names: Sequence[str], max_bytes: int = MAX_RESULT_BYTES
) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """Shape and type of each array ``names`` of an ``.npz``, from its headers only.

    Args:
        path: The archive.
        names: The arrays that must be there.
        max_bytes: Most uncompressed bytes accepted in total.

    Returns:
        Array name to (shape, dtype).

    Raises:
        ResultFileError: An array missing, the total size above ``max_bytes``,
            a header that cannot be read, or a declared shape and type that do
            not account for the stored size.
    """
    where = f"result file {path}"
    try:
        with zipfile.ZipFile(path) as archive:
            infos = {i.filename: i for i in archive.infolist()}
            missing = [n for n in names if f"{n}.npy" not in infos]
            if missing:
                raise ResultFileError(f"{where}: not a stsmc_pin result (missing {missing})")
            total = sum(i.file_size for i in infos.values())
            if total > max_bytes:
                raise ResultFileError(
                    f"{where}: holds {total} bytes uncompressed, more than the {max_bytes} "
                    "a run file may hold"
                )
            found = {}
            for name in names:
                info = infos[f"{name}.npy"]
                with archive.open(info) as handle:
                    shape, dtype = _header(handle)
                    header_bytes = handle.tell()
                if dtype.hasobject:
                    raise ResultFileError(f"{where}: array {name} holds Python objects")
                declared = math.prod(shape) * dtype.itemsize
                if declared != info.file_size - header_bytes:
                    raise ResultFileError(
                        f"{where}: array {name} declares shape {shape} of {dtype} "
                        f"({declared} bytes) but stores {info.file_size - header_bytes} bytes"
                    )
                found[name] = (shape, dtype)
    except ResultFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, SyntaxError) as exc:
        raise ResultFileError(f"{where}: unreadable or truncated ({exc})") from None
    return found


def check_layout(
    path: Path,
    arrays: Mapping[str, tuple[tuple[int, ...], np.dtype[Any]]],
    joint_arrays: Sequence[str],
) -> None:
    """Refuse types and shapes other than a result's (see the module docstring).

    Raises:
        ResultFileError: Naming the array, its shape or type, and what is expected.
    """
    where = f"result file {path}"
    t_shape, _ = arrays["t"]
    if len(t_shape) != 1 or t_shape[0] < 1:
        raise ResultFileError(f"{where}: t: expected a 1-D array of N >= 1 times, got {t_shape}")
    names_shape, names_dtype = arrays["joint_names"]
    if len(names_shape) != 1 or names_shape[0] < 1 or names_dtype.kind != "U":
        raise ResultFileError(
            f"{where}: joint_names: expected a 1-D array of strings, got {names_shape} "
            f"of {names_dtype}"
        )
    meta_shape, meta_dtype = arrays["meta"]
    if meta_shape != () or meta_dtype.kind != "U":
        raise ResultFileError(
            f"{where}: meta: expected one JSON string, got {meta_shape} of {meta_dtype}"
        )
    expected = (t_shape[0], names_shape[0])
    for name in ("t", *joint_arrays):
        shape, dtype = arrays[name]
        if dtype.kind not in "fiu":
            raise ResultFileError(f"{where}: {name}: expected real numbers, got {dtype}")
        if name != "t" and shape != expected:
            raise ResultFileError(
                f"{where}: inconsistent shapes: {name} is {shape}, expected {expected} "
                "(t is (N,), joint_names (nv,))"
            )


def check_times(path: Path, t: np.ndarray) -> None:
    """Refuse sample times that are not finite and strictly increasing.

    Raises:
        ResultFileError: Naming the first offending sample.
    """
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        k = int(bad[0])
        raise ResultFileError(f"result file {path}: t[{k}] is {t[k]}, expected finite times")
    steps = np.flatnonzero(np.diff(t) <= 0.0)
    if steps.size:
        k = int(steps[0]) + 1
        raise ResultFileError(
            f"result file {path}: t must increase, but t[{k}] = {t[k]:g} follows "
            f"t[{k - 1}] = {t[k - 1]:g}"
        )


def _depth(value: object) -> int:
    """Nesting depth of a parsed JSON value, without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            children = item.values() if isinstance(item, dict) else item
            stack.extend((c, depth + 1) for c in children)
    return deepest


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _strings(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def parse_meta(path: Path, text: str, statuses: Sequence[str]) -> dict[str, Any]:
    """The ``meta`` record: a JSON object whose robot, status and message are well typed.

    Raises:
        ResultFileError: Not JSON, nested too deep, not an object, or a key
            of the wrong type (named as ``meta.robot.gravity``).
    """
    where = f"result file {path}: meta"
    try:
        meta = json.loads(text)
    except RecursionError:
        raise ResultFileError(f"{where}: nested deeper than JSON can be read") from None
    except ValueError as exc:
        raise ResultFileError(f"{where}: not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ResultFileError(f"{where}: expected a JSON object, got {type(meta).__name__}")
    if _depth(meta) > MAX_META_DEPTH:
        raise ResultFileError(f"{where}: nested more than {MAX_META_DEPTH} levels deep")
    robot = meta.get("robot", {})
    if not isinstance(robot, dict):
        raise ResultFileError(f"{where}.robot: expected an object, got {type(robot).__name__}")
    kind = robot.get("kind", "default")
    if kind not in ROBOT_KINDS:
        raise ResultFileError(
            f"{where}.robot.kind: expected one of {', '.join(ROBOT_KINDS)}, got {_short(kind)}"
        )
    if not isinstance(robot.get("name", ""), str):
        raise ResultFileError(f"{where}.robot.name: expected a string")
    for key in ("locked_joints", "package_dirs"):
        if not _strings(robot.get(key, [])):
            raise ResultFileError(f"{where}.robot.{key}: expected a list of strings")
    for key in ("xacro_args", "files"):
        table = robot.get(key, {})
        if not (isinstance(table, dict) and _strings(list(table.values()))):
            raise ResultFileError(f"{where}.robot.{key}: expected an object of strings")
    gravity = robot.get("gravity", 9.81)
    if (
        isinstance(gravity, bool)
        or not isinstance(gravity, int | float)
        or not (math.isfinite(gravity) and gravity >= 0.0)
    ):
        raise ResultFileError(
            f"{where}.robot.gravity: expected a finite number >= 0 [m/s^2], got {_short(gravity)}"
        )
    status = meta.get("status", "completed")
    if status not in statuses:
        raise ResultFileError(
            f"{where}.status: expected one of {', '.join(statuses)}, got {_short(status)}"
        )
    if not isinstance(meta.get("message", ""), str):
        raise ResultFileError(f"{where}.message: expected a string")
    return meta
