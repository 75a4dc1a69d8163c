"""The sliding-mode STA controllers in closed loop with the exact robot model."""

from __future__ import annotations

import independent as ind
import numpy as np
import pytest

from stsmc_pin.control import (
    DEFAULT_DISCRETIZATION,
    BfStaController,
    make_controller,
    preset_params,
)
from stsmc_pin.robot import RobotModel

DT = 1e-3


def _reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's reference q_ref = [sin(pi t), cos(pi t)] and its derivatives."""
    c, s = np.cos(np.pi * t), np.sin(np.pi * t)
    return np.array([s, c]), np.pi * np.array([c, -s]), -(np.pi**2) * np.array([s, c])


def _rk4(robot: RobotModel, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float):
    """One RK4 step of the plant with the torque held."""

    def f(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return v, robot.aba(q, v, tau).copy()

    a1 = f(q, v)
    a2 = f(q + 0.5 * h * a1[0], v + 0.5 * h * a1[1])
    a3 = f(q + 0.5 * h * a2[0], v + 0.5 * h * a2[1])
    a4 = f(q + h * a3[0], v + h * a3[1])
    q = q + h / 6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
    v = v + h / 6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
    return q, v


def _sig(x: np.ndarray, p: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** p


BETA = np.array([17.0, 20.0])


def _s_terminal(q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    q_ref, v_ref, _ = _reference(t)
    return v - v_ref + BETA * _sig(q - q_ref, 0.9)


def _s_nonsingular(q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    q_ref, v_ref, _ = _reference(t)
    return q - q_ref + _sig(v - v_ref, 5.0 / 3.0) / BETA


@pytest.mark.parametrize(
    ("kind", "surface", "discretization", "delay"),
    [
        ("bf-sta", "terminal", "explicit", False),
        ("bf-sta", "terminal", "implicit", False),
        ("bf-sta", "terminal", "implicit-dc", False),
        ("bf-sta", "terminal", "implicit-dc", True),
        ("fixed-sta", "terminal", "implicit", False),
        ("bf-sta", "nonsingular", "implicit", False),
    ],
)
def test_ds_dt_equals_u_on_the_exact_two_link_model(
    two_link: RobotModel, kind: str, surface: str, discretization: str, delay: bool
) -> None:
    """Along a simulated trajectory (exact model, no disturbance), ds/dt = u at each sample.

    ds/dt is measured by forward differences of s from each sample, with the
    sample's torque held, and Richardson-extrapolated (error O(dl^2)).
    """
    plant = two_link.copy()
    ctrl = make_controller(
        kind,
        two_link,
        DT,
        discretization=discretization,
        surface=surface,
        delay_compensation=delay,
    )
    s_of = _s_terminal if surface == "terminal" else _s_nonsingular
    q, v = np.array([0.3, -0.4]), np.array([0.5, -0.2])
    dl = 2e-6
    checked = 0
    for k in range(60):
        t = k * DT
        tau = ctrl.step(t, q, v, *_reference(t)).copy()
        s, u = ctrl.signals.s.copy(), ctrl.signals.u.copy()
        np.testing.assert_allclose(s, s_of(q, v, t), rtol=1e-12, atol=1e-12)
        q_ref, v_ref, _ = _reference(t)
        # The guards (e_min, de_min) make ds/dt differ from u by design: skip those samples.
        if surface == "terminal" and np.any(np.abs(q - q_ref) < 1e-6):
            continue
        if surface == "nonsingular" and np.any(np.abs(v - v_ref) < 1e-3):
            continue
        rates = []
        for h in (dl, dl / 2):
            q2, v2 = _rk4(plant, q, v, tau, h)
            rates.append((s_of(q2, v2, t + h) - s) / h)
        ds_dt = 2 * rates[1] - rates[0]
        assert np.all(np.abs(ds_dt - u) <= 1e-5 * np.maximum(1.0, np.abs(u))), (k, ds_dt, u)
        checked += 1
        for _ in range(10):
            q, v = _rk4(plant, q, v, tau, DT / 10)
    assert checked >= 50


def test_tau_finite_at_zero_error_with_nonzero_rate(two_link: RobotModel) -> None:
    q_ref, v_ref, a_ref = _reference(0.3)
    for surface in ("terminal", "nonsingular"):
        for discretization in ("explicit", "implicit", "implicit-dc"):
            ctrl = make_controller(
                "bf-sta", two_link, DT, discretization=discretization, surface=surface
            )
            # e = 0 exactly with de != 0 (the singular term), then de = 0 exactly with e != 0,
            # then both zero.
            for q, v in ((q_ref, v_ref + 0.7), (q_ref + 0.2, v_ref), (q_ref, v_ref)):
                tau = ctrl.step(0.3, q.copy(), v.copy(), q_ref, v_ref, a_ref)
                assert np.all(np.isfinite(tau)), (surface, discretization, q, v)
                assert np.all(np.isfinite(ctrl.signals.u))


def test_e_min_bounds_the_singular_term(two_link: RobotModel) -> None:
    """At e = 0 the equivalent acceleration is beta alpha e_min^(alpha-1) de, not inf."""
    ctrl = make_controller("bf-sta", two_link, DT, e_min=1e-4)
    q_ref, v_ref, a_ref = np.zeros(2), np.zeros(2), np.zeros(2)
    v = np.array([1e-3, 0.0])
    tau = ctrl.step(0.0, q_ref, v, q_ref, v_ref, a_ref).copy()
    # tau = M (a_ref + a_eq + u) + nle: recover a_eq from the torque.
    a = np.linalg.solve(two_link.mass_matrix(q_ref), tau - two_link.nle(q_ref, v))
    a_eq = a - a_ref - ctrl.signals.u
    np.testing.assert_allclose(a_eq, [-17.0 * 0.9 * 1e-4 ** (0.9 - 1) * 1e-3, 0.0], atol=1e-12)


def test_reset_replays_the_same_torques(two_link: RobotModel) -> None:
    ctrl = make_controller("bf-sta", two_link, DT, discretization="implicit-dc", mode="event")

    def run() -> np.ndarray:
        zero = np.zeros(2)
        out = []
        for k in range(30):
            # An error passing near the surface (|s| < eps / 2), so "event" switches.
            q, v = np.array([1e-3, -2e-3]) * (1 + 0.1 * k), np.array([0.01, 0.02])
            out.append(ctrl.step(k * DT, q, v, zero, zero, zero).copy())
        return np.array(out)

    first = run()
    assert ctrl.signals.switched.any() and np.any(ctrl.signals.w != 0)
    ctrl.reset()
    assert not ctrl.signals.switched.any() and not np.any(ctrl.signals.w)
    np.testing.assert_array_equal(run(), first)


def test_implicit_dc_and_delay_compensation_start_the_step_as_specified(
    two_link: RobotModel,
) -> None:
    """With delay compensation the step starts from s_k + h (u_(k-1) + d_k),
    d_k = (s_k - s_(k-1)) / h - u_(k-2); the gains are fixed here."""
    ctrl = make_controller(
        "fixed-sta", two_link, DT, discretization="implicit-dc", delay_compensation=True
    )
    k1, k2 = ctrl.signals.k1.copy(), ctrl.signals.k2.copy()  # constant gains
    states = [np.array([0.1, 0.8]), np.array([0.12, 0.81]), np.array([0.13, 0.83])]
    zero = np.zeros(2)
    s_hist, u_hist, w = [], [zero], zero
    for k, q in enumerate(states):
        ctrl.step(k * DT, q, zero, zero, zero, zero)
        s = ctrl.signals.s.copy()
        d = zero if k == 0 else (s - s_hist[-1]) / DT - u_hist[-2]
        start = s + DT * (u_hist[-1] + d)
        _, u, w, _ = ind.implicit_step(start, w, DT, k1, k2, d)  # written from docs/theory.md
        np.testing.assert_allclose(ctrl.signals.u, u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ctrl.signals.w, w, rtol=1e-12, atol=1e-12)
        s_hist.append(s)
        u_hist.append(u)


class _CountingRobot:
    """Wraps a RobotModel and counts the dynamics calls."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.nv = robot.nv
        self.calls: dict[str, int] = {}

    def __getattr__(self, name: str):
        attr = getattr(self.robot, name)

        def counted(*args: np.ndarray) -> np.ndarray:
            self.calls[name] = self.calls.get(name, 0) + 1
            return attr(*args)

        return counted


@pytest.mark.parametrize("kind", ["bf-sta", "fixed-sta", "ct-pd"])
def test_one_mass_matrix_and_one_nle_call_per_step(panda: RobotModel, kind: str) -> None:
    robot = _CountingRobot(panda)
    ctrl = make_controller(kind, robot, DT)  # type: ignore[arg-type]
    q = panda.home()
    tau = ctrl.step(0.0, q, np.zeros(7), q + 0.01, np.zeros(7), np.zeros(7))
    assert robot.calls == {"mass_matrix": 1, "nle": 1}
    assert tau.shape == (7,) and np.all(np.isfinite(tau))


def test_paper_preset_broadcasts_on_a_seven_joint_arm(panda: RobotModel) -> None:
    params = preset_params("bf-sta", "paper", 7)
    assert params.surface.beta == (17.0, *([20.0] * 6))
    assert params.discretization == DEFAULT_DISCRETIZATION
    ctrl = BfStaController(panda, DT, params)
    ctrl.reset(t0=0.0)  # the ramp runs on t - t0
    q = panda.home()
    ctrl.step(0.2, q, np.zeros(7), q + 0.05, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(ctrl.signals.k1, 7000.0 * 0.2 + 1.0)
    np.testing.assert_allclose(ctrl.signals.k2, 500.0 * 0.2 + 5.0)


def test_signals_are_updated_in_place(two_link: RobotModel) -> None:
    ctrl = make_controller("bf-sta", two_link, DT)
    signals, s_buf = ctrl.signals, ctrl.signals.s
    ctrl.step(0.0, np.array([0.2, 0.0]), np.zeros(2), *_reference(0.0))
    assert ctrl.signals is signals and ctrl.signals.s is s_buf
    np.testing.assert_allclose(s_buf, _s_terminal(np.array([0.2, 0.0]), np.zeros(2), 0.0))


@pytest.mark.parametrize("kind", ["bf-sta", "ct-pd"])
def test_step_takes_the_former_reference_keywords(two_link: RobotModel, kind: str) -> None:
    """``q_d``, ``v_d``, ``a_d`` still name the reference, with a warning."""
    q, v = np.array([0.3, -0.2]), np.array([0.5, 1.0])
    q_ref, v_ref, a_ref = _reference(0.1)
    new = make_controller(kind, two_link, DT)
    tau_new = new.step(0.0, q, v, q_ref=q_ref, v_ref=v_ref, a_ref=a_ref).copy()
    old = make_controller(kind, two_link, DT)
    with pytest.warns(DeprecationWarning, match="q_d is now q_ref, v_d is now v_ref"):
        tau_old = old.step(0.0, q, v, q_d=q_ref, v_d=v_ref, a_d=a_ref).copy()
    np.testing.assert_array_equal(tau_old, tau_new)
    assert np.any(tau_new != 0.0)
    with pytest.raises(TypeError, match="q_ref and its old name q_d"):
        old.step(0.0, q, v, q_ref, v_ref, a_ref, q_d=q_ref)
    with pytest.raises(TypeError, match="unexpected keyword argument 'qd'"):
        old.step(0.0, q, v, q_ref, v_ref, a_ref, qd=q_ref)
