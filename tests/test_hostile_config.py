"""Hostile configurations and names (issue 17, cases 7 and 8): one escaped line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from stsmc_pin.cli import main
from stsmc_pin.config import MAX_NESTING, MAX_SUBSTEPS
from stsmc_pin.errors import one_line

_FAKE = "stsmc-pin run: completed; worst RMS error after 1 s 1.00e-09 rad (j1)"


def _run(config: Path, capsys: pytest.CaptureFixture[str]) -> str:
    out = config.parent / "out"
    assert main(["run", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err  # one line: nothing can pose as another one
    assert not out.exists()
    return err


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        # A newline and an ANSI escape in a key name (TOML quoted keys may hold both).
        (f'[simulation]\n"x\\n{_FAKE}\\u001b[2J" = 1\n', "simulation.x\\n" + _FAKE + "\\x1b[2J"),
        # ... in a value.
        (f'[reference]\nkind = "sine\\n{_FAKE}"\n', "'sine\\n" + _FAKE),
        # ... in a table name.
        (f'["a\\n{_FAKE}"]\n', "a\\n" + _FAKE),
    ],
)
def test_newlines_and_escapes_in_names_are_shown_escaped(
    text: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(text, encoding="utf-8")
    err = _run(config, capsys)
    assert fragment in err and "\x1b" not in err


def test_a_newline_in_a_joint_name_is_shown_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # &#10; is a newline that survives XML attribute normalisation.
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="a"><link name="base"/><link name="l1">'
        '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" '
        'izz="0.1"/></inertial></link>'
        f'<joint name="j&#10;{_FAKE}" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    config = tmp_path / "c.toml"
    config.write_text('[robot]\nurdf = "arm.urdf"\nlocked_joints = ["nope"]\n')
    err = _run(config, capsys)
    assert err.startswith("stsmc-pin run: error: robot.locked_joints: ") and _FAKE in err


def test_one_line_escapes_control_characters() -> None:
    assert one_line("a\nb\r\tc\x1b[31m\x7f\u2028d\\") == "a\\nb\\r\\tc\\x1b[31m\\x7f\\u2028d\\"


@pytest.mark.parametrize("depth", [MAX_NESTING + 2, 5000])
def test_deeply_nested_toml_is_one_line(
    depth: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.toml"
    config.write_text("[simulation]\nrate = " + "[" * depth + "]" * depth + "\n")
    err = _run(config, capsys)
    assert f"nested more than {MAX_NESTING} tables or lists deep" in err


@pytest.mark.parametrize(
    ("substeps", "fragment"),
    [
        ("9223372036854775807", f"simulation.substeps: expected at most {MAX_SUBSTEPS}"),
        ("1e23", "simulation.substeps: expected an integer"),
        ("1000000", f"simulation.substeps: expected at most {MAX_SUBSTEPS}"),
        ("5000\nduration = 300.0", "duration x rate x substeps must be at most"),
    ],
)
def test_substeps_are_capped(
    substeps: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(f"[simulation]\nsubsteps = {substeps}\n")
    assert fragment in _run(config, capsys)
