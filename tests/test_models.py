"""Any arm on the first try: xacro, MJCF, continuous joints, limits, problems at once, meshes, hashes."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import tomllib
from model_files import (
    MJCF,
    continuous_arm,
    gen3_like,
    joint,
    link,
    mesh_visual,
    robot,
    xacro_expected_urdf,
    xacro_package,
)
from process_helpers import run_cli

from stsmc_pin.control import make_controller
from stsmc_pin.errors import ModelProblemsError, ModelWarning, RobotModelError
from stsmc_pin.reference import SineReference
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel, RobotSource
from stsmc_pin.simulate import simulate


def _states(robot: RobotModel, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.lower_position_limit, -4.0)
    hi = np.minimum(robot.upper_position_limit, 4.0)
    return [(rng.uniform(lo, hi), rng.normal(size=robot.nv)) for _ in range(5)]


# ------------------------------------------------------------------- xacro
def test_xacro_with_include_argument_and_find_is_the_urdf_it_stands_for(tmp_path: Path) -> None:
    top = xacro_package(tmp_path)
    arm = RobotModel.from_urdf(
        top, package_dirs=[str(tmp_path)], xacro_args={"prefix": "r_", "length": "0.25"}
    )
    assert arm.joint_names == ["r_upper_joint", "r_lower_joint"]
    assert arm.source.kind == "xacro"
    assert dict(arm.source.xacro_args) == {"prefix": "r_", "length": "0.25"}
    # The xacro, its include and the YAML it loads are the files the model came from.
    assert {Path(p).name for p, _ in arm.source.files} == {
        "tiny.urdf.xacro",
        "segment.xacro",
        "limits.yaml",
    }
    expected = pin.buildModelFromXML(xacro_expected_urdf("r_", 0.25))
    expected.gravity.linear = arm.model.gravity.linear.copy()
    data = expected.createData()
    for q, v in _states(arm, 1):
        np.testing.assert_allclose(arm.mass_matrix(q), pin.crba(expected, data, q), atol=1e-12)
        np.testing.assert_allclose(
            arm.nle(q, v), pin.nonLinearEffects(expected, data, q, v), atol=1e-12
        )
    np.testing.assert_array_equal(arm.effort_limit, [40.0, 40.0])
    # The default argument applies when none is given; the source rebuilds the same arm.
    default = RobotModel.from_xacro(top, package_dirs=[str(tmp_path)])
    assert default.joint_names == ["arm_upper_joint", "arm_lower_joint"]
    again = RobotModel.from_source(RobotSource.from_dict(arm.source.to_dict()))
    assert again.source == arm.source


def test_xacro_find_of_an_unknown_package_names_it_and_the_folders(tmp_path: Path) -> None:
    top = xacro_package(tmp_path)
    top.write_text(top.read_text().replace("$(find tiny_arm)", "$(find other_pkg)"))
    with pytest.raises(RobotModelError, match=r"\$\(find other_pkg\): no folder 'other_pkg'"):
        RobotModel.from_xacro(top, package_dirs=[str(tmp_path)])


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ("include_outside", "outside the robot's folders"),
        ("env", "reads the environment"),
        ("doctype", "DOCTYPE/ENTITY"),
    ],
)
def test_xacro_reads_only_the_robots_files(tmp_path: Path, change: str, fragment: str) -> None:
    secret = tmp_path / "private" / "secret.yaml"
    secret.parent.mkdir()
    secret.write_text("mass: 1.5\nbound: 2.0\neffort: 40.0\ntoken: s3cr3t\n")
    root = tmp_path / "robots"
    top = xacro_package(root)
    macro = top.parent / "segment.xacro"
    if change == "include_outside":
        macro.write_text(
            macro.read_text().replace("$(find tiny_arm)/config/limits.yaml", str(secret))
        )
    elif change == "env":
        top.write_text(top.read_text().replace('default="arm_"', 'default="$(env HOME)"'))
    else:
        macro.write_text(
            macro.read_text().replace(
                '<?xml version="1.0"?>',
                f'<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY s SYSTEM "{secret.as_uri()}">]>',
            )
        )
    with pytest.raises(RobotModelError, match=fragment) as info:
        RobotModel.from_xacro(top, package_dirs=[str(root)])
    assert "s3cr3t" not in str(info.value)
    assert "\n" not in str(info.value)


# -------------------------------------------------------------------- MJCF
def test_mjcf_with_default_classes_and_actuator_forceranges(tmp_path: Path) -> None:
    mujoco = pytest.importorskip("mujoco")
    path = tmp_path / "arm.xml"
    path.write_text(MJCF)
    with pytest.warns(ModelWarning, match="no velocity limit on joints j1, j2, j3"):
        arm = RobotModel.from_mjcf(path)  # the file gives none: said, and taken as unlimited
    assert arm.joint_names == ["j1", "j2", "j3"]
    np.testing.assert_array_equal(arm.lower_position_limit, [-2.0, -1.5, -3.0])
    # forcerange from class "arm" (inherited by "big"), ctrlrange x gear of the motor,
    # the smaller side of the wrist's asymmetric forcerange.
    np.testing.assert_array_equal(arm.effort_limit, [40.0, 40.0, 5.0])
    effects = arm.file_joint_effects
    np.testing.assert_array_equal(effects["damping"], [1.5, 0.5, 0.5])
    np.testing.assert_array_equal(effects["armature"], [0.1, 0.1, 0.02])
    np.testing.assert_array_equal(effects["friction"], [0.2, 0.2, 0.2])
    plant = arm.with_file_joint_effects()
    np.testing.assert_array_equal(plant.damping, [1.5, 0.5, 0.5])
    # MuJoCo's own mass matrix (armature included) and bias forces, another library.
    mj = mujoco.MjModel.from_xml_path(str(path))
    mj.opt.gravity[:] = [0.0, 0.0, -9.81]
    d = mujoco.MjData(mj)
    for q, v in _states(arm, 2):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(mj, d)
        full = np.zeros((3, 3))
        mujoco.mj_fullM(mj, d, full)
        np.testing.assert_allclose(plant.mass_matrix(q), full, atol=1e-10)
        # qfrc_bias is C v + G; the plant adds only its viscous damping here (v_s smooths friction).
        expected = d.qfrc_bias + effects["damping"] * v
        loss = effects["friction"] * np.tanh(v / plant.friction_velocity)
        np.testing.assert_allclose(plant.nle(q, v), expected + loss, atol=1e-9)
    assert RobotModel.from_source(arm.source).joint_names == arm.joint_names


def test_mjcf_free_joint_is_refused(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    path = tmp_path / "free.xml"
    floating = '<body name="base"><freejoint name="float"/>'
    floating += '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
    path.write_text(MJCF.replace('<body name="base">', floating))
    with pytest.raises(RobotModelError, match="'float' is a free joint"):
        RobotModel.from_mjcf(path)


def test_from_pinocchio_wraps_a_model_and_keeps_its_effects() -> None:
    model = pin.buildModelFromXML(continuous_arm())
    model.damping[:] = [0.3, 0.2, 0.1]
    arm = RobotModel.from_pinocchio(model, gravity=9.81)
    assert arm.source.kind == "pinocchio"
    np.testing.assert_array_equal(arm.file_joint_effects["damping"], [0.3, 0.2, 0.1])
    assert model.nq == 5  # the user's model is not changed
    with pytest.raises(RobotModelError, match="cannot rebuild"):
        RobotModel.from_source(arm.source)


# -------------------------------------------------------- continuous joints
def test_continuous_joints_have_the_dynamics_of_pinocchios_unbounded_joints(
    tmp_path: Path,
) -> None:
    path = tmp_path / "c.urdf"
    path.write_text(continuous_arm())
    arm = RobotModel.from_urdf(path)
    assert arm.nq == arm.nv == 3
    np.testing.assert_array_equal(arm.continuous, [True, False, True])
    assert arm.lower_position_limit[0] == -math.inf and arm.upper_position_limit[2] == math.inf
    full = pin.buildModelFromUrdf(str(path))
    assert full.nq == 5  # (cos, sin) per continuous joint
    full.gravity.linear = arm.model.gravity.linear.copy()
    data = full.createData()
    for theta, v in _states(arm, 3):
        q = np.array(
            [
                math.cos(theta[0]),
                math.sin(theta[0]),
                theta[1],
                math.cos(theta[2]),
                math.sin(theta[2]),
            ]
        )
        np.testing.assert_allclose(arm.mass_matrix(theta), pin.crba(full, data, q), atol=1e-12)
        np.testing.assert_allclose(
            arm.nle(theta, v), pin.nonLinearEffects(full, data, q, v), atol=1e-12
        )
        # A turn more is the same configuration.
        turned = theta + np.array([2 * math.pi, 0.0, -2 * math.pi])
        np.testing.assert_allclose(arm.gravity(turned), arm.gravity(theta), atol=1e-12)


def _angles_to_full(theta: np.ndarray) -> np.ndarray:
    return np.array(
        [math.cos(theta[0]), math.sin(theta[0]), theta[1], math.cos(theta[2]), math.sin(theta[2])]
    )


def test_the_error_of_a_continuous_joint_is_pin_difference_the_short_way(tmp_path: Path) -> None:
    path = tmp_path / "c.urdf"
    path.write_text(continuous_arm())
    full = pin.buildModelFromUrdf(str(path))
    rng = np.random.default_rng(4)
    q = rng.uniform(-3.2, 3.2, (50, 3)) + np.array([6 * math.pi, 0.0, -4 * math.pi])
    q_ref = rng.uniform(-3.2, 3.2, (50, 3))
    q_ref[:, 1] = q[:, 1] - rng.uniform(-1.0, 1.0, 50)
    result = Result(
        t=np.arange(50) * 1e-3,
        q=q,
        v=np.zeros_like(q),
        q_ref=q_ref,
        v_ref=np.zeros_like(q),
        tau=np.zeros_like(q),
        s=np.zeros_like(q),
        k1=np.zeros_like(q),
        k2=np.zeros_like(q),
        joint_names=["j1", "j2", "j3"],
        meta={"continuous_joints": ["j1", "j3"]},
    )
    for k in range(50):
        # pin.difference(q_ref, q) is the tangent vector from q_ref to q: q - q_ref on the circle.
        expected = pin.difference(full, _angles_to_full(q_ref[k]), _angles_to_full(q[k]))
        np.testing.assert_allclose(result.e[k], expected, atol=1e-9)
    assert np.all(np.abs(result.e[:, [0, 2]]) <= math.pi)


class _WrappedSine:
    """A sine across +pi whose continuous joints are given wrapped into [-pi, pi)."""

    def __init__(self, sine: SineReference, mask: np.ndarray) -> None:
        self.sine, self.mask, self.nv = sine, mask, sine.nv

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, v, a = self.sine.sample(t)
        q = np.where(self.mask, np.mod(q + math.pi, 2 * math.pi) - math.pi, q)
        return q, v, a


def test_tracking_a_continuous_joint_across_pi_takes_the_short_way(tmp_path: Path) -> None:
    path = tmp_path / "c.urdf"
    path.write_text(continuous_arm())
    arm = RobotModel.from_urdf(path)
    offset = np.array([math.pi, 0.3, math.pi])
    sine = SineReference(0.5, 0.5, phase=0.5 * math.pi, offset=offset)
    runs = {}
    for name, reference in (("unwrapped", sine), ("wrapped", _WrappedSine(sine, arm.continuous))):
        runs[name] = simulate(
            make_controller("bf-sta", arm, 1e-3),
            reference,
            duration=3.0,
            plant=arm.perturbed(1.2),
            q0=offset + 0.5,
        )
    wrapped, unwrapped = runs["wrapped"], runs["unwrapped"]
    assert wrapped.completed and unwrapped.completed
    # The wrapped reference jumps by 2 pi each time it crosses +-pi ...
    jumps = np.abs(np.diff(wrapped.q_ref[:, 0]))
    assert jumps.max() > 6.0
    # ... and the arm does not notice: same torques and the same motion.
    np.testing.assert_allclose(wrapped.tau, unwrapped.tau, rtol=0, atol=1e-6)
    np.testing.assert_allclose(wrapped.q, unwrapped.q, rtol=0, atol=1e-9)
    steady = wrapped.t >= 1.0
    assert np.max(np.abs(wrapped.e[steady])) < 2e-3
    # The arm turned through pi: its angle went past it, unbounded.
    assert wrapped.q[:, 0].max() > math.pi + 0.4


def test_a_continuous_joint_run_replays(tmp_path: Path) -> None:
    path = tmp_path / "c.urdf"
    sphere = '<visual><origin xyz="0.1 0 0"/><geometry><sphere radius="0.02"/></geometry></visual>'
    path.write_text(continuous_arm().replace("</inertial></link>", f"</inertial>{sphere}</link>"))
    arm = RobotModel.from_urdf(path)
    geom = arm.visual_model()
    full = pin.buildModelFromUrdf(str(path))
    full_geom = pin.buildGeomFromUrdf(full, str(path), pin.GeometryType.VISUAL)
    theta = np.array([2.9, -0.4, -2.5])
    data, gdata = arm.model.createData(), geom.createData()
    pin.updateGeometryPlacements(arm.model, data, geom, gdata, theta)
    fdata, fgdata = full.createData(), full_geom.createData()
    pin.updateGeometryPlacements(full, fdata, full_geom, fgdata, _angles_to_full(theta))
    assert geom.ngeoms == 3
    for a, b in zip(gdata.oMg, fgdata.oMg, strict=True):
        np.testing.assert_allclose(a.homogeneous, b.homogeneous, atol=1e-12)
    from stsmc_pin.replay import export_html

    run = simulate(
        make_controller("bf-sta", arm, 1e-3),
        SineReference(0.5, 0.5, phase=0.5 * math.pi, offset=np.array([math.pi, 0.0, 3.0])),
        duration=0.5,
        q0=np.array([math.pi + 0.5, 0.5, 3.5]),
    )
    saved = run.save(tmp_path / "run.npz")
    page = export_html(Result.load(saved), tmp_path / "replay.html")
    assert page.stat().st_size > 100_000


# ------------------------------------------------------ limits and mimic
def test_a_revolute_joint_without_lower_upper_is_refused_with_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "a.urdf"
    path.write_text(
        robot(link("l1"), joint("j1", "base", "l1", limit='<limit effort="5" velocity="2"/>'))
    )
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_urdf(path)
    message = str(info.value)
    assert "'j1'" in message and 'add lower="..." upper="..."' in message
    assert 'declare it type="continuous"' in message


def test_missing_effort_and_velocity_limits_are_one_warning_each(tmp_path: Path) -> None:
    path = tmp_path / "a.urdf"
    path.write_text(
        robot(
            link("l1"),
            link("l2"),
            joint("j1", "base", "l1", limit='<limit lower="-1" upper="1" velocity="2"/>'),
            joint("j2", "l1", "l2", "continuous", limit=""),
        )
    )
    with pytest.warns(ModelWarning) as record:
        arm = RobotModel.from_urdf(path)
    texts = [str(w.message) for w in record]
    assert len(texts) == 2
    assert "no effort limit on joints j1, j2" in texts[0]
    assert "no velocity limit on joint j2" in texts[1]
    assert np.all(np.isinf(arm.effort_limit))


def test_a_mimic_gripper_gets_the_locked_joints_line_to_paste(tmp_path: Path) -> None:
    ns = gen3_like()
    top = ns["write_gen3_like"](tmp_path)
    with pytest.raises(ModelProblemsError) as info:
        RobotModel.from_xacro(top, {"gripper": "two_finger"}, [str(tmp_path)])
    message = str(info.value)
    line = message[message.index("locked_joints = [") :]
    locked = tomllib.loads(line)["locked_joints"]
    assert locked == ["left_finger_joint", "right_finger_joint"]
    arm = RobotModel.from_xacro(top, {"gripper": "two_finger"}, [str(tmp_path)], locked)
    assert arm.nv == 7


# -------------------------------------------------------- problems at once
def test_every_problem_of_a_file_is_reported_at_once(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(
        robot(
            link("l1").replace('value="1.5"', 'value="heavy"'),
            link("l2"),
            link("l3"),
            joint("j1", "base", "l1", limit=""),
            joint("j2", "l1", "l2", limit='<limit lower="-1" upper="x" effort="1" velocity="1"/>'),
        )
    )
    with pytest.raises(ModelProblemsError) as info:
        RobotModel.from_urdf(path)
    # yourdfpy would stop at the first; the numbers are all named first.
    assert len(info.value.problems) == 2
    path.write_text(
        robot(
            link("l1"),
            link("l2"),
            link("l3"),
            joint("j1", "base", "l1", limit=""),
            joint("j2", "l1", "ghost"),
            joint("j3", "l2", "l3", kind="planar"),
        )
    )
    proc = run_cli("check", str(path), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert lines[0].endswith("problems:") and len(lines) >= 5, proc.stderr
    assert any("'j1' has no <limit>" in line for line in lines)
    assert any("child link 'ghost'" in line for line in lines)
    assert any("type 'planar'" in line for line in lines)
    assert "Traceback" not in proc.stderr


def test_at_most_ten_problems_are_listed(tmp_path: Path) -> None:
    parts = [link(f"l{i}") for i in range(1, 14)]
    parts += [joint(f"j{i}", "base", f"l{i}", limit="") for i in range(1, 14)]
    path = tmp_path / "many.urdf"
    path.write_text(robot(*parts))
    with pytest.raises(ModelProblemsError) as info:
        RobotModel.from_urdf(path)
    assert len(info.value.problems) == 10 and info.value.more == 3
    assert "13 problems" in str(info.value)


# ------------------------------------------------------------------ meshes
def _mesh_arm(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    ns = gen3_like()
    (folder / "meshes").mkdir(exist_ok=True)
    (folder / "meshes" / "here.stl").write_bytes(ns["_stl_box"](0.03))
    path = folder / "arm.urdf"
    path.write_text(
        robot(
            link("l1", mesh_visual(f"file://{folder}/meshes/here.stl")),
            link("l2", mesh_visual("file:///no/such/dir/gone.stl", '<box size="0.1 0.1 0.2"/>')),
            link("l3", mesh_visual("package://absent_pkg/meshes/l3.dae")),
            joint("j1", "base", "l1"),
            joint("j2", "l1", "l2"),
            joint("j3", "l2", "l3"),
        )
    )
    return path


def test_missing_meshes_do_not_stop_a_run_without_replay(tmp_path: Path) -> None:
    path = _mesh_arm(tmp_path / "robot")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no mesh is read, nothing to warn about
        arm = RobotModel.from_urdf(path)
        run = simulate(
            make_controller("bf-sta", arm, 1e-3), SineReference(0.2, 0.5, nv=3), duration=0.2
        )
    assert run.completed
    (tmp_path / "c.toml").write_text(
        '[robot]\nurdf = "robot/arm.urdf"\n[simulation]\nduration = 0.2\n'
    )
    proc = run_cli("run", "c.toml", "--out", "out", "--no-replay", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr


def test_with_replay_missing_meshes_are_one_warning_and_stand_ins(tmp_path: Path) -> None:
    path = _mesh_arm(tmp_path / "robot")
    arm = RobotModel.from_urdf(path)
    with pytest.warns(ModelWarning) as record:
        geom = arm.visual_model()
    assert len(record) == 1
    text = str(record[0].message)
    assert "2 meshes" in text and "gone.stl' (not found)" in text and "l3.dae' (not found)" in text
    assert "package://NAME/PATH is DIR/NAME/PATH" in text  # the lookup rule
    shapes = {g.name: type(g.geometry).__name__ for g in geom.geometryObjects}
    # file:// found and drawn; the missing one with a box collision drawn as the box; else a sphere.
    assert shapes["l2_0"] == "Box", shapes
    assert shapes["l3_0"] == "Sphere", shapes
    assert any(Path(g.meshPath).name == "here.stl" for g in geom.geometryObjects)
    (tmp_path / "c.toml").write_text(
        '[robot]\nurdf = "robot/arm.urdf"\n[simulation]\nduration = 0.2\n'
    )
    proc = run_cli("run", "c.toml", "--out", "out", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if "warning:" in line]
    assert len(warned) == 1 and "gone.stl" in warned[0], proc.stderr
    assert (tmp_path / "out" / "replay.html").is_file()


# ------------------------------------------------------------------ hashes
def test_replay_refuses_a_changed_model_file_unless_allowed(tmp_path: Path) -> None:
    top = xacro_package(tmp_path / "pkgs")
    arm = RobotModel.from_xacro(top, package_dirs=[str(tmp_path / "pkgs")])
    run = simulate(
        make_controller("bf-sta", arm, 1e-3), SineReference(0.2, 0.5, nv=2), duration=0.2
    )
    run.save(tmp_path / "run.npz")
    recorded = dict(Result.load(tmp_path / "run.npz").robot.files)
    assert len(recorded) == 3
    assert run_cli("replay", "run.npz", "--html", "a.html", cwd=tmp_path).returncode == 0
    yaml = top.parent.parent / "config" / "limits.yaml"
    yaml.write_text(yaml.read_text().replace("mass: 1.5", "mass: 2.5"))
    proc = run_cli("replay", "run.npz", "--html", "b.html", cwd=tmp_path)
    assert proc.returncode == 2
    assert f"model file {yaml.resolve()} changed" in proc.stderr
    assert "--allow-changed-model" in proc.stderr
    assert not (tmp_path / "b.html").exists()
    allowed = run_cli(
        "replay", "run.npz", "--html", "b.html", "--allow-changed-model", cwd=tmp_path
    )
    assert allowed.returncode == 0, allowed.stderr


# ------------------------------------------------------------- the Gen3 case
def test_a_gen3_like_xacro_with_four_continuous_joints_runs_with_no_edit(tmp_path: Path) -> None:
    ns = gen3_like()
    top = ns["write_gen3_like"](tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    arm = RobotModel.from_urdf(top, package_dirs=[str(tmp_path)])
    assert arm.nv == 7 and int(arm.continuous.sum()) == 4
    rms, status, result = ns["track"](arm, 2.0)
    assert status == "completed"
    assert np.all(rms < 1e-3), rms
    # The continuous joints went through +-pi on the way.
    assert np.all(result.q[:, arm.continuous].max(axis=0) > math.pi)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_check_prints_what_the_model_file_holds(tmp_path: Path) -> None:
    ns = gen3_like()
    top = ns["write_gen3_like"](tmp_path)
    (tmp_path / "gen3_like_description" / "meshes" / "link_3.stl").unlink()
    proc = run_cli(
        "check", str(top), "--package-dir", str(tmp_path), "--xacro-arg", "gripper=two_finger",
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "moving joints (7):" in out
    assert out.count(" continuous ") == 4
    assert "meshes: 7 found, 1 missing" in out and "link_3.stl" in out
    assert "mimic joints: right_finger_joint follows left_finger_joint" in out
    config = tomllib.loads(out[out.index("suggested config:") + len("suggested config:") :])
    assert config["robot"]["locked_joints"] == ["left_finger_joint", "right_finger_joint"]
    assert config["robot"]["xacro_args"] == {"gripper": "two_finger"}
    assert config["simulation"]["torque_limit"] == "urdf"
