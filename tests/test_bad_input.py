"""Bad input end to end: one line on stderr, exit status 2, no traceback, nothing lost.

The table below drives ``stsmc-pin`` with one bad input per row (a URDF, a
robot name, a configuration key, the command line, a run file) and checks the
one-line message names the thing and what is accepted. The API-level errors
behind these rows are tested next to their modules (test_robot.py: each bad
URDF, test_config.py: each bad key, test_replay.py: bad run files); this file
adds the end-to-end view, an XXE payload that must not leak, atomic outputs
and Ctrl-C during a run.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from process_helpers import signal_while_simulating

from stsmc_pin import result as result_module
from stsmc_pin.cli import EXIT_INTERRUPTED, main
from stsmc_pin.config import Experiment
from stsmc_pin.errors import ConfigError, ResultFileError
from stsmc_pin.outputs import MARKER
from stsmc_pin.result import Result, atomic_write

_INERTIAL = (
    '<inertial><origin xyz="0 0 0.5"/><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
)
_LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def _urdf(
    link_extra: str = "", parent: str = "base", kind: str = "revolute", header: str = ""
) -> str:
    """A one-joint arm; the arguments break one thing at a time."""
    limit = _LIMIT if kind in ("revolute", "prismatic") else ""
    return (
        f'<?xml version="1.0"?>\n{header}<robot name="arm"><link name="base"/>'
        f'<link name="l1">{_INERTIAL}{link_extra}</link>'
        f'<joint name="j1" type="{kind}"><parent link="{parent}"/><child link="l1"/>'
        f'<origin xyz="0 0 1"/><axis xyz="0 1 0"/>{limit}</joint></robot>'
    )


#: URDF cases: name -> (URDF text or None for no file, fragment of the message).
URDF_CASES: dict[str, tuple[str | None, str]] = {
    "missing_urdf": (None, "no such file"),
    "non_xml_urdf": ("solid box\n  facet normal 0 0 1\n", "not well-formed XML"),
    "malformed_urdf": (_urdf()[:-25], "not well-formed XML"),
    "nonexistent_parent": (_urdf(parent="ghost"), "parent link 'ghost', which does not exist"),
    "floating_base": (
        _urdf(kind="floating"),
        "type 'floating'; supported: revolute, continuous, prismatic, fixed",
    ),
    "unsupported_joint": (_urdf(kind="planar"), "type 'planar'; supported: "),
    "negative_urdf_damping": (
        _urdf().replace("</joint>", '<dynamics damping="-1"/></joint>'),
        "joint 'j1' <dynamics damping> is '-1', expected a finite number >= 0",
    ),
}

#: Configuration cases: name -> (TOML text, fragment). ``URDF`` is replaced by a good URDF's path.
CONFIG_CASES: dict[str, tuple[str, str]] = {
    "unknown_robot": ('[robot]\nexample = "ur55"\n', "unknown example robot 'ur55'; known: "),
    "unknown_key": (
        "[simulation]\nspeed = 2.0\n",
        "simulation.speed: unknown key; valid keys here: ",
    ),
    "unknown_table": ("[solver]\nkind = 'rk4'\n", "solver: unknown table; valid tables: robot"),
    "wrong_type": (
        '[simulation]\nrate = "fast"\n',
        "simulation.rate: expected a number, got the string",
    ),
    "wrong_type_bool": ("[controller]\ndelay_compensation = 1\n", "expected true or false"),
    "wrong_length": (
        "[simulation]\ninitial_q = [0.0, 0.0, 0.0]\n",
        "expected a number or 2 numbers, got 3",
    ),
    "nan_in_vector": (
        "[controller]\nbeta = [17.0, nan]\n",
        "controller.beta[1]: expected a finite number",
    ),
    "inf": ("[simulation]\nduration = inf\n", "simulation.duration: expected a finite number"),
    "negative_rate": ("[simulation]\nrate = -5.0\n", "simulation.rate: expected a number > 0"),
    "zero_duration": ("[simulation]\nduration = 0\n", "simulation.duration: expected a number > 0"),
    "tiny_plant_tolerance": (
        "[simulation]\nplant_tolerance = 1e-20\n",
        "simulation.plant_tolerance: expected a number >= 1e-14, got 1e-20",
    ),
    "missing_package_dir": (
        '[robot]\nurdf = "URDF"\npackage_dirs = ["nothere"]\n',
        "robot.package_dirs[0]: no such folder ",
    ),
    "too_many_samples": ("[simulation]\nrate = 1e16\n", "at most 1e+07 control samples"),
    "negative_damping": ("[plant]\ndamping = -1.0\n", "plant.damping: expected a number >= 0"),
    "friction_wrong_length": (
        "[plant]\nfriction = [1.0, 2.0, 3.0]\n",
        "plant.friction: expected a number or 2 numbers, got 3",
    ),
    "nan_armature": ("[plant]\narmature = nan\n", "plant.armature: expected a finite number"),
    "negative_friction_scale": (
        "[plant]\nfriction = { scale = -2.0 }\n",
        "plant.friction.scale: expected a number >= 0",
    ),
    "zero_friction_velocity": (
        "[plant]\nfriction_velocity = 0\n",
        "plant.friction_velocity: expected a number > 0",
    ),
    "model_friction_not_bool": (
        '[controller]\nmodel_friction = "yes"\n',
        "controller.model_friction: expected true or false",
    ),
    "outside_joint_limits": (
        '[robot]\nurdf = "URDF"\n[reference]\nkind = "quintic"\nq1 = 2.0\n',
        "reference: joint 'j1' would be at ",
    ),
}


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of ``stsmc-pin argv`` run in-process."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse exits on bad arguments
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_one_line_error(code: int, err: str, fragment: str) -> str:
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("stsmc-pin") and "error: " in lines[0]
    assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def good_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "good.urdf"
    path.write_text(_urdf(), encoding="utf-8")
    return path


@pytest.mark.parametrize("case", sorted(URDF_CASES))
def test_bad_urdf_from_the_command_line(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, fragment = URDF_CASES[case]
    urdf = tmp_path / f"{case}.urdf"
    if text is not None:
        urdf.write_text(text, encoding="utf-8")
    config = tmp_path / "c.toml"
    config.write_text(f'[robot]\nurdf = "{urdf.name}"\n')
    out = tmp_path / "out"
    code, stdout, err = _cli(["run", str(config), "--out", str(out)], capsys)
    line = _assert_one_line_error(code, err, fragment)
    assert "robot.urdf: " in line and str(urdf) in line  # names the key and the file
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_bad_config_from_the_command_line(
    case: str, tmp_path: Path, good_urdf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, fragment = CONFIG_CASES[case]
    config = tmp_path / "c.toml"
    config.write_text(text.replace("URDF", str(good_urdf)))
    out = tmp_path / "out"
    code, _, err = _cli(["run", str(config), "--out", str(out)], capsys)
    line = _assert_one_line_error(code, err, fragment)
    assert not out.exists()
    if case == "unknown_robot":
        assert "ur5" in line.split("known: ")[1].split(", ")
    if case == "outside_joint_limits":
        # Refused, not warned about: the message says where and which limits.
        assert "outside its limits [-1, 1]" in line and "at t = " in line


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["robustnes"], "invalid choice: 'robustnes'"),
        (["run", "--bogus", "c.toml"], "unrecognized arguments: --bogus"),
        (["robustness", "--quick", "--frob"], "unrecognized arguments: --frob"),
        (["replay", "run.npz", "--html", "a.html", "--live"], "not allowed with argument"),
    ],
)
def test_bad_command_line(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _cli(argv, capsys)
    _assert_one_line_error(code, err, fragment)


def test_output_folder_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "c.toml"
    config.write_text("")
    (tmp_path / "taken").write_text("mine")
    code, _, err = _cli(["run", str(config), "--out", str(tmp_path / "taken")], capsys)
    _assert_one_line_error(
        code, err, "'" + str(tmp_path / "taken") + "' is a file, expected a folder"
    )
    assert (tmp_path / "taken").read_text() == "mine"


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short paper-case run saved as run.npz."""
    path = tmp_path_factory.mktemp("run") / "run.npz"
    Experiment.from_dict({"simulation": {"duration": 0.05}}).run(progress=False).save(path)
    return path


