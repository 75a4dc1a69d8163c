"""One-run output folders: written aside, swapped in whole.

A command's files (``run.npz``, metrics, figures, the replay page, a
comparison) belong together, so they are never written one by one over a
previous run's. :func:`output_folder` does it like this:

1. **Before anything runs**: it takes a lock beside the folder
   (``.NAME.lock``; a second command writing into the same folder is
   refused), creates a fresh temporary folder beside it (``.NAME.XXXX.tmp``:
   the parent is writable) and checks the free space there against the
   caller's estimate. A folder that holds files stsmc-pin did not write is
   refused, since it is replaced as a whole.
2. The command writes every file into the temporary folder.
3. **When the block ends normally** the temporary folder takes the
   folder's place in one ``renameat2(RENAME_EXCHANGE)`` (two renames where
   the system has no exchange), with Ctrl-C and SIGTERM held off meanwhile;
   the previous run is then removed.
4. **When it ends with an exception** (a failed write, a full disk, Ctrl-C,
   SIGTERM) the temporary folder is removed and the previous run stays as it
   was. An ``OSError`` about a file in the temporary folder is re-raised
   naming the file's final path.

Only a ``SIGKILL`` or a crash between the two renames of the fallback can
leave the previous run under its temporary name (``.NAME.XXXX.old``).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from stsmc_pin.errors import OutputError
from stsmc_pin.interrupts import deferred

#: File in every output folder, naming the command that wrote it.
MARKER = ".stsmc-pin"
#: Files a folder written by an earlier version (without :data:`MARKER`) may hold.
KNOWN_OUTPUTS = frozenset(
    {
        "run.npz",
        "metrics.json",
        "config.toml",
        "replay.html",
        "comparison.md",
        "comparison.json",
        "positions.png",
        "velocities.png",
        "errors.png",
        "velocity_errors.png",
        "torques.png",
        "sliding_surfaces.png",
    }
)
#: Space always asked for on top of a command's estimate [bytes].
SPACE_MARGIN = 16 * 2**20

_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputFolder:
    """The folder a command writes into while :func:`output_folder` is open.

    Attributes:
        path: The temporary folder the files go into.
        target: The folder they will be in once swapped in.
    """

    def __init__(self, path: Path, target: Path) -> None:
        self.path = path
        self.target = target

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def final(self, path: str | os.PathLike[str]) -> Path:
        """Where a file written into :attr:`path` will be once swapped in."""
        path = Path(path)
        try:
            return self.target / path.relative_to(self.path)
        except ValueError:
            return path


def _check_owned(target: Path) -> None:
    """Refuse a folder that holds files stsmc-pin did not write (it is replaced whole)."""
    if not target.exists():
        return
    if not target.is_dir():
        raise OutputError(f"{target}: is a file, expected a folder")
    entries = sorted(p.name for p in target.iterdir())
    if not entries or MARKER in entries:
        return
    foreign = [n for n in entries if n not in KNOWN_OUTPUTS and not n.startswith("config-")]
    if foreign or "run.npz" not in entries and "comparison.md" not in entries:
        shown = foreign[0] if foreign else entries[0]
        raise OutputError(
            f"{target}: holds files stsmc-pin did not write (e.g. '{shown}'); an output folder "
            "is replaced as a whole, so choose a new or empty folder"
        )


def _lock(target: Path) -> tuple[int, Path]:
    """Hold an exclusive lock beside ``target``; return its descriptor and path."""
    lock = target.parent / f".{target.name}.lock"
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise OutputError(
                f"{target}: cannot write in {target.parent} ({exc.strerror or exc})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(
                f"{target}: another stsmc-pin command is writing this folder (lock {lock}); "
                "wait for it to end or choose another folder"
            ) from None
        # The holder before us may have removed the lock file: lock the current one.
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            return fd, lock
        os.close(fd)


def _unlock(fd: int, lock: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        lock.unlink()
    os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _swap_in(staging: Path, target: Path) -> None:
    """Put ``staging`` at ``target``; the previous ``target`` (if any) is removed."""
    if not target.exists():
        os.rename(staging, target)
        return
    if _exchange(staging, target):
        shutil.rmtree(staging, ignore_errors=True)  # now the previous run
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    os.rename(target, old)  # onto the empty folder just made
    os.rename(staging, target)
    shutil.rmtree(old, ignore_errors=True)


def check_free_space(folder: Path, need_bytes: int, target: Path) -> None:
    """Refuse to start when ``folder``'s file system has less than ``need_bytes`` free.

    Raises:
        OutputError: Naming the folder, the space needed and the space free.
    """
    free = shutil.disk_usage(folder).free
    if free < need_bytes:
        raise OutputError(
            f"{target}: needs about {need_bytes / 2**20:.1f} MB, only "
            f"{free / 2**20:.1f} MB free on its file system"
        )


@contextmanager
def output_folder(
    target: str | os.PathLike[str], *, need_bytes: int = 0, command: str = "run"
) -> Iterator[OutputFolder]:
    """Write a command's files aside and swap them in when the block ends normally.

    Args:
        target: The output folder (created with its parents if needed).
        need_bytes: Estimate of the bytes the command writes; the free space
            must cover it plus :data:`SPACE_MARGIN` [bytes].
        command: Recorded in :data:`MARKER` (``"run"``, ``"demo"``, ...).

    Yields:
        The :class:`OutputFolder` to write into.

    Raises:
        OutputError: Another command holds the folder, the folder holds
            files stsmc-pin did not write, its parent is not writable, or
            there is not enough free space (all before the block runs).
        OSError: Swapping the folder in failed, or the block's own
            ``OSError`` naming the file's final path; the previous content
            is kept in every case.
    """
    target = Path(os.path.abspath(target))
    if target.is_symlink():
        target = target.resolve()
    _check_owned(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"{target}: cannot create {exc.filename or target.parent} ({exc.strerror or exc})"
        ) from None
    fd, lock = _lock(target)
    staging: Path | None = None
    try:
        try:
            staging = Path(
                tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            )
            os.chmod(staging, 0o777 & ~_UMASK)
        except OSError as exc:
            raise OutputError(
                f"{target}: cannot write in {target.parent} ({exc.strerror or exc})"
            ) from None
        check_free_space(staging, need_bytes + SPACE_MARGIN, target)
        folder = OutputFolder(staging, target)
        try:
            yield folder
            (staging / MARKER).write_text(f"{command}\n", encoding="utf-8")
        except OSError as exc:
            raise _renamed(exc, folder) from None
        with deferred():
            _swap_in(staging, target)
            staging = None
    finally:
        with deferred():
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            _unlock(fd, lock)


def _renamed(exc: OSError, folder: OutputFolder) -> OSError:
    """``exc`` naming the final path of the file it is about."""
    filename = exc.filename
    if filename is None:
        return exc
    final = folder.final(filename)
    if final == Path(filename):
        return exc
    return OSError(exc.errno, exc.strerror, str(final))
