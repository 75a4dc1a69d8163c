"""The command line: bad arguments and package errors are one line and exit status 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stsmc_pin.cli import main


def _run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``stsmc-pin argv`` run in-process."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse exits on bad arguments and --version
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        ([], "required"),
        (["nosuch"], "invalid choice"),
        (["demo", "--rate", "-5"], "--rate"),
        (["demo", "--rate", "fast"], "--rate"),
        (["demo", "--duration", "nan"], "--duration"),
        (["demo", "--discretization", "trapezoid"], "--discretization"),
        (["demo", "--bogus"], "unrecognized"),
    ],
)
def test_bad_arguments_one_line_exit_2(argv: list[str], fragment: str, capsys) -> None:
    code, _, err = _run_main(argv, capsys)
    assert code == 2
    assert err.count("\n") == 1 and fragment in err
    assert "Traceback" not in err


def test_package_error_one_line_and_debug_traceback(tmp_path, capsys) -> None:
    # A duration shorter than one control period passes argparse but not the
    # configuration check: a ConfigError, reported in one line.
    argv = ["demo", "--out", str(tmp_path / "o"), "--duration", "0.0001"]
    code, _, err = _run_main(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and "simulation.duration" in err
    code, _, err = _run_main(["--debug", *argv], capsys)
    assert code == 2 and "Traceback" in err and "simulation.duration" in err.splitlines()[-1]


def test_entry_point_bad_argument_subprocess() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", "demo", "--rate", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--rate" in proc.stderr


def test_version(capsys) -> None:
    code, out, _ = _run_main(["--version"], capsys)
    assert code == 0 and out.startswith("stsmc-pin ")
