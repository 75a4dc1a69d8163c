"""The closed loop: sampling, RK4, disturbance timing, limits, divergence, and the paper's case."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from stsmc_pin.config import run_paper_case
from stsmc_pin.control import make_controller
from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.errors import ParameterError
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.reference import PaperReference, SineReference
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate


class ComputedTorque:
    """A minimal computed-torque PD controller that records its calls."""

    def __init__(self, robot: RobotModel, dt: float, kp: float = 400.0, kd: float = 40.0) -> None:
        self.robot, self.dt, self.kp, self.kd = robot, dt, kp, kd
        self.signals = ControllerSignals.zeros(robot.nv)
        self.times: list[float] = []

    def reset(self) -> None:
        self.times = []

    def step(self, t, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        self.times.append(t)
        a = a_ref - self.kd * (v - v_ref) - self.kp * (q - q_ref)
        return self.robot.rnea(q, v, a).copy()


class Scripted:
    """Returns ``torque(t)``; raises KeyboardInterrupt from ``interrupt_at`` on."""

    def __init__(self, robot, dt, torque, interrupt_at: float = math.inf) -> None:
        self.robot, self.dt, self.torque, self.interrupt_at = robot, dt, torque, interrupt_at
        self.signals = ControllerSignals.zeros(robot.nv)

    def reset(self) -> None:
        pass

    def step(self, t, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        if t >= self.interrupt_at - 1e-12:
            raise KeyboardInterrupt
        return np.asarray(self.torque(t), dtype=float)


class RecordingDisturbance:
    nv = 2
    is_zero = False

    def __init__(self) -> None:
        self.times: list[float] = []

    def __call__(self, t: float) -> np.ndarray:
        self.times.append(t)
        return np.zeros(2)

    def describe(self) -> dict:
        return {"kind": "recording"}


def test_controller_sampled_on_the_grid_and_torque_held(two_link: RobotModel) -> None:
    ctrl = ComputedTorque(two_link, 0.01)
    res = simulate(ctrl, PaperReference(), duration=0.5, q0=[0.0, 1.0], v0=[math.pi, 0.0])
    assert res.completed and res.t.shape == (51,)
    np.testing.assert_allclose(ctrl.times, res.t)
    np.testing.assert_allclose(res.t, np.arange(51) * 0.01, atol=1e-15)
    np.testing.assert_allclose(res.q[0], [0.0, 1.0])
    # Starting on the reference with a perfect model, computed torque tracks it to
    # within the ZOH error O(dt^2 |a'_d|) = 1e-4 * pi^3 ~ 3e-3 rad.
    assert np.max(np.abs(res.e)) < 3e-3
    assert res.meta["samples"] == 51 and res.meta["substeps"] == 1


def test_rk4_is_fourth_order(two_link: RobotModel) -> None:
    # Free motion (zero torque) from a non-equilibrium state: the final-state
    # error of RK4 must shrink ~16x per halving of the step (accept 10-22x).
    def final(substeps: int) -> np.ndarray:
        ctrl = Scripted(two_link, 0.02, lambda t: np.zeros(2))
        res = simulate(ctrl, PaperReference(), duration=1.0, substeps=substeps, q0=[0.3, -0.2])
        return np.concatenate([res.q[-1], res.v[-1]])

    exact = final(64)
    errors = [np.linalg.norm(final(s) - exact) for s in (1, 2, 4)]
    for coarse, fine in zip(errors, errors[1:], strict=False):
        assert 10.0 < coarse / fine < 22.0


def test_disturbance_at_every_rk4_stage(two_link: RobotModel) -> None:
    dist = RecordingDisturbance()
    ctrl = Scripted(two_link, 0.01, lambda t: np.zeros(2))
    simulate(ctrl, PaperReference(), duration=0.02, substeps=2, disturbance=dist)
    h = 0.005
    # Per RK4 step: stage times ts, ts + h/2 (stages 2 and 3 share it), ts + h.
    expected = []
    for ts in (0.0, 0.005, 0.01, 0.015):
        expected += [ts, ts + h / 2, ts + h]
    np.testing.assert_allclose(dist.times, expected, atol=1e-15)


def test_torque_limit_clips_and_counts(two_link: RobotModel) -> None:
    ctrl = Scripted(two_link, 0.01, lambda t: np.array([5.0, -0.5]))
    res = simulate(ctrl, PaperReference(), duration=0.1, torque_limit=[1.0, 1.0])
    np.testing.assert_array_equal(res.tau[:, 0], 1.0)
    np.testing.assert_array_equal(res.tau[:, 1], -0.5)
    assert res.meta["torque_limit_hits"] == [11, 0]
    res = simulate(ctrl, PaperReference(), duration=0.1, torque_limit="urdf")
    assert res.meta["torque_limit"] == two_link.effort_limit.tolist()


def test_divergence_keeps_partial_result_with_time_and_state(
    two_link: RobotModel, tmp_path
) -> None:
    ctrl = Scripted(
        two_link, 0.001, lambda t: np.array([0.0, 0.0]) if t < 0.05 else np.array([1e6, 0.0])
    )
    res = simulate(ctrl, PaperReference(), duration=1.0, v_max=100.0)
    assert res.status == "diverged"
    assert "diverged at t = " in res.message and "v = " in res.message and "v_max" in res.message
    assert 0.05 <= res.t[-1] < 1.0
    assert np.all(np.isfinite(res.q)) and np.all(np.abs(res.v) <= 100.0)
    assert res.meta["samples"] == res.t.shape[0] == res.q.shape[0]
    loaded = Result.load(res.save(tmp_path / "run.npz"))
    assert loaded.status == "diverged" and loaded.message == res.message
    np.testing.assert_array_equal(loaded.q, res.q)


def test_non_finite_torque_stops_the_run(two_link: RobotModel) -> None:
    ctrl = Scripted(two_link, 0.01, lambda t: np.array([0.0, math.nan if t > 0.1 else 0.0]))
    res = simulate(ctrl, PaperReference(), duration=1.0)
    assert res.status == "diverged" and "non-finite torque" in res.message
    assert res.t[-1] == pytest.approx(0.1)  # the sample with the NaN torque is not logged


def test_interrupt_returns_partial_result(two_link: RobotModel) -> None:
    ctrl = Scripted(two_link, 0.01, lambda t: np.zeros(2), interrupt_at=0.2)
    res = simulate(ctrl, PaperReference(), duration=1.0)
    assert res.status == "interrupted" and "interrupted at t = 0.19" in res.message
    assert res.t[-1] == pytest.approx(0.19)


def test_plant_may_differ_and_meta_records_it(two_link: RobotModel) -> None:
    ctrl = ComputedTorque(two_link, 0.01)
    plant = two_link.perturbed(1.2)
    exact = simulate(ctrl, PaperReference(), duration=1.0)
    heavy = simulate(ctrl, PaperReference(), duration=1.0, plant=plant)
    assert heavy.meta["plant_mass_scale"] == pytest.approx([1.2, 1.2])
    assert exact.meta["plant_mass_scale"] == [1.0, 1.0]
    assert np.max(np.abs(heavy.e - exact.e)) > 1e-4  # the heavier plant changes the run
    for key in (
        "controller",
        "rate_hz",
        "substeps",
        "wall_time_s",
        "duration",
        "barrier_clamp_hits",
    ):
        assert key in heavy.meta
    assert exact.meta["q0"] == two_link.home().tolist()  # default start: home


def test_progress_bar_only_when_asked(two_link: RobotModel, monkeypatch) -> None:
    for mode, shown in ((True, True), (False, False), (None, False)):
        stream = io.StringIO()  # not a TTY: the automatic mode stays quiet
        monkeypatch.setattr("sys.stderr", stream)
        simulate(ComputedTorque(two_link, 0.001), PaperReference(), duration=1.1, progress=mode)
        assert ("simulating [" in stream.getvalue()) is shown


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": 0.001}, "duration"),
        ({"duration": 1.0, "substeps": 0}, "substeps"),
        ({"duration": 1.0, "q0": [0.0]}, "q0"),
        ({"duration": 1.0, "torque_limit": "max"}, "torque_limit"),
        ({"duration": 1.0, "torque_limit": [1.0, -1.0]}, "torque_limit"),
        ({"duration": 1.0, "v_max": 0.0}, "v_max"),
    ],
)
def test_bad_arguments(two_link: RobotModel, kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        simulate(ComputedTorque(two_link, 0.01), PaperReference(), **kwargs)


def test_reference_size_must_match(two_link: RobotModel) -> None:
    with pytest.raises(ParameterError, match="joint counts"):
        simulate(ComputedTorque(two_link, 0.01), SineReference(0.1, 1.0, nv=3), duration=1.0)


def test_controller_output_of_the_wrong_size_is_named(two_link: RobotModel) -> None:
    three = Scripted(two_link, 0.01, lambda t: np.zeros(3))
    with pytest.raises(ParameterError, match=r"controller: .* shape \(2,\), got tau \(3,\)"):
        simulate(three, PaperReference(), duration=0.05)
    short_s = Scripted(two_link, 0.01, lambda t: np.zeros(2))
    short_s.signals.s = np.zeros(1)
    with pytest.raises(ParameterError, match=r"s \(1,\)"):
        simulate(short_s, PaperReference(), duration=0.05)


# ---------------------------------------------------------------- the paper's case
# 2 s runs: the transient is over by 0.3 s, and the RMS window [1, 2] s holds a
# full period of the 0.5 Hz reference.


@pytest.fixture(scope="module")
def paper_runs() -> dict[str, dict]:
    runs = {
        "implicit 1k": ("bf-sta", 1000.0, "implicit", 1.0),
        "explicit 10k": ("bf-sta", 10000.0, "explicit", 1.0),
        "explicit 1k": ("bf-sta", 1000.0, "explicit", 1.0),
        "implicit 1k heavy": ("bf-sta", 1000.0, "implicit", 1.2),
    }
    out = {}
    for name, (kind, rate, disc, scale) in runs.items():
        result = run_paper_case(kind, rate, disc, duration=2.0, mass_scale=scale)
        out[name] = {"result": result, "metrics": compute_metrics(result)}
    return out


@pytest.mark.parametrize("name", ["implicit 1k", "explicit 10k"])
def test_paper_case_converges_like_the_paper(paper_runs: dict, name: str) -> None:
    m = paper_runs[name]["metrics"]
    assert m["status"] == "completed"
    e1, e2 = m["settle_time"]["0.01"]
    # "About 0.08 s / 0.21 s": measured 0.077 s and 0.213-0.214 s; the margins
    # (~10 % and ~5 %) allow small changes of integrator or gains, not a slower law.
    assert e1 is not None and e1 <= 0.085
    assert e2 is not None and e2 <= 0.22
    assert max(m["rms_error"]) < 1e-4


def test_explicit_10khz_chatters_100x_the_implicit_1khz(paper_runs: dict) -> None:
    implicit = paper_runs["implicit 1k"]["metrics"]["chattering"]
    explicit = paper_runs["explicit 10k"]["metrics"]["chattering"]
    for c_imp, c_exp in zip(implicit, explicit, strict=True):
        assert c_imp is not None and c_exp is not None
        assert 100.0 * c_imp <= c_exp


def test_explicit_1khz_fails_and_says_so(paper_runs: dict) -> None:
    res = paper_runs["explicit 1k"]["result"]
    m = paper_runs["explicit 1k"]["metrics"]
    never_settles = any(s is None for s in m["settle_time"]["0.01"])
    assert res.status == "diverged" or never_settles
    if res.status == "diverged":
        assert res.message.startswith("diverged at t = ")


def test_heavier_plant_still_converges(paper_runs: dict) -> None:
    m = paper_runs["implicit 1k heavy"]["metrics"]
    assert m["status"] == "completed"
    assert all(s is not None and s < 0.3 for s in m["settle_time"]["0.01"])
    assert max(m["rms_error"]) < 1e-4  # measured 4.4e-5 (the inner loop's O(h) residual)
    assert m["settle_time"]["0.001"] != [None, None]


def test_panda_sine_with_heavier_plant_converges(panda: RobotModel) -> None:
    ctrl = make_controller("bf-sta", panda, 1e-3)
    ref = SineReference(amplitude=0.3, frequency=0.5, offset=panda.home())
    res = simulate(ctrl, ref, duration=1.5, plant=panda.perturbed(1.2), q0=panda.home() + 0.05)
    m = compute_metrics(res)
    assert res.completed
    assert all(s is not None and s < 0.3 for s in m["settle_time"]["0.001"])
    assert max(m["rms_error"]) < 1e-3  # measured ~1e-4 on the worst joint
