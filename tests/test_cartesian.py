"""Task-space references: the IK's joint reference puts the frame on the path, and the loop tracks it.

The desired paths are written afresh here (the circle in closed form, the
waypoints through SciPy's clamped spline) and the frame's pose is computed
with Pinocchio directly, never with the package's own task-space helpers.
Tolerance of "reproduces the path": 1e-6 m and 1e-6 rad, the IK's default
``tolerance``, anywhere in time (on the control grid and between samples).
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from replay_helpers import page_commands, synthetic_run
from scipy.interpolate import CubicSpline

from stsmc_pin import make_reference
from stsmc_pin.cartesian import TaskSpaceReference
from stsmc_pin.cli import main
from stsmc_pin.config import Experiment, read_toml
from stsmc_pin.errors import ConfigError, MissingDependencyError, ParameterError
from stsmc_pin.figures import write_figures
from stsmc_pin.metrics import comparison_table, compute_metrics
from stsmc_pin.replay import export_html
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Position [m] and orientation [rad] tolerance of the joint reference's forward kinematics.
PATH_TOL = 1e-6
UR5_Q0 = np.array([0.0, -1.2, 1.2, -1.57, -1.57, 0.0])


def fk(robot: RobotModel, frame: str, q: np.ndarray) -> pin.SE3:
    """The frame's placement at ``q``, by Pinocchio directly."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].copy()


def circle_points(
    center: np.ndarray, radius: float, normal: np.ndarray, f: float, p0: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """The circle from its point nearest to p0, counter-clockwise about the normal."""
    n = normal / np.linalg.norm(normal)
    d = p0 - center
    d -= (d @ n) * n
    u = d / np.linalg.norm(d)
    w = np.cross(n, u)
    angle = 2 * math.pi * f * t
    return center + radius * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * w)


def check_on_path(
    robot: RobotModel,
    frame: str,
    reference: TaskSpaceReference,
    t: np.ndarray,
    p_des: np.ndarray,
    r_des: np.ndarray,
) -> None:
    q_ref = reference.sample_many(t)[0]
    for k in range(len(t)):
        placement = fk(robot, frame, q_ref[k])
        dp = np.linalg.norm(placement.translation - p_des[k])
        dr = np.linalg.norm(pin.log3(r_des[k].T @ placement.rotation))
        assert dp < PATH_TOL and dr < PATH_TOL, (t[k], dp, dr)


# --------------------------------------------------------------- circle
PANDA_FRAME = "panda_hand_tcp"


@pytest.fixture(scope="module")
def panda_circle(panda: RobotModel) -> tuple[TaskSpaceReference, dict[str, np.ndarray]]:
    p0 = fk(panda, PANDA_FRAME, panda.home()).translation
    spec = {
        "center": p0 + [0.0, 0.0, -0.05],
        "radius": 0.05,
        "normal": np.array([1.0, 0.0, 0.0]),
        "frequency": 0.5,
    }
    reference = make_reference(
        "circle", panda, frame=PANDA_FRAME, duration=2.0, q0=panda.home(), **spec
    )
    assert isinstance(reference, TaskSpaceReference)
    return reference, spec


def test_circle_joint_reference_puts_the_frame_on_the_circle(
    panda: RobotModel, panda_circle: tuple[TaskSpaceReference, dict[str, np.ndarray]]
) -> None:
    reference, spec = panda_circle
    start = fk(panda, PANDA_FRAME, panda.home())
    rng = np.random.default_rng(3)
    # Every 10th control sample, and random times between samples.
    t = np.concatenate([np.arange(0, 2001, 10) * 1e-3, rng.uniform(0.0, 2.0, 150)])
    p_des = circle_points(
        spec["center"], spec["radius"], spec["normal"], spec["frequency"], start.translation, t
    )
    check_on_path(panda, PANDA_FRAME, reference, t, p_des, np.repeat([start.rotation], len(t), 0))
    # It starts where the arm is (the circle passes through the initial position).
    np.testing.assert_allclose(reference.sample(0.0)[0], panda.home(), atol=1e-9)


