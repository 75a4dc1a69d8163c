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


def read_until(fd: int, marker: bytes | re.Pattern[bytes] | None, timeout: float) -> bytes:
    """Read ``fd`` until ``marker`` shows up or matches (None: until EOF) or ``timeout`` passes [s]."""

    def found(seen: bytes) -> bool:
        if marker is None:
            return False
        return marker in seen if isinstance(marker, bytes) else bool(marker.search(seen))

    seen = b""
    deadline = time.monotonic() + timeout
    while not found(seen) and time.monotonic() < deadline:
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
    args: list[str], cwd: Path, sig: int, meanwhile: Callable[[], None] | None = None
) -> tuple[int, str]:
    """Run ``stsmc-pin ARGS``; send ``sig`` once it shows its progress bar; (status, stderr).

    stderr is a terminal, so a run shows its progress bar once it has
    simulated for 2 s: the signal is sent only then, when the simulation is
    surely running (after ``meanwhile()``, if given).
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
        started = read_until(master, b"simulating [", timeout=120.0)
        assert b"simulating [" in started, started
        if meanwhile is not None:
            meanwhile()
        proc.send_signal(sig)
        rest = read_until(master, None, timeout=120.0)  # to EOF: the command has ended
        proc.wait(timeout=30)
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
