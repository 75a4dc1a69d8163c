"""RobotModel: dynamics properties, reduced models, perturbation, loading errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_FINGERS

from stsmc_pin import ParameterError, RobotModelError, load_robot
from stsmc_pin.robot import RobotModel, RobotSource, example_urdf_path, list_example_robots

N_STATES = 20


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A configuration inside the limits [rad] and a velocity [rad/s]."""
    lo = np.maximum(robot.lower_position_limit, -np.pi)
    hi = np.minimum(robot.upper_position_limit, np.pi)
    return rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, robot.nv)


@pytest.fixture(params=["two_link", "ur5", "panda"])
def robot(request: pytest.FixtureRequest) -> RobotModel:
    """Each of the three reference arms in turn."""
    return request.getfixturevalue(request.param)


# ------------------------------------------------------------------ properties
def test_mass_matrix_full_symmetric_positive_definite(robot: RobotModel) -> None:
    rng = np.random.default_rng(10)
    for _ in range(N_STATES):
        q, _ = random_state(robot, rng)
        M = robot.mass_matrix(q).copy()
        # Older pin.crba filled only the upper triangle: the lower one must be there.
        np.testing.assert_array_equal(M, M.T)
        assert np.all(np.diag(M) > 0)
        assert np.linalg.eigvalsh(M).min() > 0
        # Column i of M is the torque of a unit acceleration of joint i, minus gravity.
        G = robot.gravity(q).copy()
        zero = np.zeros(robot.nv)
        columns = [robot.rnea(q, zero, e) - G for e in np.eye(robot.nv)]
        np.testing.assert_allclose(M, np.column_stack(columns), rtol=1e-10, atol=1e-10)


def test_mdot_minus_two_c_is_skew(robot: RobotModel) -> None:
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(N_STATES):
        q, v = random_state(robot, rng)
        # dM/dt along v by central differences (q moves with velocity v).
        Mdot = (robot.mass_matrix(q + eps * v).copy() - robot.mass_matrix(q - eps * v).copy()) / (
            2 * eps
        )
        S = Mdot - 2 * robot.coriolis(q, v)
        scale = max(1.0, np.abs(Mdot).max())
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-6 * scale)