def test_circle_velocity_is_the_circle_speed_and_accelerations_are_finite(
    panda: RobotModel, panda_circle: tuple[TaskSpaceReference, dict[str, np.ndarray]]
) -> None:
    reference, spec = panda_circle
    t = np.linspace(0.05, 1.95, 40) + 0.37e-3  # off the control grid
    q_ref, v_ref, a_ref = reference.sample_many(t)
    assert np.all(np.isfinite(a_ref)) and np.all(np.isfinite(v_ref))
    model = panda.model
    data = model.createData()
    fid = model.getFrameId(PANDA_FRAME)
    speed = 2 * math.pi * spec["frequency"] * spec["radius"]
    for k in range(len(t)):
        jac = pin.computeFrameJacobian(model, data, q_ref[k], fid, pin.LOCAL_WORLD_ALIGNED)
        twist = jac @ v_ref[k]
        # The frame moves at the circle's speed, tangent to it, without turning.
        assert abs(np.linalg.norm(twist[:3]) - speed) < 1e-6
        assert abs(twist[:3] @ spec["normal"]) < 1e-6
        assert np.linalg.norm(twist[3:]) < 1e-6
    # v_ref and a_ref are the derivatives of q_ref: compare with central differences.
    h = 1e-5
    q_p, v_p, _ = reference.sample_many(t + h)
    q_m, v_m, _ = reference.sample_many(t - h)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), v_ref, atol=1e-6)
    np.testing.assert_allclose((v_p - v_m) / (2 * h), a_ref, atol=1e-4)


def test_describe_records_the_path_and_remakes_the_same_reference(
    panda: RobotModel, panda_circle: tuple[TaskSpaceReference, dict[str, np.ndarray]]
) -> None:
    reference, _ = panda_circle
    record = reference.describe()
    assert record["kind"] == "circle" and record["frame"] == PANDA_FRAME
    again = make_reference(record.pop("kind"), panda, **record)
    np.testing.assert_array_equal(again.sample_many(reference.t)[0], reference.q)


# ------------------------------------------------------------ waypoints
def ur5_waypoints(ur5: RobotModel) -> dict[str, object]:
    p0 = fk(ur5, "tool0", UR5_Q0).translation
    rpy0 = pin.rpy.matrixToRpy(fk(ur5, "tool0", UR5_Q0).rotation)
    return {
        "times": [0.5, 1.5, 2.5],
        "positions": [p0, p0 + [0.0, 0.12, 0.08], p0 + [-0.08, 0.05, -0.05]],
        "rpy": [rpy0, rpy0 + [0.0, 0.2, 0.0], rpy0 + [-0.15, 0.0, 0.2]],
    }


def test_waypoints_joint_reference_follows_the_clamped_spline_and_rests(
    ur5: RobotModel,
) -> None:
    spec = ur5_waypoints(ur5)
    reference = make_reference("cartesian", ur5, frame="tool0", q0=UR5_Q0, **spec)
    times = np.array(spec["times"])
    positions = np.array(spec["positions"])
    spline = CubicSpline(times, positions, axis=0, bc_type="clamped")
    t = np.concatenate([np.arange(0, 3001, 10) * 1e-3, np.linspace(0.51, 2.49, 77)])
    model_p = spline(np.clip(t, times[0], times[-1]))
    q_ref, v_ref, a_ref = reference.sample_many(t)
    assert np.all(np.isfinite(a_ref))
    for k in range(len(t)):
        assert np.linalg.norm(fk(ur5, "tool0", q_ref[k]).translation - model_p[k]) < PATH_TOL
    # The waypoints' orientations, at their times.
    rot = np.array([pin.rpy.rpyToMatrix(*row) for row in spec["rpy"]])
    check_on_path(ur5, "tool0", reference, times, positions, rot)
    # At rest at the first and last waypoint, and held (at rest) before and after.
    for when in (0.5, 2.5):
        assert np.abs(reference.sample(when)[1]).max() < 1e-9
    for when in (0.0, 0.25, 0.4995, 2.5005, 2.8, 10.0):
        q, v, a = reference.sample(when)
        np.testing.assert_array_equal(q, reference.q[0 if when < 1 else -1])
        assert not v.any() and not a.any(), when


