"""The plant's joint effects (damping, smoothed Coulomb friction, armature) against closed forms.

The 2-link arm's dynamics are written afresh here (point masses at the link
tips, q1 from the horizontal, q2 relative to link 1), with the effects added
as the plant's documentation states them:

    (M(q) + diag(I_a)) a + C(q, v) v + G(q) + d v + f tanh(v / v_s) = tau

and the package's plant is checked against them: accelerations at random
states, then a whole simulated run against SciPy's DOP853 on the closed form.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from stsmc_pin.config import Experiment
from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.errors import ParameterError, RobotModelError
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.plant import DEFAULT_FRICTION_VELOCITY, forward_dynamics
from stsmc_pin.reference import make_reference
from stsmc_pin.robot import RobotModel, default_urdf_path
from stsmc_pin.simulate import simulate

M1, M2, R1, R2, G = 10.0, 1.0, 1.0, 1.0, 9.8
DAMPING = np.array([1.5, 0.4])  # [N m s/rad]
FRICTION = np.array([3.0, 0.8])  # [N m]
ARMATURE = np.array([0.6, 0.2])  # [kg m^2]
V_S = 0.05  # [rad/s]


def closed_form_acceleration(
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    damping: np.ndarray = DAMPING,
    friction: np.ndarray = FRICTION,
    armature: np.ndarray = ARMATURE,
    v_s: float = V_S,
) -> np.ndarray:
    """The 2-link arm with joint effects, solved for ``a`` [rad/s^2]."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    m22 = M2 * R2**2
    m12 = m22 + M2 * R1 * R2 * c2
    m11 = (M1 + M2) * R1**2 + M2 * R2**2 + 2.0 * M2 * R1 * R2 * c2
    mass = np.array([[m11 + armature[0], m12], [m12, m22 + armature[1]]])
    h = M2 * R1 * R2 * s2
    coriolis_v = np.array([-h * (2.0 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])
    g2 = M2 * R2 * G * math.cos(q[0] + q[1])
    gravity = np.array([(M1 + M2) * R1 * G * math.cos(q[0]) + g2, g2])
    loss = damping * v + friction * np.tanh(v / v_s)
    return np.linalg.solve(mass, tau - coriolis_v - gravity - loss)


@pytest.fixture(scope="module")
def plant() -> RobotModel:
    """The 2-link arm with every joint effect."""
    return RobotModel.default().with_joint_effects(
        damping=DAMPING, friction=FRICTION, armature=ARMATURE, friction_velocity=V_S
    )


def test_forward_dynamics_matches_the_closed_form(plant: RobotModel) -> None:
    rng = np.random.default_rng(3)
    fd = forward_dynamics(plant)
    # Velocities around the friction's smoothing scale too, where tanh is not +-1.
    for scale in (3.0, 0.1, 0.01):
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, 2)
            v = rng.uniform(-scale, scale, 2)
            tau = rng.uniform(-50.0, 50.0, 2)
            expected = closed_form_acceleration(q, v, tau)
            np.testing.assert_allclose(fd(q, v, tau), expected, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(plant.aba(q, v, tau), expected, rtol=1e-10, atol=1e-10)
            # The same plant seen as a model: M a + nle = tau.
            a = expected
            residual = plant.mass_matrix(q) @ a + plant.nle(q, v) - tau
            np.testing.assert_allclose(residual, 0.0, atol=1e-9)
            np.testing.assert_allclose(plant.rnea(q, v, a), tau, atol=1e-9)


def test_each_effect_alone(two_link: RobotModel) -> None:
    """One effect at a time, so that no effect hides behind another."""
    q, v, tau = np.array([0.4, -1.1]), np.array([0.7, -0.3]), np.array([20.0, 2.0])
    zero = np.zeros(2)
    cases: list[dict[str, Any]] = [
        {"damping": DAMPING},
        {"friction": FRICTION},
        {"armature": ARMATURE},
    ]
    for effect in cases:
        robot = two_link.with_joint_effects(**effect, friction_velocity=V_S)
        expected = closed_form_acceleration(
            q,
            v,
            tau,
            damping=effect.get("damping", zero),
            friction=effect.get("friction", zero),
            armature=effect.get("armature", zero),
        )
        np.testing.assert_allclose(forward_dynamics(robot)(q, v, tau), expected, rtol=1e-10)
        rigid = closed_form_acceleration(q, v, tau, zero, zero, zero)
        assert np.max(np.abs(expected - rigid)) > 1e-2  # the effect changes the motion


class _ConstantTorque:
    """An open-loop 'controller': the same torque at every sample."""

    def __init__(self, robot: RobotModel, dt: float, tau: np.ndarray) -> None:
        self.robot, self.dt = robot, dt
        self.tau = np.array(tau, dtype=float)
        self.signals = ControllerSignals.zeros(robot.nv)

    def reset(self) -> None:
        pass

    def step(self, t: float, *args: np.ndarray) -> np.ndarray:
        return self.tau


def test_simulated_run_matches_the_closed_form(plant: RobotModel) -> None:
    """The arm falls and swings under a held torque; DOP853 on the closed form agrees."""
    tau = np.array([60.0, 3.0])
    q0, v0 = np.array([0.2, 0.5]), np.zeros(2)
    dt, duration = 1e-3, 1.5
    result = simulate(
        _ConstantTorque(RobotModel.default(), dt, tau),
        make_reference("sine", 2, amplitude=0.0, frequency=0.0),
        duration=duration,
        plant=plant,
        substeps=10,
        q0=q0,
        v0=v0,
        progress=False,
    )
    assert result.status == "completed"

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], closed_form_acceleration(x[:2], x[2:], tau)])

    exact = solve_ivp(
        rhs, (0.0, duration), np.concatenate([q0, v0]), method="DOP853",
        t_eval=result.t, rtol=1e-12, atol=1e-12,
    )  # fmt: skip
    np.testing.assert_allclose(result.q, exact.y[:2].T, atol=1e-7)
    np.testing.assert_allclose(result.v, exact.y[2:].T, atol=1e-6)
    # The run crossed v = 0, where the smoothed friction is steepest.
    assert np.any(np.diff(np.sign(result.v[:, 1])) != 0)
    assert result.meta["plant_joint_effects"]["friction"] == FRICTION.tolist()


