"""Actuator limits inside the controller (control/limits.py, docs/theory.md section 5b).

The checks are written from outside: the torque box, the acceleration the
clipped torque gives on the model (numpy's solve), the scaling factor found
by bisection, and the behaviour of a loop integrated here with Pinocchio's
ABA, not by the package's simulator.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stsmc_pin.cli import main
from stsmc_pin.config import ConfigError, Experiment
from stsmc_pin.control import make_controller
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.reference import PaperReference
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate

DT = 1e-3
STA_KINDS = [
    ("bf-sta", "explicit"),
    ("bf-sta", "implicit"),
    ("bf-sta", "implicit-dc"),
    ("fixed-sta", "implicit"),
]


@pytest.mark.parametrize(("kind", "disc"), STA_KINDS)
def test_no_active_limit_gives_bit_identical_torques(
    two_link: RobotModel, kind: str, disc: str
) -> None:
    # The paper's case: a limit that never binds changes no bit of the run.
    runs = []
    for tau_max in (None, [1e12, 1e12]):
        ctrl = make_controller(kind, two_link, DT, discretization=disc, tau_max=tau_max)
        runs.append(simulate(ctrl, PaperReference(), duration=0.6, v_max=50.0))
    free, limited = runs
    assert np.max(np.abs(free.tau)) < 1e12  # the limit was never active
    for name in ("tau", "q", "v", "s", "k1", "k2"):
        assert np.array_equal(getattr(free, name), getattr(limited, name)), name


def _lambda_by_bisection(tau: np.ndarray, nle: np.ndarray, tau_max: np.ndarray) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.all(np.abs(nle + mid * (tau - nle)) <= tau_max):
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize(("kind", "disc"), STA_KINDS)
def test_saturated_step_is_feasible_scaled_and_its_rate_is_what_the_model_gives(
    ur5: RobotModel, kind: str, disc: str
) -> None:
    # At rest at home with the reference moving: the request exceeds the URDF limits.
    q, v = ur5.home(), np.zeros(6)
    q_ref, v_ref, a_ref = q.copy(), np.full(6, 0.94), np.zeros(6)
    free = make_controller(kind, ur5, DT, discretization=disc)
    limited = make_controller(kind, ur5, DT, discretization=disc, tau_max="urdf")
    tau_req = free.step(0.0, q, v, q_ref, v_ref, a_ref).copy()
    tau = limited.step(0.0, q, v, q_ref, v_ref, a_ref).copy()
    tau_max = ur5.effort_limit
    assert np.any(np.abs(tau_req) > tau_max)
    assert np.all(np.abs(tau) <= tau_max)
    M, nle = ur5.mass_matrix(q), ur5.nle(q, v)
    lam = _lambda_by_bisection(tau_req, nle, tau_max)
    np.testing.assert_allclose(tau, nle + lam * (tau_req - nle), rtol=1e-9, atol=1e-9)
    assert np.any(np.isclose(np.abs(tau), tau_max, rtol=1e-12))
    assert np.array_equal(limited.signals.saturated, np.isclose(np.abs(tau), tau_max, rtol=1e-12))
    # The applied rate (terminal surface: a = a_ref + a_eq + u) is the clipped torque's.
    a_free = np.linalg.solve(M, tau_req - nle)
    a_sat = np.linalg.solve(M, tau - nle)
    np.testing.assert_allclose(limited.signals.u - free.signals.u, a_sat - a_free, atol=1e-8)
    # Conditioning: from w0 = 0 the integral moves toward the applied rate by at most h k2.
    step = DT * limited.signals.k2
    np.testing.assert_allclose(
        limited.signals.w, np.clip(limited.signals.u, -step, step), rtol=1e-12, atol=0.0
    )


def test_ct_pd_clips(ur5: RobotModel) -> None:
    q, v = ur5.home(), np.zeros(6)
    free = make_controller("ct-pd", ur5, DT)
    limited = make_controller("ct-pd", ur5, DT, tau_max="urdf")
    args = (0.0, q, v, q + 0.5, np.zeros(6), np.zeros(6))
    tau_req = free.step(*args).copy()
    tau = limited.step(*args)
    np.testing.assert_array_equal(tau, np.clip(tau_req, -ur5.effort_limit, ur5.effort_limit))
    assert list(limited.signals.saturation_count) == list(np.abs(tau_req) > ur5.effort_limit)


LIMIT = np.array([150.0, 20.0])  # above the arm's gravity torque (108, 9.8 N m)


def _pendulum_loop(
    two_link: RobotModel, tau_max: np.ndarray | None, steps: int
) -> dict[str, np.ndarray]:
    """The 2-link arm asked to track a reference far faster than :data:`LIMIT` allows.

    Integrated here: semi-implicit Euler on Pinocchio's ABA, 10 sub-steps, the
    plant clipping the torque at :data:`LIMIT` whatever the controller knows.
    """
    assert np.all(np.abs(two_link.gravity(np.zeros(2))) < LIMIT)
    ctrl = make_controller("bf-sta", two_link, DT, tau_max=tau_max)
    model, data = two_link.model, two_link.data
    q, v = np.zeros(2), np.zeros(2)
    log: dict[str, list[np.ndarray]] = {
        "w": [], "k1": [], "k2": [], "sat": [], "v": [], "e": []
    }  # fmt: skip
    w_ref = 2.0 * np.pi * 2.0
    for k in range(steps):
        t = k * DT
        fast = k < steps // 2  # then hold at 0, where the arm can go
        q_ref = np.full(2, np.sin(w_ref * t) if fast else 0.0)
        v_ref = np.full(2, w_ref * np.cos(w_ref * t) if fast else 0.0)
        a_ref = np.full(2, -(w_ref**2) * np.sin(w_ref * t) if fast else 0.0)
        tau = np.clip(ctrl.step(t, q, v, q_ref, v_ref, a_ref), -LIMIT, LIMIT)
        for _ in range(10):
            a = pin.aba(model, data, q, v, tau)
            v = v + 0.1 * DT * a
            q = q + 0.1 * DT * v
        log["w"].append(ctrl.signals.w.copy())
        log["k1"].append(ctrl.signals.k1.copy())
        log["k2"].append(ctrl.signals.k2.copy())
        log["sat"].append(ctrl.signals.saturated.copy())
        log["v"].append(v.copy())
        log["e"].append(q - q_ref)
    return {k: np.array(x) for k, x in log.items()}


def test_no_windup_while_saturated(two_link: RobotModel) -> None:
    # 1 rad at 2 Hz needs about 160 rad/s^2: far beyond LIMIT on this arm.
    steps = 4000
    cond = _pendulum_loop(two_link, LIMIT, steps)
    blind = _pendulum_loop(two_link, None, steps)  # today's law behind a clipping plant
    sat = cond["sat"].any(axis=1)
    assert sat.mean() > 0.3  # saturated much of the time
    # Gains held while the torque was limited at the previous sample.
    held = np.nonzero(sat[:-1])[0] + 1
    assert np.array_equal(cond["k1"][held], cond["k1"][held - 1])
    assert np.array_equal(cond["k2"][held], cond["k2"][held - 1])
    # The ramp clock stops while held: the gains stay below the ramp at the unheld time.
    t_free = DT * (np.arange(steps) - np.cumsum(np.r_[False, sat[:-1]]))
    assert np.all(cond["k1"] <= 7000.0 * t_free[:, None] + 1.0 + 1e-9)
    # Bounded gains, below the unconditioned law's.
    assert np.max(cond["k1"]) < 0.5 * np.max(blind["k1"])
    # No windup: once the reference is one the arm can follow, the conditioned law
    # settles (its integral was not charged by the saturation), the blind one not.
    end = slice(steps - 200, steps)
    assert np.max(np.abs(cond["e"][end])) < 1e-3
    assert np.max(np.abs(cond["w"][end])) < 50.0  # about the gravity error it holds
    assert np.max(np.abs(blind["e"][end])) > 10 * np.max(np.abs(cond["e"][end]))


def test_reset_t0_and_warm_up(ur5: RobotModel) -> None:
    ctrl = make_controller("bf-sta", ur5, DT, tau_max="urdf")
    q, z = ur5.home(), np.zeros(6)
    ctrl.warm_up()
    assert np.all(ctrl.signals.w == 0.0) and np.all(ctrl.signals.k1 == 0.0)
    # Any clock: the ramp runs on the time since the first step after a reset ...
    ctrl.step(1e6 + 0.2, q, z, q + 1e-3, z, z)
    np.testing.assert_allclose(ctrl.signals.k1, 1.0)
    ctrl.step(1e6 + 0.3, q, z, q + 1e-3, z, z)
    np.testing.assert_allclose(ctrl.signals.k1, 7000.0 * 0.1 + 1.0, rtol=1e-9)
    # ... or since the t0 given to reset.
    ctrl.reset(t0=1e6)
    ctrl.step(1e6 + 0.01, q, z, q + 1e-3, z, z)
    np.testing.assert_allclose(ctrl.signals.k1, 7000.0 * 0.01 + 1.0, rtol=1e-6)
    # The returned torque is the controller's own buffer, overwritten by the next step.
    first = ctrl.step(1e6 + 0.02, q, z, q + 1e-3, z, z)
    second = ctrl.step(1e6 + 0.03, q, z, q, z, z)
    assert first is second


@pytest.mark.parametrize("value", [0.0, -3.0, [1.0, 2.0], float("nan"), float("inf"), "max"])
def test_bad_tau_max_names_the_parameter(ur5: RobotModel, value: object) -> None:
    with pytest.raises(Exception, match="^tau_max: "):
        make_controller("bf-sta", ur5, DT, tau_max=value)


@pytest.mark.parametrize("value", [0.0, -3.0, [1.0, 2.0]])
def test_bad_torque_limit_in_a_config_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: object
) -> None:
    with pytest.raises(ConfigError, match="^simulation.torque_limit: "):
        Experiment.from_dict({"robot": {"example": "ur5"}, "simulation": {"torque_limit": value}})
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f'[robot]\nexample = "ur5"\n[simulation]\ntorque_limit = {value!r}\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "simulation.torque_limit" in err[0]


def test_arm_that_cannot_hold_itself_ends_limit_exceeded_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], ur5: RobotModel
) -> None:
    # 5 N m everywhere: far below the gravity torque of the UR5's shoulder at home.
    assert abs(ur5.nle(ur5.home(), np.zeros(6))[1]) > 5.0
    cfg = tmp_path / "weak.toml"
    cfg.write_text(
        '[robot]\nexample = "ur5"\n[reference]\nkind = "sine"\n'
        "[simulation]\nduration = 2.0\ntorque_limit = 5.0\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-figures", "--no-replay"]) == 1
    err = capsys.readouterr().err
    assert "limit_exceeded at t = " in err and "beyond its URDF limit" in err
    from stsmc_pin.result import Result

    run = Result.load(out / "run.npz")
    assert run.status == "limit_exceeded" and run.t[-1] < 2.0
    # The logged last sample is the first outside the limits.
    v_lim = ur5.velocity_limit
    lo, hi = ur5.lower_position_limit, ur5.upper_position_limit
    last_bad = np.any(np.abs(run.v[-1]) > v_lim) or np.any((run.q[-1] < lo) | (run.q[-1] > hi))
    inside = np.all(np.abs(run.v[:-1]) <= v_lim) and np.all((run.q[:-1] >= lo) & (run.q[:-1] <= hi))
    assert last_bad and inside
    m = compute_metrics(run)
    assert max(m["peak_velocity_ratio"]) > 1.0 or run.message.count("position")


def test_limit_metrics_and_the_summary_names_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], ur5: RobotModel
) -> None:
    base = {
        "robot": {"example": "ur5"},
        "plant": {"mass_scale": 1.2},
        # no blend: the reference moves at t = 0 while the arm is at rest
        "reference": {"kind": "sine", "blend": 0},
        "simulation": {"duration": 0.3},
    }
    run = Experiment.from_dict(base).run(progress=False)
    m = compute_metrics(run)
    np.testing.assert_allclose(
        m["peak_torque_ratio"], np.max(np.abs(run.tau), axis=0) / ur5.effort_limit
    )
    np.testing.assert_allclose(
        m["peak_velocity_ratio"], np.max(np.abs(run.v), axis=0) / ur5.velocity_limit
    )
    assert m["saturation_fraction"] == [0.0] * 6
    assert max(m["peak_torque_ratio"]) > 1.0  # the unlimited start asks for too much
    limited = Experiment.from_dict(
        {**base, "simulation": {"duration": 0.3, "torque_limit": "urdf"}}
    ).run(progress=False)
    ml = compute_metrics(limited)
    at = np.isclose(np.abs(limited.tau), ur5.effort_limit, rtol=1e-12)
    np.testing.assert_allclose(ml["saturation_fraction"], at.mean(axis=0))
    assert 0.0 < max(ml["saturation_fraction"]) < 1.0
    assert max(ml["peak_torque_ratio"]) <= 1.0
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[robot]\nexample = "ur5"\n[plant]\nmass_scale = 1.2\n[reference]\nkind = "sine"\n'
        "blend = 0\n[simulation]\nduration = 0.3\n"
    )
    assert main(["run", str(cfg), "--out", str(tmp_path / "o"), "--no-figures", "--no-replay"]) == 0
    err = capsys.readouterr().err
    assert "above the URDF effort limits" in err and 'torque_limit = "urdf"' in err
