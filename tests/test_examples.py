"""The examples never rot: every config loads, every script runs (briefly), the CLI serves them."""

from __future__ import annotations

import base64
import runpy
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import PANDA_FINGERS
from replay_helpers import SCENE_DATA, page_command_bytes

from stsmc_pin.cli import main
from stsmc_pin.config import Experiment, read_toml
from stsmc_pin.errors import ConfigError
from stsmc_pin.reference import DEFAULT_BLEND
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel, list_example_robots

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CONFIGS = sorted(EXAMPLES.glob("*.toml"))
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
#: Simulated time for the scripts here: long enough to start, short enough for CI [s].
SHORT = "0.3"


def test_the_examples_are_there() -> None:
    names = {p.name for p in CONFIGS} | {p.name for p in SCRIPTS}
    assert {"paper_2link.toml", "ur5_sine.toml", "panda_waypoints.toml"} <= names
    assert {"paper_2link.py", "ur5_sine.py", "panda_waypoints.py", "own_urdf.py"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_example_config_loads(path: Path) -> None:
    experiment = Experiment.from_toml(path)
    # The resolved form reloads to itself: what `run` writes back is loadable.
    again = Experiment.from_dict(read_toml(path) | experiment.config)
    assert again.config == experiment.config


def test_the_paper_example_spells_out_the_defaults() -> None:
    # Its comment says an empty file gives the same run: hold it to that.
    assert (
        Experiment.from_toml(EXAMPLES / "paper_2link.toml").config
        == Experiment.from_dict({}).config
    )


def test_the_panda_example_locks_the_fingers_and_has_model_error() -> None:
    experiment = Experiment.from_toml(EXAMPLES / "panda_waypoints.toml")
    assert experiment.robot.nv == 7
    assert not any("finger" in j for j in experiment.robot.joint_names)
    np.testing.assert_allclose(experiment.plant.mass_scale, 1.2)
    assert experiment.config["reference"]["kind"] == "waypoints"


def _run_script(script: Path, args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run an example's ``main`` in this process (no interpreter start-up); its stdout."""
    namespace = runpy.run_path(str(script), run_name="example")
    assert namespace["main"](args) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_example_script_runs(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "completed" in _run_script(script, ["--duration", SHORT], capsys)


def test_own_urdf_script_takes_a_urdf_path(capsys: pytest.CaptureFixture[str]) -> None:
    from stsmc_pin.robot import default_urdf_path

    out = _run_script(
        EXAMPLES / "own_urdf.py", [str(default_urdf_path()), "--duration", SHORT], capsys
    )
    assert "two_link.urdf: 2 joints" in out


def test_an_example_runs_as_a_standalone_script() -> None:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "paper_2link.py"), "--duration", SHORT],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "completed" in done.stdout


def test_the_so101_example_runs_its_3_s_and_its_page_embeds_each_stl_mesh_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # example-robot-data's loader calls the SO-101 floating; it is a table-top arm.
    assert "so101" in list_example_robots()
    out = tmp_path / "so101"
    assert main(["run", str(EXAMPLES / "so101_sine.toml"), "--out", str(out), "--no-figures"]) == 0
    assert "completed" in capsys.readouterr().err
    result = Result.load(out / "run.npz")
    assert result.status == "completed" and result.t[-1] == pytest.approx(3.0)
    assert result.nv == 6 and np.abs(result.tau).max() <= 10.0  # the URDF's limit
    meshes = {p.resolve() for p in result_meshes(out / "run.npz")}
    assert len(meshes) >= 10 and all(p.suffix == ".stl" for p in meshes)
    page = out / "replay.html"
    (payload,) = SCENE_DATA.findall(page.read_text(encoding="utf-8"))
    data = zlib.decompress(base64.b64decode(payload))
    commands = page_command_bytes(page)
    for mesh in meshes:
        raw = mesh.read_bytes()  # binary STL, embedded as its bytes (no text encoding)
        assert data.count(raw) == 1, mesh.name
        assert any(raw in c for c in commands), mesh.name


def result_meshes(run: Path) -> list[Path]:
    """The visual mesh files of the robot a saved run was made with."""
    visual = RobotModel.from_source(Result.load(run).robot).visual_model()
    return [Path(g.meshPath) for g in visual.geometryObjects if g.meshPath]


# --------------------------------------------------------------------- CLI


def _short_config(tmp_path: Path, source: str, duration: float = 0.2) -> Path:
    """A copy of an example config with a short duration (robot paths stay valid)."""
    text = (EXAMPLES / source).read_text()
    text = text.replace("duration = 5.0", f"duration = {duration}")
    path = tmp_path / source
    path.write_text(text)
    return path


def test_cli_run_writes_the_outputs_and_a_config_that_repeats_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _short_config(tmp_path, "paper_2link.toml")
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--no-replay"]) == 0
    for name in ("run.npz", "metrics.json", "config.toml", "positions.png"):
        assert (out / name).is_file(), name
    assert "completed" in capsys.readouterr().err
    first = Result.load(out / "run.npz")
    out2 = tmp_path / "again"
    assert (
        main(["run", str(out / "config.toml"), "--out", str(out2), "--no-replay", "--no-figures"])
        == 0
    )
    second = Result.load(out2 / "run.npz")
    np.testing.assert_array_equal(first.q, second.q)
    np.testing.assert_array_equal(first.tau, second.tau)


def test_cli_run_shorter_than_the_steady_window_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _short_config(tmp_path, "paper_2link.toml", duration=0.3)
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--no-replay", "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "no RMS error: the run ends at 0.3 s, before the steady-state window starts (1 s)" in err
    assert "no samples after" not in err
    longer = _short_config(tmp_path, "paper_2link.toml", duration=1.2)
    assert main(["run", str(longer), "--out", str(out), "--no-replay", "--no-figures"]) == 0
    assert "worst RMS error after 1 s " in capsys.readouterr().err


def test_cli_compare_tabulates_each_controller(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _short_config(tmp_path, "paper_2link.toml", duration=0.1)
    out = tmp_path / "cmp"
    code = main(
        ["compare", str(config), "--controllers", "bf-sta,bf-sta:explicit,ct-pd", "--out", str(out)]
    )
    assert code == 0
    printed = capsys.readouterr().out
    rows = [line for line in printed.splitlines() if line.startswith("| ")][1:]
    assert [r.split("|")[1].strip() for r in rows] == [
        "bf-sta implicit",
        "bf-sta explicit",
        "ct-pd",
    ]
    assert (out / "comparison.md").read_text().endswith(printed)
    assert read_toml(out / "config-ct-pd.toml")["controller"]["kind"] == "ct-pd"
    header = printed.splitlines()[0]
    assert "q1 within 0.12 s" in header and "q2 within 0.21 s" in header  # the paper's case


def test_cli_compare_on_the_ur5_ranks_without_the_papers_claims(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _short_config(tmp_path, "ur5_sine.toml", duration=1.2)
    out = tmp_path / "cmp"
    assert main(["compare", str(config), "--controllers", "bf-sta,ct-pd", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    header = [c.strip() for c in printed.splitlines()[0].strip("|").split("|")]
    assert not any("within" in c for c in header), header
    for column in ("RMS e", "max abs(e)", "chattering"):
        assert any(c.startswith(column) and "worst joint" in c for c in header), column
    rows = [line for line in printed.splitlines() if line.startswith("| ")][1:]
    assert len(rows) == 2
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == len(header)
        assert "," not in "".join(cells[2:])  # one value per cell, not one per joint


def test_cli_robots_lists_arms_and_says_what_to_lock(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line}
    assert lines["ur5"].split()[1] == "6"
    assert lines["panda"].split()[1] == "7"
    assert "panda_finger_joint1" in lines["panda"] and "panda_finger_joint2" in lines["panda"]
    assert lines["kinova"].split()[1] == "6"  # three continuous joints: loads


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        ("[simulation]\nrate = 0\n", "simulation.rate"),
        ("[simulation]\nduration = -1.0\n", "simulation.duration"),
        ("[reference]\nkind = 'sine'\nwobble = 1\n", "reference.wobble"),
        ("[robot]\nexample = 'ur5'\n[reference]\namplitude = [1, 2]\n", "reference.amplitude"),
        ("[simulation]\nrate = nan\n", "simulation.rate"),
        ("[simulation\n", "invalid TOML"),
    ],
)
@pytest.mark.parametrize("command", ["run", "compare"])
def test_cli_bad_config_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, toml: str, key: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    assert main([command, str(path), "--out", str(tmp_path / "o")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"stsmc-pin {command}: error: "), captured.err
    assert key in lines[0]
    assert not (tmp_path / "o").exists()  # nothing written for a refused config


def test_cli_run_of_a_diverging_config_exits_1_and_keeps_the_outputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The explicit STA at 1 kHz with the paper's gains is unstable (spec section 5).
    path = tmp_path / "explicit.toml"
    path.write_text(
        '[controller]\ndiscretization = "explicit"\n[simulation]\nduration = 2.5\nv_max = 50.0\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-replay", "--no-figures"]) == 1
    assert "diverged at t = " in capsys.readouterr().err
    assert Result.load(out / "run.npz").status == "diverged"
    assert (out / "config.toml").is_file() and (out / "metrics.json").is_file()


#: What a user starts from: every example configuration, and files naming only a
#: robot. The paper's case keeps its own start (q(0) = [0, 0] while q_ref(0) = [0, 1]),
#: tested apart below.
START_CASES: dict[str, tuple[dict, Path | None]] = {
    **{
        p.name: (read_toml(p), EXAMPLES)
        for p in CONFIGS
        if read_toml(p).get("reference", {}).get("kind") != "paper"
    },
    "ur5, defaults": ({"robot": {"example": "ur5"}}, None),
    "panda, defaults": (
        {"robot": {"example": "panda", "locked_joints": list(PANDA_FINGERS)}},
        None,
    ),
}


@pytest.mark.parametrize("name", sorted(START_CASES))
def test_no_example_or_default_config_starts_above_the_effort_limits(name: str) -> None:
    """The first second without a torque limit stays within the URDF's effort limits."""
    data, base = START_CASES[name]
    data = {table: dict(entries) for table, entries in data.items()}
    data.setdefault("simulation", {}).update(duration=1.0, torque_limit="none")
    experiment = Experiment.from_dict(data, base)
    result = experiment.run(progress=False)
    assert result.status == "completed"
    peak = np.abs(result.tau).max(axis=0)
    limit = experiment.robot.effort_limit
    assert np.all(peak <= limit), f"peak |tau| {peak.round(1)} above the effort limits {limit}"
    # A blended (joint-space) reference starts where the arm is, at rest; the
    # task-space kinds are solved from initial_q and not blended by default.
    if experiment.config["reference"]["blend"] > 0.0:
        np.testing.assert_allclose(result.q_ref[0], result.q[0], atol=1e-12)
        np.testing.assert_allclose(result.v_ref[0], result.v[0], atol=1e-12)


def test_the_paper_case_keeps_its_own_start() -> None:
    assert {p.name for p in CONFIGS} - set(START_CASES) == {"paper_2link.toml"}
    experiment = Experiment.from_dict({})
    assert experiment.config["reference"]["blend"] == 0.0
    q_ref, v_ref, _ = experiment.reference.sample(0.0)
    np.testing.assert_allclose(q_ref, [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(v_ref, [np.pi, 0.0], atol=1e-12)


def test_the_default_sine_is_blended_in_and_blend_zero_turns_it_off() -> None:
    base = {"robot": {"example": "ur5"}, "simulation": {"duration": 1.0}}
    blended = Experiment.from_dict(base)
    assert blended.config["reference"]["blend"] == DEFAULT_BLEND
    q_ref, v_ref, _ = blended.reference.sample(0.0)
    np.testing.assert_allclose(v_ref, 0.0, atol=1e-12)
    off = Experiment.from_dict({**base, "reference": {"blend": 0.0}})
    v_jump = off.reference.sample(0.0)[1]
    np.testing.assert_allclose(v_jump, 2 * np.pi * 0.5 * 0.3)  # the sine's own start
    # The resolved configuration keeps the blend and reloads to itself.
    assert Experiment.from_dict(off.config).config == off.config
    with pytest.raises(ConfigError, match=r"reference\.blend: expected a number >= 0"):
        Experiment.from_dict({**base, "reference": {"blend": -0.5}})