def test_friction_velocity_scale() -> None:
    """The smoothing: odd, below f, and within 0.5 % of f from 3 v_s on."""
    robot = RobotModel.default().with_joint_effects(friction=[2.0, 1.0])
    assert robot.friction_velocity == DEFAULT_FRICTION_VELOCITY
    for v in (3.0, 10.0, 100.0):
        loss = robot.joint_loss(np.full(2, v * DEFAULT_FRICTION_VELOCITY)).copy()
        assert np.all(loss <= [2.0, 1.0]) and np.all(loss >= 0.995 * np.array([2.0, 1.0]))
        np.testing.assert_array_equal(
            robot.joint_loss(np.full(2, -v * DEFAULT_FRICTION_VELOCITY)), -loss
        )
    np.testing.assert_array_equal(robot.joint_loss(np.zeros(2)), 0.0)


def test_a_rigid_plant_is_unchanged(two_link: RobotModel) -> None:
    """No damping or friction: the forward dynamics is ABA itself, the same bits."""
    assert not two_link.dissipative
    fd = forward_dynamics(two_link)
    q, v, tau = np.array([0.3, -0.7]), np.array([1.1, -0.4]), np.array([2.0, 1.0])
    expected = closed_form_acceleration(q, v, tau, np.zeros(2), np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(fd(q, v, tau), expected, rtol=1e-10)
    robot = two_link.copy()
    world = pin.aba(robot.model, robot.data, q, v, tau, pin.Convention.WORLD)
    np.testing.assert_array_equal(fd(q, v, tau), world)


def test_a_rigid_arm_plant_is_pinocchios_aba_bit_for_bit(panda: RobotModel) -> None:
    """On a 7-joint arm, over random states: what Pinocchio's ABA gives, the same bits."""
    fd = forward_dynamics(panda)
    robot = panda.copy()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(panda.lower_position_limit, panda.upper_position_limit)
        v, tau = rng.normal(0.0, 2.0, panda.nv), rng.normal(0.0, 20.0, panda.nv)
        world = pin.aba(robot.model, robot.data, q, v, tau, pin.Convention.WORLD)
        np.testing.assert_array_equal(fd(q, v, tau), world)


def test_effects_survive_copies_and_mass_scaling(plant: RobotModel) -> None:
    heavier = plant.perturbed(1.2)
    for robot in (plant.copy(), heavier):
        np.testing.assert_array_equal(robot.damping, DAMPING)
        np.testing.assert_array_equal(robot.friction, FRICTION)
        np.testing.assert_array_equal(robot.armature, ARMATURE)
        assert robot.friction_velocity == V_S
    rigid = plant.without_joint_effects()
    assert not rigid.dissipative and not np.any(rigid.armature)


# ------------------------------------------------------ the model file's values
def _urdf_with_dynamics(tmp_path: Path, damping: str, friction: str) -> Path:
    text = default_urdf_path().read_text(encoding="utf-8")
    tag = f'<dynamics damping="{damping}" friction="{friction}"/>'
    text = text.replace("</joint>", f"{tag}</joint>")
    path = tmp_path / "arm.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_urdf_dynamics_go_to_the_plant_not_the_controller(tmp_path: Path) -> None:
    urdf = _urdf_with_dynamics(tmp_path, "0.7", "1.5")
    robot = RobotModel.from_urdf(urdf, gravity=9.8)
    assert not robot.dissipative  # a loaded model is rigid
    np.testing.assert_array_equal(robot.file_joint_effects["damping"], [0.7, 0.7])
    np.testing.assert_array_equal(robot.file_joint_effects["friction"], [1.5, 1.5])
    base = {"robot": {"urdf": str(urdf), "gravity": 9.8}, "reference": {"kind": "paper"}}
    exp = Experiment.from_dict(base)
    assert exp.plant.damping.tolist() == [0.7, 0.7] and exp.plant.friction.tolist() == [1.5, 1.5]
    assert not exp.robot.dissipative and not exp.controller.robot.dissipative
    asked = Experiment.from_dict({**base, "controller": {"model_friction": True}})
    assert asked.controller.robot.damping.tolist() == [0.7, 0.7]
    # [plant] changes the plant only; a scale applies to the file's values.
    changed = Experiment.from_dict(
        {
            **base,
            "plant": {"damping": {"scale": [2.0, 0.0]}, "friction": 0.25, "armature": [0.1, 0.2]},
            "controller": {"model_friction": True},
        }
    )
    assert changed.plant.damping.tolist() == [1.4, 0.0]
    assert changed.plant.friction.tolist() == [0.25, 0.25]
    assert changed.plant.armature.tolist() == [0.1, 0.2]
    assert changed.controller.robot.friction.tolist() == [1.5, 1.5]
    assert changed.controller.robot.armature.tolist() == [0.0, 0.0]
    # The resolved configuration spells the values out and loads back the same.
    again = Experiment.from_dict(changed.config)
    assert again.config == changed.config
    assert again.plant.joint_effects() == changed.plant.joint_effects()


def test_a_controller_that_models_the_friction_tracks_better(tmp_path: Path) -> None:
    """CT-PD cancels what its model holds: with the friction in it, the error drops."""
    urdf = _urdf_with_dynamics(tmp_path, "2.0", "4.0")
    base = {
        "robot": {"urdf": str(urdf), "gravity": 9.8},
        "reference": {"kind": "paper"},
        "disturbance": {"kind": "none"},
        "simulation": {"duration": 2.0, "initial_q": [0.0, 1.0], "initial_v": [3.14159, 0.0]},
    }
    rms = {}
    for known in (False, True):
        exp = Experiment.from_dict(
            {**base, "controller": {"kind": "ct-pd", "model_friction": known}}
        )
        result = exp.run(progress=False)
        assert result.status == "completed"
        rms[known] = max(compute_metrics(result)["rms_error"])
    assert rms[True] < 0.1 * rms[False], rms


def test_bad_effect_values(two_link: RobotModel) -> None:
    for kwargs, fragment in [
        ({"damping": [-1.0, 0.0]}, r"damping\[0\]: expected a number >= 0"),
        ({"friction": [1.0, 2.0, 3.0]}, "friction: expected a number or 2 numbers, got 3"),
        ({"armature": math.nan}, "armature: expected a finite number, got nan"),
        ({"friction_velocity": 0.0}, "friction_velocity: expected a finite number > 0"),
        ({"friction_velocity": math.inf}, "friction_velocity: expected a finite number > 0"),
    ]:
        with pytest.raises(ParameterError, match=fragment):
            two_link.with_joint_effects(**kwargs)


@pytest.mark.parametrize("value", ["-0.5", "nan", "fast"])
def test_bad_urdf_dynamics(tmp_path: Path, value: str) -> None:
    urdf = _urdf_with_dynamics(tmp_path, "0.1", value)
    with pytest.raises(RobotModelError, match=r"joint 'joint1' <dynamics friction> is"):
        RobotModel.from_urdf(urdf)