#: Damaged run files: name -> fragment of the message.
RUN_FILE_DAMAGES = {
    "missing": "no such file",
    "truncated": "not a complete .npz archive (truncated, or another format)",
    "random_bytes": "not a complete .npz archive",
    "not_a_result": "not a stsmc_pin result",
    "inconsistent": "inconsistent",
}


def _damaged_run(damage: str, saved_run: Path, bad: Path) -> Path:
    """``bad``, written as a damaged copy of ``saved_run``."""
    if damage == "truncated":
        bad.write_bytes(saved_run.read_bytes()[: saved_run.stat().st_size // 2])
    elif damage == "random_bytes":
        bad.write_bytes(np.random.default_rng(0).bytes(4096))
    elif damage == "not_a_result":
        np.savez(bad, x=np.zeros(3))
    elif damage == "inconsistent":  # every array there, one of the wrong shape
        with np.load(saved_run) as data:
            arrays = {k: data[k] for k in data.files}
        arrays["tau"] = arrays["tau"][:-1]
        np.savez(bad, **arrays)
    return bad


@pytest.mark.parametrize("damage", sorted(RUN_FILE_DAMAGES))
def test_bad_run_file_given_to_replay(
    damage: str, saved_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _damaged_run(damage, saved_run, tmp_path / "run.npz")
    page = tmp_path / "page.html"
    code, _, err = _cli(["replay", str(bad), "--html", str(page)], capsys)
    line = _assert_one_line_error(code, err, RUN_FILE_DAMAGES[damage])
    assert f"result file {bad}" in line and "pickle" not in line
    assert not page.exists()


@pytest.mark.parametrize("damage", sorted(RUN_FILE_DAMAGES))
def test_bad_run_file_api_error(damage: str, saved_run: Path, tmp_path: Path) -> None:
    bad = _damaged_run(damage, saved_run, tmp_path / "run.npz")
    with pytest.raises(ResultFileError, match=re.escape(RUN_FILE_DAMAGES[damage])):
        Result.load(bad)


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_bad_config_api_error_is_a_config_error(case: str, tmp_path: Path, good_urdf: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text(CONFIG_CASES[case][0].replace("URDF", str(good_urdf)))
    with pytest.raises(ConfigError):
        Experiment.from_toml(config)


def test_page_onto_a_folder_and_debug_traceback(
    saved_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "page.html"
    folder.mkdir()
    argv = ["replay", str(saved_run), "--html", str(folder)]
    code, _, err = _cli(argv, capsys)
    _assert_one_line_error(code, err, f"{folder}: is a folder, expected a file to write")
    code, _, err = _cli(["--debug", *argv], capsys)
    assert code == 2 and "Traceback" in err and "is a folder" in err.splitlines()[-1]
    assert list(tmp_path.iterdir()) == [folder] and not any(folder.iterdir())


def _stsmc(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("case", ["missing_urdf", "unknown_subcommand", "truncated_run"])
def test_real_exit_status_and_no_traceback(case: str, tmp_path: Path, saved_run: Path) -> None:
    if case == "missing_urdf":
        (tmp_path / "c.toml").write_text('[robot]\nurdf = "nothere.urdf"\n')
        args, fragment = ["run", "c.toml"], "nothere.urdf: no such file"
    elif case == "unknown_subcommand":
        args, fragment = ["simulate"], "invalid choice: 'simulate'"
    else:
        (tmp_path / "run.npz").write_bytes(saved_run.read_bytes()[:1000])
        args, fragment = ["replay", "run.npz", "--html", "p.html"], "truncated"
    proc = _stsmc(*args, cwd=tmp_path)
    _assert_one_line_error(proc.returncode, proc.stderr, fragment)
    assert proc.stdout == ""


# --------------------------------------------------------------------- XXE

_SECRET = "xxe-canary-7f3a9c"


def _all_text(paths: list[Path]) -> bytes:
    return b"".join(p.read_bytes() for p in paths if p.is_file())


def test_xxe_urdf_does_not_leak_the_file_it_names(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text(_SECRET, encoding="utf-8")
    # The entity is used where its text would land in the model (a link name)
    # and thus in the logs, run.npz and the replay page if it were expanded.
    header = f'<!DOCTYPE robot [<!ENTITY secret SYSTEM "{secret.as_uri()}">]>\n'
    urdf = tmp_path / "xxe.urdf"
    urdf.write_text(
        _urdf(header=header)
        .replace('name="l1"', 'name="&secret;"')
        .replace('link="l1"', 'link="&secret;"')
    )
    (tmp_path / "c.toml").write_text('[robot]\nurdf = "xxe.urdf"\n[simulation]\nduration = 0.05\n')
    out = tmp_path / "out"
    for debug in ([], ["--debug"]):
        proc = _stsmc(*debug, "run", "c.toml", "--out", str(out), cwd=tmp_path)
        assert proc.returncode == 2
        assert _SECRET not in proc.stdout and _SECRET not in proc.stderr
        assert "DOCTYPE/ENTITY" in proc.stderr
    written = list(out.rglob("*")) if out.exists() else []
    assert _SECRET.encode() not in _all_text(written)
    # Nor in anything else the runs left in the folder.
    others = [p for p in tmp_path.rglob("*") if p != secret]
    assert _SECRET.encode() not in _all_text(others)


def test_replay_of_a_run_whose_urdf_became_an_xxe_payload(tmp_path: Path) -> None:
    # run.npz records the URDF path; the replay reloads it, and must refuse it.
    secret = tmp_path / "secret.txt"
    secret.write_text(_SECRET, encoding="utf-8")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(), encoding="utf-8")
    (tmp_path / "c.toml").write_text('[robot]\nurdf = "arm.urdf"\n[simulation]\nduration = 0.05\n')
    assert _stsmc("run", "c.toml", "--out", "out", "--no-figures", cwd=tmp_path).returncode == 0
    header = f'<!DOCTYPE robot [<!ENTITY secret SYSTEM "{secret.as_uri()}">]>\n'
    urdf.write_text(_urdf(header=header).replace('robot name="arm"', 'robot name="&secret;"'))
    proc = _stsmc("replay", "out/run.npz", "--html", "page.html", cwd=tmp_path)
    line = _assert_one_line_error(proc.returncode, proc.stderr, "DOCTYPE/ENTITY")
    assert _SECRET not in line + proc.stdout
    assert not (tmp_path / "page.html").exists()


def test_xxe_in_a_collada_mesh_is_refused_before_anything_reads_it(tmp_path: Path) -> None:
    # A .dae mesh is XML, and the replay page embeds it: same rule as the URDF.
    secret = tmp_path / "secret.txt"
    secret.write_text(_SECRET, encoding="utf-8")
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "arm.dae").write_text(
        '<?xml version="1.0"?>\n'
        f'<!DOCTYPE COLLADA [<!ENTITY secret SYSTEM "{secret.as_uri()}">]>\n'
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">'
        "<asset><title>&secret;</title></asset></COLLADA>\n"
    )
    mesh = '<visual><geometry><mesh filename="meshes/arm.dae"/></geometry></visual>'
    (tmp_path / "arm.urdf").write_text(_urdf(mesh), encoding="utf-8")
    (tmp_path / "c.toml").write_text('[robot]\nurdf = "arm.urdf"\n[simulation]\nduration = 0.05\n')
    proc = _stsmc("run", "c.toml", "--out", "out", cwd=tmp_path)
    line = _assert_one_line_error(proc.returncode, proc.stderr, "mesh 'meshes/arm.dae'")
    assert "DOCTYPE/ENTITY" in line and _SECRET not in line + proc.stdout
    assert not (tmp_path / "out" / "replay.html").exists()


# ----------------------------------------------------------- atomic outputs


def test_every_output_goes_through_atomic_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    written: list[Path] = []
    original = result_module.atomic_write

    def recording(path, mode="wb"):  # type: ignore[no-untyped-def]
        written.append(Path(path).resolve())
        return original(path, mode)

    monkeypatch.setattr(result_module, "atomic_write", recording)
    config = tmp_path / "c.toml"
    config.write_text("[simulation]\nduration = 0.2\n")
    assert main(["run", str(config), "--out", str(tmp_path / "run")]) == 0
    assert main(["compare", str(config), "--out", str(tmp_path / "cmp")]) == 0
    saved = tmp_path / "run" / "run.npz"
    assert main(["replay", str(saved), "--html", str(tmp_path / "page.html")]) == 0
    capsys.readouterr()
    files = {
        p.resolve() for p in tmp_path.rglob("*") if p.is_file() and p != config and p.name != MARKER
    }
    names = {p.name for p in files}
    for expected in ("run.npz", "metrics.json", "config.toml", "replay.html", "torques.png"):
        assert expected in names
    assert {"comparison.md", "comparison.json", "page.html"} <= names
    # Output folders are written aside (.NAME.XXXX.tmp) and swapped in whole.
    staged = re.compile(r"\.(?P<name>.+)\.\w+\.tmp")

    def final(path: Path) -> Path:
        match = staged.fullmatch(path.parent.name)
        return path.parent.parent / match["name"] / path.name if match else path

    assert files == {final(p) for p in written}, sorted(files ^ {final(p) for p in written})
    assert not [p for p in tmp_path.rglob("*.tmp")]


def _leftovers(folder: Path) -> list[str]:
    """Hidden files (temporary ones) in ``folder``, besides the output folder's marker."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != MARKER)


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_failed_write_keeps_the_previous_file_and_no_temporary(tmp_path: Path, error: type) -> None:
    path = tmp_path / "metrics.json"
    path.write_text("previous")
    with pytest.raises(error), atomic_write(path) as handle:
        handle.write(b"half of the new con")
        raise error("stopped mid-write")
    assert path.read_text() == "previous"
    assert _leftovers(tmp_path) == []


def test_interrupted_save_keeps_the_previous_run(
    saved_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "run.npz"
    path.write_bytes(saved_run.read_bytes())
    result = Result.load(path)
    real_savez = np.savez

    def savez_then_ctrl_c(handle, **arrays):  # type: ignore[no-untyped-def]
        real_savez(handle, **arrays)
        handle.truncate(handle.tell() // 2)  # half the archive is on disk...
        raise KeyboardInterrupt  # ...when Ctrl-C arrives

    monkeypatch.setattr(np, "savez", savez_then_ctrl_c)
    result.t = result.t + 1.0  # a different result, so an overwrite would show
    with pytest.raises(KeyboardInterrupt):
        result.save(path)
    monkeypatch.undo()
    np.testing.assert_array_equal(Result.load(path).t, Result.load(saved_run).t)
    assert _leftovers(tmp_path) == []


def test_ctrl_c_during_a_run_saves_the_partial_result(tmp_path: Path) -> None:
    # 600 s of simulated time take 20-40 s of wall time. The signal is sent
    # once the progress bar shows t >= 2 s: the simulation is surely running
    # and past the first second checked below, however slow the machine.
    (tmp_path / "long.toml").write_text("[simulation]\nduration = 600.0\n")
    out = tmp_path / "out"
    args = ["run", "long.toml", "--out", str(out)]
    code, err = signal_while_simulating(args, tmp_path, signal.SIGINT, t_min=2.0)
    assert code == EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "interrupted at t = " in err
    result = Result.load(out / "run.npz")
    assert result.status == "interrupted"
    assert 0.0 < result.t[-1] < 600.0 and result.message.startswith("interrupted at t = ")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["t_end"] == pytest.approx(result.t[-1])
    for name in ("config.toml", "torques.png", "replay.html"):
        assert (out / name).is_file(), name
    assert _leftovers(out) == []
    # The partial log is a valid run: finite, and tracking (the paper's case converges).
    assert np.all(np.isfinite(result.q)) and np.max(np.abs(result.e[result.t > 1.0])) < 1e-2