def test_quaternions_and_rpy_give_the_same_path(ur5: RobotModel) -> None:
    spec = ur5_waypoints(ur5)
    quats = []
    for row in spec["rpy"]:  # type: ignore[attr-defined]
        q = pin.Quaternion(pin.rpy.rpyToMatrix(*row))
        quats.append([q.x, q.y, q.z, q.w])
    by_quaternion = make_reference(
        "cartesian",
        ur5,
        frame="tool0",
        q0=UR5_Q0,
        times=spec["times"],
        positions=spec["positions"],
        orientations=quats,
    )
    by_rpy = make_reference("cartesian", ur5, frame="tool0", q0=UR5_Q0, **spec)
    t = np.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(by_quaternion.sample_many(t)[0], by_rpy.sample_many(t)[0], atol=1e-8)


# ------------------------------------------------------------- refusals
def test_unknown_frame_is_one_line_listing_the_frames(ur5: RobotModel) -> None:
    with pytest.raises(ParameterError) as info:
        make_reference("circle", ur5, frame="tool9", center=[0.5, 0.1, 0.4], radius=0.05)
    text = str(info.value)
    assert "\n" not in text and text.startswith("frame: 'tool9'")
    for name in ("tool0", "wrist_3_link", "base_link"):
        assert name in text


@pytest.mark.parametrize(
    ("offset", "radius", "frequency", "why"),
    [
        # Centred 1.5 m above the tool: the circle's nearest point is beyond reach at t = 0.
        (
            [0.0, 0.0, 1.5],
            0.05,
            0.5,
            "t = 0 s: frame 'tool0' to position [0.640836, 0.159216, 1.9029] m",
        ),
        # Through the tool, at 2.5 m/s of tool speed: faster than the joints may go.
        ([-0.1, 0.0, 0.0], 0.1, 4.0, "above its velocity limit"),
    ],
)
def test_unreachable_circle_is_refused_naming_time_and_pose(
    ur5: RobotModel, offset: list[float], radius: float, frequency: float, why: str
) -> None:
    p0 = fk(ur5, "tool0", UR5_Q0).translation
    with pytest.raises(ParameterError) as info:
        make_reference(
            "circle",
            ur5,
            frame="tool0",
            center=p0 + offset,
            radius=radius,
            frequency=frequency,
            duration=2.0,
            q0=UR5_Q0,
        )
    text = str(info.value)
    assert "\n" not in text and text.startswith("unreachable pose at t = ")
    assert "frame 'tool0'" in text and "position [" in text and "rpy [" in text
    assert why in text


def test_a_waypoint_outside_the_workspace_is_refused_with_its_time(ur5: RobotModel) -> None:
    p0 = fk(ur5, "tool0", UR5_Q0).translation
    far = p0 + [0.0, 0.0, 0.8]  # 1.3 m from the shoulder: the UR5 reaches about 0.85 m
    with pytest.raises(ParameterError) as info:
        make_reference(
            "cartesian", ur5, frame="tool0", q0=UR5_Q0, times=[0.0, 3.0], positions=[p0, far]
        )
    text = str(info.value)
    assert "\n" not in text
    match = re.match(r"unreachable pose at t = ([0-9.]+) s: frame 'tool0' to position \[", text)
    assert match and 0.5 < float(match.group(1)) < 3.0, text


def test_task_kinds_need_the_robot_not_nv() -> None:
    with pytest.raises(ParameterError, match="needs the robot"):
        make_reference("circle", 6, frame="tool0", center=[0, 0, 0], radius=0.1)