def test_coriolis_times_v_plus_gravity_is_nle(robot: RobotModel) -> None:
    rng = np.random.default_rng(12)
    for _ in range(N_STATES):
        q, v = random_state(robot, rng)
        expected = robot.coriolis(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(robot.nle(q, v), expected, rtol=1e-10, atol=1e-10)
        # Independent of Pinocchio's nle: RNEA with zero acceleration.
        np.testing.assert_allclose(robot.rnea(q, v, np.zeros(robot.nv)), expected, atol=1e-10)


def test_aba_inverts_inverse_dynamics(robot: RobotModel) -> None:
    rng = np.random.default_rng(13)
    for _ in range(N_STATES):
        q, v = random_state(robot, rng)
        a = rng.uniform(-5.0, 5.0, robot.nv)
        tau = robot.mass_matrix(q) @ a + robot.coriolis(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(robot.aba(q, v, tau), a, rtol=1e-8, atol=1e-8)


def test_wrong_size_configuration_raises(two_link: RobotModel) -> None:
    with pytest.raises((ValueError, TypeError, RuntimeError)):
        two_link.mass_matrix(np.zeros(3))


# -------------------------------------------------------------- reduced model
def test_panda_locked_equals_full_model_with_fingers_frozen(panda: RobotModel) -> None:
    """The reduced model is the full one with the fingers held at 0 (closed)."""
    full = pin.buildModelFromUrdf(str(example_urdf_path("panda")[0]))
    full.gravity.linear = panda.model.gravity.linear.copy()
    data = full.createData()
    assert [full.names[i] for i in (8, 9)] == list(PANDA_FINGERS)
    rng = np.random.default_rng(14)
    for _ in range(5):
        q, v = random_state(panda, rng)
        qf, vf = np.concatenate([q, [0.0, 0.0]]), np.concatenate([v, [0.0, 0.0]])
        M_full = pin.crba(full, data, qf)
        np.testing.assert_allclose(panda.mass_matrix(q), M_full[:7, :7], atol=1e-12)
        nle_full = pin.nonLinearEffects(full, data, qf, vf)
        np.testing.assert_allclose(panda.nle(q, v), nle_full[:7], atol=1e-10)


def test_panda_needs_both_fingers_locked() -> None:
    with pytest.raises(RobotModelError, match="mimic"):
        RobotModel.from_example("panda")
    for half in PANDA_FINGERS:
        with pytest.raises(RobotModelError, match="panda_finger_joint2"):
            RobotModel.from_example("panda", locked_joints=[half])


def test_locked_joints_listed_twice_are_locked_once() -> None:
    robot = RobotModel.from_example("panda", locked_joints=[*PANDA_FINGERS, PANDA_FINGERS[0]])
    assert robot.nv == 7
    assert robot.source.locked_joints == PANDA_FINGERS


def test_unknown_locked_joint_is_named(two_link: RobotModel) -> None:
    with pytest.raises(RobotModelError, match="no_such_joint") as info:
        RobotModel.from_urdf(two_link.urdf_path, locked_joints=["no_such_joint"])
    assert "joint1" in str(info.value)  # lists the joints that exist


def test_locked_joints_must_be_a_list() -> None:
    with pytest.raises(ParameterError, match="locked_joints"):
        RobotModel.from_example("panda", locked_joints="panda_finger_joint1")


def test_locking_a_revolute_joint_keeps_its_mass(ur5: RobotModel) -> None:
    """Locking the UR5 wrist merges its bodies: gravity on the other joints is unchanged."""
    locked = RobotModel.from_example("ur5", locked_joints=["wrist_3_joint"])
    assert locked.joint_names == ur5.joint_names[:5]
    q = np.array([0.3, -1.0, 1.2, 0.4, -0.7])
    q6 = np.concatenate([q, [0.0]])
    np.testing.assert_allclose(locked.gravity(q), ur5.gravity(q6)[:5], atol=1e-12)
    np.testing.assert_allclose(locked.mass_matrix(q), ur5.mass_matrix(q6)[:5, :5], atol=1e-12)


# ----------------------------------------------------------------- perturbed
@pytest.mark.parametrize("factor", [0.5, 1.3])
def test_uniform_mass_scale_scales_dynamics(robot: RobotModel, factor: float) -> None:
    plant = robot.perturbed(factor)
    rng = np.random.default_rng(15)
    for _ in range(5):
        q, v = random_state(robot, rng)
        np.testing.assert_allclose(
            plant.mass_matrix(q), factor * robot.mass_matrix(q), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            plant.nle(q, v), factor * robot.nle(q, v), rtol=1e-12, atol=1e-10
        )
        np.testing.assert_allclose(plant.gravity(q), factor * robot.gravity(q), atol=1e-10)
    np.testing.assert_array_equal(plant.mass_scale, np.full(robot.nv, factor))


def test_perturbed_leaves_nominal_untouched(robot: RobotModel) -> None:
    q = robot.home()
    M = robot.mass_matrix(q).copy()
    robot.perturbed(2.0)
    np.testing.assert_array_equal(robot.mass_matrix(q), M)
    np.testing.assert_array_equal(robot.mass_scale, np.ones(robot.nv))


def test_per_joint_mass_scale_on_two_link(two_link: RobotModel) -> None:
    """Scaling joint2's body is the arm with m2 doubled (closed form, spec section 1)."""
    plant = two_link.perturbed({"joint2": 2.0})
    q = np.array([0.4, -1.1])
    c = np.cos(q[1])
    m1, m2 = 10.0, 2.0
    a12 = m2 + m2 * c
    M = np.array([[(m1 + m2) + 2 * a12 - m2, a12], [a12, m2]])
    np.testing.assert_allclose(plant.mass_matrix(q), M, atol=1e-9)
    np.testing.assert_array_equal(plant.mass_scale, [1.0, 2.0])
    np.testing.assert_allclose(two_link.perturbed([1.0, 2.0]).mass_matrix(q), M, atol=1e-9)


def test_per_joint_mass_scale_on_reduced_panda(panda: RobotModel) -> None:
    """Joint 7 of the reduced Panda carries link7, the hand and both fingers."""
    factors = np.array([1.1, 0.9, 1.2, 0.8, 1.3, 0.7, 1.5])
    plant = panda.perturbed(factors)
    # Reference: scale the full model's bodies (fingers follow joint 7), then lock.
    full = pin.buildModelFromUrdf(str(example_urdf_path("panda")[0]))
    full.gravity.linear = panda.model.gravity.linear.copy()
    for i, f in enumerate([*factors, factors[-1], factors[-1]], start=1):
        inertia = full.inertias[i]
        full.inertias[i] = pin.Inertia(inertia.mass * f, inertia.lever, inertia.inertia * f)
    ids = [full.getJointId(j) for j in PANDA_FINGERS]
    reduced = pin.buildReducedModel(full, ids, pin.neutral(full))
    data = reduced.createData()
    q = np.array([0.1, -0.5, 0.3, -2.0, 0.2, 1.5, 0.4])
    v = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(plant.mass_matrix(q), pin.crba(reduced, data, q), atol=1e-12)
    np.testing.assert_allclose(
        plant.nle(q, v), pin.nonLinearEffects(reduced, data, q, v), atol=1e-10
    )


@pytest.mark.parametrize(
    "bad",
    [
        0.0,
        -1.0,
        float("nan"),
        float("inf"),
        [1.0],
        [1.0, 0.0],
        "heavy",
        {"joint2": 0.0},
        {"joint2": float("inf")},
        {"joint9": 1.0},
    ],
)
def test_perturbed_rejects_bad_factors(two_link: RobotModel, bad: object) -> None:
    with pytest.raises(ParameterError, match="mass_scale"):
        two_link.perturbed(bad)  # type: ignore[arg-type]


def test_copy_is_independent(two_link: RobotModel) -> None:
    other = two_link.copy()
    assert other.model is not two_link.model and other.data is not two_link.data
    other.model.inertias[2] = pin.Inertia.Zero()
    assert two_link.model.inertias[2].mass == 1.0


# ------------------------------------------------------------ loading/sources
def test_source_round_trip_rebuilds_the_same_model(panda: RobotModel) -> None:
    source = RobotSource.from_dict(panda.source.to_dict())
    assert source == panda.source
    rebuilt = RobotModel.from_source(source)
    q = panda.home()
    np.testing.assert_array_equal(rebuilt.mass_matrix(q), panda.mass_matrix(q))


def test_from_source_urdf_and_gravity(two_link: RobotModel) -> None:
    source = RobotSource(kind="urdf", name=str(two_link.urdf_path), gravity=9.8)
    robot = RobotModel.from_source(source)
    q = np.array([0.2, 0.3])
    np.testing.assert_allclose(robot.gravity(q), two_link.gravity(q), atol=1e-12)
    with pytest.raises(RobotModelError, match="kind"):
        RobotModel.from_source(RobotSource(kind="sdf"))


def test_load_robot_entry_point(two_link: RobotModel) -> None:
    assert load_robot().joint_names == two_link.joint_names
    assert load_robot(example="ur5").nv == 6
    assert load_robot(urdf=two_link.urdf_path).source.kind == "urdf"
    with pytest.raises(ParameterError, match="not both"):
        load_robot(urdf=two_link.urdf_path, example="ur5")
    with pytest.raises(ParameterError, match="locked_joints"):
        load_robot(locked_joints=["joint1"])


def test_example_robots() -> None:
    names = list_example_robots()
    assert "ur5" in names and "panda" in names
    with pytest.raises(RobotModelError, match="unknown example robot 'nope'.*ur5"):
        RobotModel.from_example("nope")


def test_non_finite_gravity_is_refused(two_link: RobotModel) -> None:
    with pytest.raises(ParameterError, match="gravity"):
        RobotModel.from_urdf(two_link.urdf_path, gravity=float("nan"))


# -------------------------------------------------------------- visual model
def _placements(model: pin.Model, geom: pin.GeometryModel, q: np.ndarray) -> dict[str, np.ndarray]:
    data = model.createData()
    geom_data = pin.GeometryData(geom)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, geom_data)
    return {g.name: geom_data.oMg[i].homogeneous for i, g in enumerate(geom.geometryObjects)}


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_visual_model_placed_like_the_full_model(name: str, request: pytest.FixtureRequest) -> None:
    """Each visual sits where the full URDF model puts it (locked joints at 0)."""
    robot: RobotModel = request.getfixturevalue(name)
    geom = robot.visual_model()
    assert geom.ngeoms > robot.nv
    assert all(Path(g.meshPath).is_file() for g in geom.geometryObjects)
    assert max(g.parentJoint for g in geom.geometryObjects) < robot.model.njoints
    path = str(robot.urdf_path)
    full = pin.buildModelFromUrdf(path)
    full_geom = pin.buildGeomFromUrdf(
        full, path, pin.GeometryType.VISUAL, package_dirs=robot.package_dirs
    )
    q, _ = random_state(robot, np.random.default_rng(16))
    q_full = np.concatenate([q, np.zeros(full.nq - robot.nq)])
    reduced = _placements(robot.model, geom, q)
    expected = _placements(full, full_geom, q_full)
    assert reduced.keys() == expected.keys()
    for key, T in reduced.items():
        np.testing.assert_allclose(T, expected[key], atol=1e-12, err_msg=key)


# ---------------------------------------------------------------- bad URDFs
_INERTIAL = (
    '<inertial><origin xyz="0 0 0.5"/><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
)
_LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def _link(name: str, extra: str = "") -> str:
    return f'<link name="{name}">{_INERTIAL}{extra}</link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = _LIMIT) -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 1"/><axis xyz="0 1 0"/>{extra}</joint>'
    )


