"""An output folder holds one run (issue 17, cases 4, 5 and 10): written aside, swapped in whole.

The full-disk and read-only cases run on a small tmpfs mounted for the test,
which needs root (CI runs as root); elsewhere they are skipped, saying so
(and fail when CI=true).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from process_helpers import signal_while_simulating

from stsmc_pin import outputs
from stsmc_pin.cli import EXIT_TERMINATED, main
from stsmc_pin.config import Experiment
from stsmc_pin.errors import OutputError
from stsmc_pin.interrupts import Terminated, interrupt_on_signals
from stsmc_pin.outputs import MARKER, output_folder
from stsmc_pin.result import Result, atomic_write

#: Hang guard for a child process [s] (generous: a loaded machine).
WAIT = 600.0


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _leftovers(root: Path) -> list[str]:
    """Temporary folders or files, and locks, anywhere under ``root``."""
    return sorted(
        str(p.relative_to(root))
        for p in root.rglob(".*")
        if p.name != MARKER and (p.suffix in (".tmp", ".old", ".lock"))
    )


def _config(folder: Path, name: str, duration: float) -> Path:
    path = folder / name
    path.write_text(f"[simulation]\nduration = {duration}\n")
    return path


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    """A 32 MB tmpfs mounted for the test."""
    if os.geteuid() != 0:
        reason = "mounting a tmpfs needs root (CI runs as root)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {reason}")
        pytest.skip(reason)
    mount = tmp_path / "fs"
    mount.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(mount)], check=True)
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=True)


def _fill(fs: Path, leave_bytes: int) -> None:
    """Fill ``fs`` until about ``leave_bytes`` are free."""
    free = os.statvfs(fs).f_bavail * os.statvfs(fs).f_frsize
    with (fs / "filler").open("wb") as handle:
        handle.write(bytes(max(0, free - leave_bytes)))


@dataclass
class RunA:
    """Run A written into the small file system ``fs``: its folder and its files."""

    fs: Path
    out: Path
    files: dict[str, bytes]

    def run_b(self, duration: float) -> int:
        """``stsmc-pin run`` of B into A's folder; its exit status."""
        return main(
            ["run", str(_config(self.fs.parent, "b.toml", duration)), "--out", str(self.out)]
        )

    def assert_kept(self) -> None:
        """A's files, unchanged, and nothing temporary left on the file system."""
        assert _snapshot(self.out) == self.files and _leftovers(self.fs) == []


@pytest.fixture
def run_a(small_fs: Path, capsys: pytest.CaptureFixture[str]) -> RunA:
    out = small_fs / "out"
    assert main(["run", str(_config(small_fs.parent, "a.toml", 0.3)), "--out", str(out)]) == 0
    capsys.readouterr()
    return RunA(small_fs, out, _snapshot(out))