def test_bad_rows_are_refused(ur5: RobotModel) -> None:
    with pytest.raises(ParameterError, match=r"positions: expected 2 rows of 3 numbers"):
        make_reference("cartesian", ur5, frame="tool0", times=[0, 1], positions=[[0, 0, 0]])
    with pytest.raises(ParameterError, match="orientations, rpy: give one"):
        make_reference(
            "cartesian",
            ur5,
            frame="tool0",
            times=[0, 1],
            positions=[[0, 0, 0]] * 2,
            orientations=[[0, 0, 0, 1]] * 2,
            rpy=[[0, 0, 0]] * 2,
        )
    with pytest.raises(ParameterError, match="radius"):
        make_reference("circle", ur5, frame="tool0", center=[0.5, 0, 0.4], radius=-1.0)


def test_without_pink_the_message_names_the_extra(
    ur5: RobotModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pink", None)
    with pytest.raises(MissingDependencyError, match=r'pip install "stsmc_pin\[task\]"'):
        make_reference("circle", ur5, frame="tool0", center=[0.5, 0.1, 0.4], radius=0.05)
    config = {
        "robot": {"example": "ur5"},
        "reference": {"kind": "circle", "frame": "tool0", "center": [0.5, 0, 0.4], "radius": 0.1},
    }
    with pytest.raises(ConfigError, match=r"reference\.kind: 'circle': .*stsmc_pin\[task\]"):
        Experiment.from_dict(config)


# ------------------------------------------------------------- from TOML
@pytest.mark.parametrize(
    ("keys", "start"),
    [
        ({"frame": "tool9"}, "reference.frame: 'tool9' is not a frame of the model; frames: "),
        ({}, "reference.frame: required for kind 'circle'; frames: "),
        ({"frame": "tool0", "radius": 2.0}, "reference: unreachable pose at t = 0 s"),
        ({"frame": "tool0", "normal": [0, 0]}, "reference.normal: expected 3 numbers"),
    ],
)
def test_cli_refuses_bad_task_paths_in_one_line_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], keys: dict[str, object], start: str
) -> None:
    table = {"kind": "circle", "center": [0.59, 0.109, 0.40], "radius": 0.05, **keys}
    lines = [f"{k} = {v!r}".replace("'", '"') for k, v in table.items()]
    path = tmp_path / "bad.toml"
    path.write_text(
        '[robot]\nexample = "ur5"\n[reference]\n'
        + "\n".join(lines)
        + "\n[simulation]\nduration = 0.5\ninitial_q = [0.0, -1.2, 1.2, -1.57, -1.57, 0.0]\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"stsmc-pin run: error: {start}"), err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------ closed loop
def _short(name: str, duration: float) -> Experiment:
    data = read_toml(EXAMPLES / name)
    data["simulation"]["duration"] = duration
    return Experiment.from_dict(data, EXAMPLES)


@pytest.fixture(scope="module")
def panda_run() -> tuple[Experiment, Result]:
    experiment = _short("panda_circle.toml", 2.5)
    return experiment, experiment.run(progress=False)


@pytest.fixture(scope="module")
def ur5_run() -> tuple[Experiment, Result]:
    experiment = _short("ur5_cartesian.toml", 4.5)
    return experiment, experiment.run(progress=False)


def _completed_on_a_heavier_plant(
    run: tuple[Experiment, Result],
) -> tuple[Experiment, Result, dict[str, Any]]:
    """The run, checked complete on the configured 20 % heavier plant, and its trajectory table."""
    experiment, result = run
    assert result.completed
    np.testing.assert_allclose(experiment.plant.mass_scale, 1.2)
    return experiment, result, experiment.config["reference"]


def _ee_rms_after_1s(robot: RobotModel, frame: str, result: Result, p_des: np.ndarray) -> float:
    steady = result.t >= 1.0
    err = [
        np.linalg.norm(fk(robot, frame, q).translation - p)
        for q, p in zip(result.q[steady], p_des[steady], strict=True)
    ]
    return float(np.sqrt(np.mean(np.square(err))))


@pytest.mark.slow
def test_panda_closed_loop_draws_the_circle_with_a_heavier_plant(
    panda_run: tuple[Experiment, Result],
) -> None:
    experiment, result, traj = _completed_on_a_heavier_plant(panda_run)
    robot = experiment.robot
    p0 = fk(robot, traj["frame"], np.array(experiment.config["simulation"]["initial_q"]))
    p_des = circle_points(
        np.array(traj["center"]),
        traj["radius"],
        np.array(traj["normal"]),
        traj["frequency"],
        p0.translation,
        result.t,
    )
    rms = _ee_rms_after_1s(robot, traj["frame"], result, p_des)
    assert rms < 1e-4
    metrics = compute_metrics(result)
    assert metrics["ee_frame"] == "panda_hand_tcp"
    # The metric's desired pose is FK(q_ref), on the path within the IK tolerance.
    assert abs(metrics["ee_position_rms"] - rms) < 2 * PATH_TOL
    assert 0.0 <= metrics["ee_orientation_rms"] < 1e-3
    # The compare table gets one column per task-space metric, one number per run.
    table = comparison_table([("bf-sta", metrics)]).splitlines()
    header = [c.strip() for c in table[0].split("|")]
    row = [c.strip() for c in table[2].split("|")]
    cell = row[header.index("ee position RMS after 1 s [m]")]
    assert cell == f"{metrics['ee_position_rms']:.2e}"
    assert row[header.index("ee orientation RMS after 1 s [rad]")] != "n/a"


@pytest.mark.slow
def test_ur5_closed_loop_passes_the_waypoints_with_a_heavier_plant(
    ur5_run: tuple[Experiment, Result],
) -> None:
    experiment, result, traj = _completed_on_a_heavier_plant(ur5_run)
    times = np.array(traj["times"])
    spline = CubicSpline(times, np.array(traj["positions"]), axis=0, bc_type="clamped")
    p_des = spline(np.clip(result.t, times[0], times[-1]))
    rms = _ee_rms_after_1s(experiment.robot, "tool0", result, p_des)
    assert rms < 1e-4
    assert compute_metrics(result)["ee_position_rms"] < 1e-4


@pytest.mark.slow
def test_task_run_writes_the_task_figure_and_the_replay_draws_the_frame_path(
    tmp_path: Path, panda_run: tuple[Experiment, Result]
) -> None:
    experiment, result = panda_run
    names = [p.name for p in write_figures(result, tmp_path)]
    assert names[-1] == "task_errors.png" and (tmp_path / "task_errors.png").stat().st_size > 0
    saved = Result.load(result.save(tmp_path / "run.npz"))
    page = export_html(saved, tmp_path / "r.html", fps=10.0)
    line = next(c for c in page_commands(page) if c["path"].endswith("/reference/path"))
    raw = line["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    points = np.frombuffer(raw.data, dtype=np.float32).reshape(-1, 3).astype(float)
    traj = experiment.config["reference"]
    center = np.array(traj["center"])
    # The drawn reference path is the circle (float32 vertices).
    np.testing.assert_allclose(np.linalg.norm(points - center, axis=1), traj["radius"], atol=1e-6)
    np.testing.assert_allclose(points[:, 0], center[0], atol=1e-6)
    assert "panda_hand_tcp path" in page.read_text()


def test_joint_space_runs_have_no_task_metrics(two_link: RobotModel) -> None:
    metrics = compute_metrics(synthetic_run(two_link, duration=1.5))
    assert metrics["ee_frame"] is None and metrics["ee_position_rms"] is None
    assert metrics["ee_orientation_rms"] is None
    assert "ee position" not in comparison_table([("run", metrics)])