def _robot(*parts: str, header: str = '<?xml version="1.0"?>\n') -> str:
    return f'{header}<robot name="arm"><link name="base"/>{"".join(parts)}</robot>'


def _mesh_visual(filename: str) -> str:
    return f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'


_SECRET = "top-secret-line"

BAD_URDFS: dict[str, tuple[str, str]] = {
    # case: (URDF text, fragment the message must contain)
    "unknown_parent": (
        _robot(_link("l1"), _joint("j1", "ghost", "l1")),
        "parent link 'ghost', which does not exist",
    ),
    "not_xml": ("solid box\n  facet normal 0 0 1\n", "not well-formed XML"),
    "truncated": (_robot(_link("l1"), _joint("j1", "base", "l1"))[:-20], "not well-formed"),
    "not_a_robot": ('<?xml version="1.0"?><sdf version="1.6"/>', "root element is <sdf>"),
    "floating": (
        _robot(_link("l1"), _joint("j1", "base", "l1", kind="floating", extra="")),
        "type 'floating'",
    ),
    "planar": (
        _robot(_link("l1"), _joint("j1", "base", "l1", kind="planar", extra="")),
        "type 'planar'",
    ),
    "no_limit": (_robot(_link("l1"), _joint("j1", "base", "l1", extra="")), "no <limit>"),
    "unlocked_mimic": (
        _robot(
            _link("l1"),
            _link("l2"),
            _joint("j1", "base", "l1"),
            _joint("j2", "l1", "l2", extra=_LIMIT + '<mimic joint="j1" multiplier="-1"/>'),
        ),
        "mimic",
    ),
    "xxe": (
        _robot(
            '<link name="&secret;"/>',
            _link("l1"),
            _joint("j1", "base", "l1"),
            header='<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY secret SYSTEM "SECRET">]>\n',
        ),
        "DOCTYPE/ENTITY",
    ),
    "two_roots": (_robot(_link("l1"), _link("l2"), _joint("j1", "base", "l1")), "one root"),
    "bad_mass": (
        _robot(_link("l1").replace('value="1"', 'value="heavy"'), _joint("j1", "base", "l1")),
        "link 'l1' <mass value> is 'heavy', expected a finite number",
    ),
    "no_inertia": (
        _robot(
            _link("l1").replace('<inertia ixx="0.1"', '<nertia ixx="0.1"'),
            _joint("j1", "base", "l1"),
        ),
        "<inertial> has no inertia ixx",
    ),
    "negative_mass": (
        _robot(_link("l1").replace('value="1"', 'value="-2"'), _joint("j1", "base", "l1")),
        "mass -2.0",
    ),
    "massless_moving_body": (
        _robot('<link name="l1"/>', _joint("j1", "base", "l1")),
        "not positive definite",
    ),
    "no_moving_joint": (_robot(_link("l1"), _joint("j1", "base", "l1", "fixed", "")), "no moving"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_gives_one_clear_error(tmp_path: Path, case: str) -> None:
    text, reason = BAD_URDFS[case]
    secret = tmp_path / "secret.txt"
    secret.write_text(_SECRET, encoding="utf-8")
    path = tmp_path / f"{case}.urdf"
    path.write_text(text.replace("SECRET", secret.as_uri()), encoding="utf-8")
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_urdf(path)
    message = str(info.value)
    assert str(path) in message
    assert reason in message
    assert _SECRET not in message
    assert "\n" not in message  # one line


def test_missing_path_and_folder(tmp_path: Path) -> None:
    with pytest.raises(RobotModelError, match=r"nothing\.urdf: no such file"):
        RobotModel.from_urdf(tmp_path / "nothing.urdf")
    with pytest.raises(RobotModelError, match="not a file"):
        RobotModel.from_urdf(tmp_path)


def test_non_utf8_urdf(tmp_path: Path) -> None:
    path = tmp_path / "latin.urdf"
    text = _robot(_link("l1"), _joint("j1", "base", "l1"), header="")
    path.write_bytes(
        b'<?xml version="1.0" encoding="ISO-8859-1"?>'
        + text.replace('name="arm"', 'name="bras\xe9"').encode("latin-1")
    )
    with pytest.raises(RobotModelError, match="not UTF-8"):
        RobotModel.from_urdf(path)


def test_mimic_pair_locked_together_loads(tmp_path: Path) -> None:
    path = tmp_path / "gripper.urdf"
    mimic = _LIMIT + '<mimic joint="j2" multiplier="-1"/>'
    path.write_text(
        _robot(
            _link("l1"),
            _link("f1"),
            _link("f2"),
            _joint("j1", "base", "l1"),
            _joint("j2", "l1", "f1"),
            _joint("j3", "l1", "f2", extra=mimic),
        ),
        encoding="utf-8",
    )
    assert RobotModel.from_urdf(path, locked_joints=["j2", "j3"]).joint_names == ["j1"]
    with pytest.raises(RobotModelError, match="j3"):
        RobotModel.from_urdf(path, locked_joints=["j3"])


def test_locked_mimic_joint_follows_its_leader(tmp_path: Path) -> None:
    """A locked mimic joint sits at multiplier * q_leader + offset, not at 0."""
    path = tmp_path / "offset.urdf"
    mimic = _LIMIT + '<mimic joint="j2" multiplier="-1" offset="0.3"/>'
    path.write_text(
        _robot(
            _link("l1"),
            _link("f1"),
            _link(
                "f2",
                '<visual><origin xyz="0 0 0.5"/><geometry><sphere radius="0.1"/></geometry></visual>',
            ),
            _joint("j1", "base", "l1"),
            _joint("j2", "l1", "f1"),
            _joint("j3", "l1", "f2", extra=mimic),
        ),
        encoding="utf-8",
    )
    robot = RobotModel.from_urdf(path, locked_joints=["j2", "j3"])
    full = pin.buildModelFromUrdf(str(path))
    data = full.createData()
    q = np.array([0.4])
    for q3, same in ((0.3, True), (0.0, False)):
        M_full = pin.crba(full, data, np.array([0.4, 0.0, q3]))[:1, :1]
        assert np.allclose(robot.mass_matrix(q), M_full, rtol=0, atol=1e-12) == same
    # The visual model is locked at the same configuration.
    full_geom = pin.buildGeomFromUrdf(full, str(path), pin.GeometryType.VISUAL)
    expected = _placements(full, full_geom, np.array([0.4, 0.0, 0.3]))
    for key, T in _placements(robot.model, robot.visual_model(), q).items():
        np.testing.assert_allclose(T, expected[key], atol=1e-12, err_msg=key)


# --------------------------------------------------------------------- meshes
_OBJ = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


@pytest.mark.parametrize(
    "filename", ["../meshes/tet.obj", "package://my_arm/meshes/tet.obj", "MESH_ABS"]
)
@pytest.mark.parametrize("user_dirs", [False, True])
def test_mesh_paths_resolve(tmp_path: Path, filename: str, user_dirs: bool) -> None:
    """A ROS-style package: <tmp>/my_arm/{urdf/arm.urdf, meshes/tet.obj}."""
    mesh = tmp_path / "my_arm" / "meshes" / "tet.obj"
    mesh.parent.mkdir(parents=True)
    mesh.write_text(_OBJ, encoding="utf-8")
    path = tmp_path / "my_arm" / "urdf" / "arm.urdf"
    path.parent.mkdir()
    filename = filename.replace("MESH_ABS", str(mesh))
    path.write_text(
        _robot(_link("l1", _mesh_visual(filename)), _joint("j1", "base", "l1")), encoding="utf-8"
    )
    # Explicit package_dirs name the folder holding the package, not the URDF's folder.
    dirs = [str(tmp_path)] if user_dirs else None
    if not user_dirs and not filename.startswith("package://"):
        # Outside the URDF's folder and not through a package: not the robot's own file.
        robot = RobotModel.from_urdf(path, package_dirs=dirs)  # the dynamics read no mesh
        with pytest.raises(RobotModelError, match="outside the robot's folders"):
            robot.visual_model()
        return
    robot = RobotModel.from_urdf(path, package_dirs=dirs)
    geom = robot.visual_model()
    assert geom.ngeoms == 1
    assert Path(geom.geometryObjects[0].meshPath).resolve() == mesh.resolve()