def test_full_disk_is_found_before_simulating_and_keeps_run_a(
    run_a: RunA, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _fill(run_a.fs, 4 * 2**20)

    def simulated(*args: object, **kwargs: object) -> None:
        pytest.fail("B was simulated before its output folder was checked")

    monkeypatch.setattr(Experiment, "run", simulated)
    assert run_a.run_b(600.0) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(run_a.out) in err and "MB free on its file system" in err
    run_a.assert_kept()


def test_disk_full_while_writing_names_the_file_and_keeps_run_a(
    run_a: RunA, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The estimate can be wrong: let the run start with 100 kB free.
    monkeypatch.setattr(outputs, "check_free_space", lambda *args: None)
    _fill(run_a.fs, 100_000)
    assert run_a.run_b(0.4) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    # The file named is the real one, in the output folder, not a temporary stand-in.
    named = err.split("error: ", 1)[1].split(": No space")[0]
    assert Path(named).parent == run_a.out and ".tmp" not in named
    run_a.assert_kept()


def test_ctrl_c_while_writing_figures_keeps_run_a(
    run_a: RunA, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from stsmc_pin import figures

    real = figures.write_figures

    def one_then_ctrl_c(result: Result, folder: Path) -> list[Path]:
        real(result, folder)  # the figures are written...
        raise KeyboardInterrupt  # ...and Ctrl-C arrives before the page

    monkeypatch.setattr(figures, "write_figures", one_then_ctrl_c)
    assert run_a.run_b(0.4) == 130
    assert "interrupted" in capsys.readouterr().err
    # Not B's run.npz, metrics and figures next to A's page: A, whole.
    run_a.assert_kept()


def test_read_only_folder_is_found_before_simulating(
    small_fs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    out = small_fs / "out"
    assert main(["run", str(_config(small_fs.parent, "b.toml", 600.0)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out}: cannot" in err and "Read-only file system" in err


def test_a_folder_with_other_files_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    config = _config(tmp_path, "c.toml", 0.05)
    # --out . would replace the current folder: refused, the files stay.
    assert main(["run", str(config), "--out", str(tmp_path), "--no-figures"]) == 2
    assert "holds files stsmc-pin did not write" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine" and config.is_file()


def test_a_folder_is_replaced_whole(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(_config(tmp_path, "a.toml", 0.05)), "--out", str(out)]) == 0
    assert (out / "replay.html").is_file()
    # B without a page: A's page must not stay next to B's run.
    assert (
        main(["run", str(_config(tmp_path, "b.toml", 0.06)), "--out", str(out), "--no-replay"]) == 0
    )
    capsys.readouterr()
    assert not (out / "replay.html").exists()
    assert Result.load(out / "run.npz").t[-1] == pytest.approx(0.06)
    assert (out / MARKER).read_text() == "run\n" and _leftovers(tmp_path) == []


def test_the_lock_refuses_a_second_writer(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with output_folder(out) as folder:
        (folder / "a.txt").write_text("a")
        refused = pytest.raises(OutputError, match="another stsmc-pin command is writing")
        with refused, output_folder(out):
            pass
    assert (out / "a.txt").read_text() == "a" and _leftovers(tmp_path) == []


def test_sigterm_saves_the_partial_run_and_a_second_run_is_refused(tmp_path: Path) -> None:
    _config(tmp_path, "long.toml", 600.0)
    second: list[subprocess.CompletedProcess[str]] = []

    def run_again() -> None:  # while the first simulates: refused, the first goes on
        second.append(
            subprocess.run(
                [sys.executable, "-m", "stsmc_pin.cli", "run", "long.toml", "--out", "out"],
                cwd=tmp_path,
                capture_output=True,
                text=True,
                timeout=WAIT,
                check=False,
            )
        )

    args = ["run", "long.toml", "--out", "out", "--no-figures"]
    code, err = signal_while_simulating(args, tmp_path, signal.SIGTERM, run_again)
    assert second[0].returncode == 2 and second[0].stderr.count("\n") == 1
    assert "another stsmc-pin command is writing" in second[0].stderr
    assert code == EXIT_TERMINATED == 143, err
    assert "Traceback" not in err and "interrupted at t = " in err
    result = Result.load(tmp_path / "out" / "run.npz")
    assert result.status == "interrupted" and 0.0 < result.t[-1] < 600.0
    assert (tmp_path / "out" / "replay.html").is_file() and _leftovers(tmp_path) == []


def test_sigterm_during_demo_keeps_the_main_run(tmp_path: Path) -> None:
    args = ["demo", "--duration", "600", "--out", "o"]
    code, err = signal_while_simulating(args, tmp_path, signal.SIGTERM)
    assert code == 143, err
    assert "Traceback" not in err and "demo: interrupted" in err
    assert Result.load(tmp_path / "o" / "run.npz").status == "interrupted"
    assert not (tmp_path / "o" / "comparison.md").exists() and _leftovers(tmp_path) == []


def test_sigterm_during_compare_keeps_the_previous_comparison(tmp_path: Path) -> None:
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "comparison.md").write_text("previous")
    (tmp_path / "o" / MARKER).write_text("compare\n")
    _config(tmp_path, "long.toml", 600.0)
    code, err = signal_while_simulating(
        ["compare", "long.toml", "--out", "o"], tmp_path, signal.SIGTERM
    )
    assert code == 143, err
    assert "Traceback" not in err and "compare: interrupted" in err
    assert (tmp_path / "o" / "comparison.md").read_text() == "previous"
    assert _leftovers(tmp_path) == []


def test_sigterm_during_an_atomic_write_leaves_no_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    path.write_text("previous")
    with pytest.raises(Terminated), interrupt_on_signals(), atomic_write(path) as handle:
        handle.write(b"half of the new")
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)  # the handler interrupts this
    assert path.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]
