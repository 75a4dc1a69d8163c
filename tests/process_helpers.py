"""A command run with its stderr on a terminal, signalled once it is surely simulating."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

#: Bounds on waiting for a child [s]: hang guards only, generous for a loaded
#: machine (a fresh process imports Pinocchio and loads or compiles its kernels).
START_WAIT = 600.0
END_WAIT = 600.0

_BAR_TIME = re.compile(rb"simulating \[[#.]*\] t = (\d+\.\d+)/")


def bar_past(t_min: float) -> Callable[[bytes], bool]:
    """Whether the output shows a progress bar at simulated time ``t >= t_min`` [s]."""

    def seen(output: bytes) -> bool:
        return any(float(t) >= t_min for t in _BAR_TIME.findall(output))

    return seen


def read_until(fd: int, until: Callable[[bytes], bool] | None, timeout: float) -> bytes:
    """Read ``fd`` until ``until(output so far)`` holds (None: until EOF) or ``timeout`` passes."""
    seen = b""
    deadline = time.monotonic() + timeout
    while (until is None or not until(seen)) and time.monotonic() < deadline:
        if select.select([fd], [], [], 0.1)[0]:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
    return seen


def signal_while_simulating(
    args: list[str],
    cwd: Path,
    sig: int,
    meanwhile: Callable[[], None] | None = None,
    t_min: float = 0.5,
) -> tuple[int, str]:
    """Run ``stsmc-pin ARGS``; send ``sig`` once it has simulated ``t_min``; (status, stderr).

    stderr is a terminal, so a run shows its progress bar once it has
    simulated for 2 s of wall time (on a loaded machine the first bar may
    show t = 0): the signal is sent when a bar shows ``t >= t_min``
    [simulated s], when the simulation is surely running (after
    ``meanwhile()``, if given). Nothing is timed: the waits are bounded by
    :data:`START_WAIT` and :data:`END_WAIT` only.
    """
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "stsmc_pin.cli", *args],
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=slave,
    )
    os.close(slave)
    try:
        running = bar_past(t_min)
        started = read_until(master, running, timeout=START_WAIT)
        assert running(started), started
        if meanwhile is not None:
            meanwhile()
        proc.send_signal(sig)
        rest = read_until(master, None, timeout=END_WAIT)  # to EOF: the command has ended
        proc.wait(timeout=END_WAIT)
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, (started + rest).decode(errors="replace")


def run_cli(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """``stsmc-pin ARGS`` in ``cwd`` with this interpreter; its exit status and output."""
    return subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
