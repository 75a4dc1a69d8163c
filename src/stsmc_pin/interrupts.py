"""SIGTERM handled like Ctrl-C, and the exit status a signal-ended command reports.

``timeout``, systemd and cluster schedulers stop a program with SIGTERM,
whose default action kills Python at once: no partial run saved, temporary
files left behind. Inside :func:`interrupt_on_signals` SIGTERM raises
:class:`Terminated`, a :class:`KeyboardInterrupt`, so every path that already
handles Ctrl-C (the simulation saves its partial run with status
``"interrupted"``, atomic writes remove their temporary files, servers shut
down) handles SIGTERM the same way. The command line wraps every subcommand
in it and exits with :func:`exit_status` (130 after Ctrl-C, 143 after
SIGTERM, as a shell reports a process ended by that signal).

A new subcommand gets this by being dispatched through
:func:`stsmc_pin.cli.main`; code that catches ``KeyboardInterrupt`` itself
(a study that stops its loop) should call :func:`exit_status` for the
status to return. :func:`deferred` holds both signals off during a few
system calls that must not be split (swapping an output folder in).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_SIGINT = 128 + signal.SIGINT
#: Exit status after SIGTERM (128 + SIGTERM).
EXIT_SIGTERM = 128 + signal.SIGTERM

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []
_depth = [0]


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when SIGTERM arrives inside :func:`interrupt_on_signals`."""


def _handler(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    if signum == signal.SIGTERM:
        raise Terminated
    raise KeyboardInterrupt


@contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise (``KeyboardInterrupt``, :class:`Terminated`).

    The signal received is remembered for :func:`received` and
    :func:`exit_status`. Outside the main thread (where Python cannot set
    signal handlers) the block runs unchanged. The previous handlers are
    restored on exit; blocks nest, and the outermost one starts with no
    signal received.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth[0] == 0:
        _received.clear()
    previous = {s: signal.signal(s, _handler) for s in _SIGNALS}
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        for s, handler in previous.items():
            signal.signal(s, handler)


def received() -> int | None:
    """The last signal received inside :func:`interrupt_on_signals`, or None."""
    return _received[-1] if _received else None


def exit_status(exc: BaseException | None = None) -> int:
    """Exit status of a command stopped by a signal: 143 after SIGTERM, else 130.

    Args:
        exc: The interrupt caught, if any (a :class:`Terminated` means SIGTERM
            even when the handler was not the one recording it).
    """
    if isinstance(exc, Terminated) or received() == signal.SIGTERM:
        return EXIT_SIGTERM
    return EXIT_SIGINT


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends (then they are delivered).

    For a few system calls that must run together (renames that swap an
    output folder in, removing a temporary folder): an interrupt arriving
    meanwhile takes effect right after them, never between them.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
