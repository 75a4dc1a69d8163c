"""The result of a closed-loop run: logged arrays on the control sample grid.

Saved as ``run.npz`` with arrays ``t`` (N,), ``q``, ``v``, ``q_ref``,
``v_ref``, ``tau``, ``s``, ``k1``, ``k2`` (N, nv), ``joint_names`` (nv,), and
a JSON ``meta`` record (robot source, status, controller, configuration).
Files are written atomically: a temporary file in the same folder, then a
rename, so an interrupted write never leaves a half-written ``run.npz``.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from stsmc_pin.errors import ParameterError, ResultFileError
from stsmc_pin.models.continuous import wrap_error
from stsmc_pin.robot import RobotSource
from stsmc_pin.run_file import (
    MAX_RESULT_BYTES,
    check_layout,
    check_times,
    inspect_archive,
    parse_meta,
)

#: Names of the (N, nv) arrays of a result, in file order.
JOINT_ARRAYS = ("q", "v", "q_ref", "v_ref", "tau", "s", "k1", "k2")
#: Run status values.
STATUSES = ("completed", "diverged", "limit_exceeded", "step_limit", "interrupted")

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; rename it onto ``path`` on success.

    On an exception (Ctrl-C included) the temporary file is removed and
    ``path`` is left as it was.

    Args:
        path: File to write; missing parent folders are created.
        mode: Binary or text mode of the handle (``"wb"`` or ``"w"``).

    Yields:
        The open handle of the temporary file.

    Raises:
        IsADirectoryError: ``path`` is an existing folder (an ``OSError``,
            not a ``StsmcError``: the command line reports it as bad input).
        OSError: The parent folder cannot be created, or the temporary file
            cannot be created, written or renamed (e.g. no permission, disk
            full). Any exception raised by the caller's block is re-raised
            after the temporary file is removed.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, expected a file to write", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        # mkstemp creates 0600; give the file the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_UMASK)
        try:
            with os.fdopen(fd, mode) as handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            if exc.filename not in (None, tmp):
                raise
            # Name the file being written, not its temporary stand-in.
            raise OSError(exc.errno, exc.strerror, str(path)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_write(path, "wb") as handle:
        handle.write(text.encode("utf-8"))
    return Path(path)


def write_with(path: str | os.PathLike[str], writer: Callable[[IO[Any]], None]) -> Path:
    """Call ``writer(handle)`` on a binary handle and commit it atomically to ``path``."""
    with atomic_write(path, "wb") as handle:
        writer(handle)
    return Path(path)


@dataclass
class Result:
    """Logged closed-loop run.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint positions [rad or m], shape (N, nv).
        v: Joint velocities [rad/s or m/s], shape (N, nv).
        q_ref: Reference positions [rad or m], shape (N, nv).
        v_ref: Reference velocities [rad/s or m/s], shape (N, nv).
        tau: Applied torques (after any limit) [N m or N], shape (N, nv).
        s: Sliding variable [rad/s or m/s], shape (N, nv) (zero for controllers
            without one).
        k1: First STA gain [(rad/s)^(1/2)/s or (m/s)^(1/2)/s], shape (N, nv)
            (zero for controllers without one).
        k2: Second STA gain [rad/s^3 or m/s^3], shape (N, nv) (zero for
            controllers without one).
        joint_names: Names of the joints, length nv.
        robot: How to rebuild the controller's robot model.
        status: ``"completed"``, ``"diverged"``, ``"limit_exceeded"`` (the
            plant left its URDF position or velocity limits), ``"step_limit"``
            (the adaptive plant's step cap) or ``"interrupted"``.
        message: Human-readable reason when not completed (time and state).
        meta: Free-form record (controller, rate, configuration, clamp hits...).

    Raises:
        ParameterError: An unknown ``status`` or an array whose shape is not
            (N, nv).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    tau: np.ndarray
    s: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    joint_names: list[str]
    robot: RobotSource = field(default_factory=RobotSource)
    status: str = "completed"
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ParameterError(f"status: '{self.status}' not one of {', '.join(STATUSES)}")
        n = self.t.shape[0]
        nv = len(self.joint_names)
        for name in JOINT_ARRAYS:
            arr = getattr(self, name)
            if arr.shape != (n, nv):
                raise ParameterError(f"{name}: expected shape ({n}, {nv}), got {arr.shape}")

    @property
    def nv(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def completed(self) -> bool:
        """Whether the run reached its final time."""
        return self.status == "completed"

    @property
    def e(self) -> np.ndarray:
        """Position error ``q - q_ref`` [rad or m], shape (N, nv).

        On a continuous joint (``meta["continuous_joints"]``) the short way,
        wrapped into ``[-pi, pi)``.
        """
        continuous = set(self.meta.get("continuous_joints", ()))
        if not continuous:
            return self.q - self.q_ref
        mask = np.array([j in continuous for j in self.joint_names], dtype=bool)
        return wrap_error(self.q - self.q_ref, mask)

    @property
    def de(self) -> np.ndarray:
        """Velocity error ``v - v_ref`` [rad/s or m/s], shape (N, nv)."""
        return self.v - self.v_ref

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the result to ``path`` (``.npz``) atomically; return the path."""
        meta = {
            "robot": self.robot.to_dict(),
            "status": self.status,
            "message": self.message,
            **self.meta,
        }
        arrays = {name: getattr(self, name) for name in JOINT_ARRAYS}
        return write_with(
            path,
            lambda handle: np.savez(
                handle,
                t=self.t,
                joint_names=np.array(self.joint_names, dtype=str),
                meta=np.array(json.dumps(meta)),
                **arrays,
            ),
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str], max_bytes: int = MAX_RESULT_BYTES) -> Result:
        """Read a result written by :meth:`save`, checking it first (:mod:`stsmc_pin.run_file`).

        Args:
            path: The ``.npz`` file.
            max_bytes: Most uncompressed bytes accepted (the memory a load may
                take) [bytes].

        Raises:
            ResultFileError: Missing, truncated or foreign file, missing
                arrays, sizes above ``max_bytes`` or not matching the declared
                shapes, wrong types or shapes, times not finite and
                increasing, or metadata of the wrong types.
        """
        path = Path(path)
        if not path.is_file():
            raise ResultFileError(f"result file {path}: no such file")
        if not zipfile.is_zipfile(path):  # else np.load tries it as a pickle and says so
            raise ResultFileError(
                f"result file {path}: not a complete .npz archive (truncated, or another format)"
            )
        keys = ("t", "joint_names", "meta", *JOINT_ARRAYS)
        check_layout(path, inspect_archive(path, keys, max_bytes), JOINT_ARRAYS)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: np.asarray(data[k], dtype=float) for k in ("t", *JOINT_ARRAYS)}
                names = [str(x) for x in data["joint_names"]]
                meta_text = str(data["meta"])
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            raise ResultFileError(f"result file {path}: unreadable or truncated ({exc})") from None
        check_times(path, arrays["t"])
        meta = parse_meta(path, meta_text, STATUSES)
        robot = RobotSource.from_dict(meta.pop("robot", {}))
        status = meta.pop("status", "completed")
        message = meta.pop("message", "")
        try:
            return cls(
                joint_names=names, robot=robot, status=status, message=message, meta=meta, **arrays
            )
        except ValueError as exc:
            raise ResultFileError(f"result file {path}: inconsistent ({exc})") from None
