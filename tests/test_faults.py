"""Fault wrappers: measurement noise and computation delay around any controller."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control import ControllerSignals, make_controller
from stsmc_pin.errors import ParameterError
from stsmc_pin.faults import ComputationDelay, MeasurementNoise
from stsmc_pin.reference import make_reference
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate


class Recorder:
    """A controller that records what it is given and returns ``tau = [k, t]``.

    Its torque lives in one buffer overwritten at every step, as the real
    controllers' do, so a wrapper that keeps it without copying is caught.
    """

    def __init__(self, robot: RobotModel, dt: float = 1e-3) -> None:
        self.robot = robot
        self.dt = dt
        self.signals = ControllerSignals.zeros(robot.nv)
        self.params = "recorder-params"
        self.q: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.resets = 0
        self._tau = np.zeros(robot.nv)

    def reset(self) -> None:
        self.resets += 1
        self.q.clear()
        self.v.clear()

    def step(self, t, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        self.q.append(q.copy())
        self.v.append(v.copy())
        self._tau[:] = (len(self.q), t)
        return self._tau


def _drive(controller, n: int, nv: int = 2) -> np.ndarray:
    """Torques of ``n`` steps at ``t = k dt`` with a fixed state; copied."""
    q, v, z = np.full(nv, 0.3), np.full(nv, -0.2), np.zeros(nv)
    return np.array([controller.step(k * 1e-3, q, v, z, z, z).copy() for k in range(n)])


def test_wrappers_forward_the_controller_interface(two_link: RobotModel) -> None:
    inner = Recorder(two_link, dt=2e-3)
    for wrapper in (MeasurementNoise(inner, 1e-3, 1e-2, seed=3), ComputationDelay(inner, 2)):
        assert wrapper.robot is two_link and wrapper.dt == 2e-3
        assert wrapper.signals is inner.signals
        assert wrapper.params == "recorder-params"  # any other attribute: the inner one's
        before = inner.resets
        wrapper.reset()
        assert inner.resets == before + 1
    nested = ComputationDelay(MeasurementNoise(inner, 0.0, 0.0), 1)
    assert nested.robot is two_link and nested.params == "recorder-params"
    assert nested.kind == "Recorder"  # what simulate records as the controller


def test_noise_has_the_given_spread_per_joint_and_is_centred(two_link: RobotModel) -> None:
    inner = Recorder(two_link)
    sigma_q, sigma_v = np.array([1e-3, 4e-3]), np.array([0.5, 0.05])
    _drive(MeasurementNoise(inner, sigma_q, sigma_v, seed=7), 20_000)
    dq = np.array(inner.q) - 0.3
    dv = np.array(inner.v) + 0.2
    np.testing.assert_allclose(dq.std(axis=0), sigma_q, rtol=0.03)
    np.testing.assert_allclose(dv.std(axis=0), sigma_v, rtol=0.03)
    assert np.all(np.abs(dq.mean(axis=0)) < 4 * sigma_q / np.sqrt(20_000))
    # Independent draws: q and v noise, and the two joints, are uncorrelated.
    corr = np.corrcoef(np.hstack([dq, dv]).T)
    assert np.all(np.abs(corr - np.eye(4)) < 0.05)


def test_noise_repeats_after_reset_and_depends_on_the_seed(two_link: RobotModel) -> None:
    inner = Recorder(two_link)
    noisy = MeasurementNoise(inner, 1e-3, 1e-2, seed=11)
    _drive(noisy, 50)
    first = np.array(inner.q)
    noisy.reset()
    _drive(noisy, 50)
    np.testing.assert_array_equal(np.array(inner.q), first)
    other = Recorder(two_link)
    _drive(MeasurementNoise(other, 1e-3, 1e-2, seed=12), 50)
    assert not np.array_equal(np.array(other.q), first)


def test_zero_noise_leaves_the_measurement_unchanged(two_link: RobotModel) -> None:
    inner = Recorder(two_link)
    _drive(MeasurementNoise(inner, 0.0, 0.0), 5)
    np.testing.assert_array_equal(np.array(inner.q), np.full((5, 2), 0.3))


@pytest.mark.parametrize("samples", [1, 3])
def test_delay_applies_the_torque_computed_samples_earlier(
    two_link: RobotModel, samples: int
) -> None:
    direct = _drive(Recorder(two_link), 10)
    delayed_ctrl = ComputationDelay(Recorder(two_link), samples)
    delayed = _drive(delayed_ctrl, 10)
    np.testing.assert_array_equal(delayed[:samples], 0.0)  # nothing computed yet
    np.testing.assert_array_equal(delayed[samples:], direct[:-samples])
    assert delayed_ctrl.delay == pytest.approx(samples * 1e-3)
    delayed_ctrl.reset()  # empties the queue
    np.testing.assert_array_equal(_drive(delayed_ctrl, 10), delayed)


def test_zero_delay_is_the_inner_controller(two_link: RobotModel) -> None:
    np.testing.assert_array_equal(
        _drive(ComputationDelay(Recorder(two_link), 0), 4), _drive(Recorder(two_link), 4)
    )


def test_wrapped_controller_closed_loop_matches_unwrapped(two_link: RobotModel) -> None:
    # A zero fault must not change a closed-loop run by a single bit.
    reference = make_reference("paper", 2)

    def run(wrap):
        controller = make_controller("bf-sta", two_link, 1e-3)
        return simulate(wrap(controller), reference, duration=0.2, q0=[0.0, 0.0], progress=False)

    base = run(lambda c: c)
    for wrap in (lambda c: ComputationDelay(c, 0), lambda c: MeasurementNoise(c, 0.0, 0.0)):
        result = run(wrap)
        for name in ("q", "v", "tau", "s", "k1"):
            np.testing.assert_array_equal(getattr(result, name), getattr(base, name), name)
        assert result.meta["controller_params"] == base.meta["controller_params"]


def test_one_sample_delay_in_closed_loop_is_the_shifted_torque(two_link: RobotModel) -> None:
    reference = make_reference("paper", 2)
    controller = make_controller("bf-sta", two_link, 1e-3, delay_compensation=True)
    result = simulate(
        ComputationDelay(controller, 1), reference, duration=0.05, q0=[0.0, 0.0], progress=False
    )
    # Replaying the logged (true, noise-free) states through a fresh controller
    # gives the torques; the plant got each of them one sample late.
    replay = make_controller("bf-sta", two_link, 1e-3, delay_compensation=True)
    replay.reset()
    computed = []
    for k, t in enumerate(result.t):
        q_ref, v_ref, a_ref = reference.sample(float(t))
        computed.append(replay.step(float(t), result.q[k], result.v[k], q_ref, v_ref, a_ref).copy())
    np.testing.assert_array_equal(result.tau[0], 0.0)
    np.testing.assert_array_equal(result.tau[1:], np.array(computed)[:-1])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"sigma_q": -1e-3, "sigma_v": 0.0}, "sigma_q"),
        ({"sigma_q": 0.0, "sigma_v": float("nan")}, "sigma_v"),
        ({"sigma_q": [1e-3, 1e-3, 1e-3], "sigma_v": 0.0}, "sigma_q"),
        ({"sigma_q": "big", "sigma_v": 0.0}, "sigma_q"),
        ({"sigma_q": 0.0, "sigma_v": 0.0, "seed": -1}, "seed"),
        ({"sigma_q": 0.0, "sigma_v": 0.0, "seed": 1.5}, "seed"),
    ],
)
def test_bad_noise_parameters_are_named(two_link: RobotModel, kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=f"^{name}: "):
        MeasurementNoise(Recorder(two_link), **kwargs)


@pytest.mark.parametrize("samples", [-1, 1.0, True, "1"])
def test_bad_delay_is_named(two_link: RobotModel, samples: object) -> None:
    with pytest.raises(ParameterError, match="^samples: "):
        ComputationDelay(Recorder(two_link), samples)  # type: ignore[arg-type]


def test_a_non_controller_is_refused() -> None:
    with pytest.raises(ParameterError, match="^controller: "):
        ComputationDelay(object(), 1)  # type: ignore[arg-type]


def test_the_faults_table_wraps_the_controller_as_the_wrappers_do() -> None:
    # [faults] in a configuration is the same run as wrapping the controller by hand.
    from stsmc_pin.config import Experiment

    tables = {
        "simulation": {"duration": 0.3},
        "faults": {"delay": 1, "sigma_q": 1e-5, "sigma_v": [1e-2, 2e-2], "noise_seed": 4},
    }
    experiment = Experiment.from_dict(tables)
    by_config = experiment.run(progress=False)
    plain = Experiment.from_dict({"simulation": {"duration": 0.3}})
    wrapped = ComputationDelay(MeasurementNoise(plain.controller, 1e-5, [1e-2, 2e-2], seed=4), 1)
    sim = plain.config["simulation"]
    by_hand = simulate(
        wrapped,
        plain.reference,
        duration=sim["duration"],
        plant=plain.plant,
        disturbance=plain.disturbance,
        substeps=sim.get("substeps"),
        plant_tolerance=sim.get("plant_tolerance"),
        q0=sim["initial_q"],
        v0=sim["initial_v"],
        v_max=sim["v_max"],
        progress=False,
    )
    np.testing.assert_array_equal(by_config.tau, by_hand.tau)
    assert np.all(by_config.tau[0] == 0.0)  # nothing computed has arrived yet
    assert Experiment.from_dict({}).config["faults"] == {
        "delay": 0,
        "sigma_q": [0.0, 0.0],
        "sigma_v": [0.0, 0.0],
        "noise_seed": 1,
    }
