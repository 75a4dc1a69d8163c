"""The plant's integrators against an independent model: point masses, scipy's solve_ivp.

The paper's arm is two point masses at the tips of massless links; here its
equations of motion are written afresh from the masses' positions
(``M = sum m J^T J``, bias ``sum m J^T (dJ/dt v) + gravity``), not from the
package or its URDF, and integrated by ``scipy.integrate.solve_ivp`` at a
tight tolerance with the torque held over each control period.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import RK23, RK45, solve_ivp

from stsmc_pin.cli import DEMO_VARIANTS
from stsmc_pin.config import DEFAULT_PLANT_TOLERANCE, Experiment, paper_case_config
from stsmc_pin.control import make_controller
from stsmc_pin.disturbance import PAPER_HOLD_TIME, make_disturbance
from stsmc_pin.errors import ConfigError, ParameterError
from stsmc_pin.integrators import (
    BOGACKI_SHAMPINE_32,
    DORMAND_PRINCE_54,
    RK4,
    AdaptiveRK,
    FixedStepRK,
    RungeKutta,
)
from stsmc_pin.metrics import comparison_table, compute_metrics
from stsmc_pin.reference import SineReference
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate

M1, M2, R1, R2, G = 10.0, 1.0, 1.0, 1.0, 9.8  # the paper's arm [kg, m, m/s^2]
DT = 1e-3
TIGHT = dict(method="DOP853", rtol=1e-13, atol=1e-13)


def point_mass_acceleration(q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``a = M^-1 (u - bias)`` of two point masses in the vertical x-z plane.

    Mass 1 at ``R1 (cos q1, sin q1)``, mass 2 ``R2 (cos(q1 + q2), sin(q1 + q2))``
    further; gravity along -z.
    """
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c12, s12 = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])
    J1 = np.array([[-R1 * s1, 0.0], [R1 * c1, 0.0]])
    J2 = J1 + np.array([[-R2 * s12, -R2 * s12], [R2 * c12, R2 * c12]])
    # dJ/dt v: the centripetal accelerations of the masses.
    w1, w12 = v[0], v[0] + v[1]
    d1 = -R1 * w1**2 * np.array([c1, s1])
    d2 = d1 - R2 * w12**2 * np.array([c12, s12])
    M = M1 * J1.T @ J1 + M2 * J2.T @ J2
    bias = M1 * J1.T @ d1 + M2 * J2.T @ d2 + G * (M1 * J1[1] + M2 * J2[1])
    return np.linalg.solve(M, u - bias)


def _solve_period(
    x: np.ndarray, t0: float, t1: float, tau: np.ndarray, disturbance: Any = None
) -> np.ndarray:
    """The closed form over one period with ``tau`` held (plus ``disturbance(t)``), by solve_ivp."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        u = tau if disturbance is None else tau + disturbance(t)
        return np.concatenate([y[2:], point_mass_acceleration(y[:2], y[2:], u)])

    sol = solve_ivp(rhs, (t0, t1), x, **TIGHT)
    assert sol.success
    return sol.y[:, -1]


def _pinocchio_fd(robot: RobotModel) -> Any:
    return lambda q, v, u: robot.aba(q, v, u).copy()


def _counted(fd: Any, calls: list[int]) -> Any:
    """``fd`` that appends to ``calls`` at each call."""

    def counted(q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        calls.append(1)
        return fd(q, v, u)

    return counted


def test_the_point_masses_are_the_packaged_arm(two_link: RobotModel) -> None:
    """The written-afresh model is the arm the package simulates (to its 1e-12 tip inertias)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, u = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-50, 50, 2)
        np.testing.assert_allclose(
            two_link.aba(q, v, u), point_mass_acceleration(q, v, u), rtol=1e-9, atol=1e-9
        )


def test_adaptive_plant_equals_solve_ivp_on_the_closed_form(two_link: RobotModel) -> None:
    """A closed-loop run at the default tolerance, its torques replayed held into solve_ivp."""
    disturbance = make_disturbance("sine", 2, amplitude=[3.0, 1.0], frequency=7.0)
    result = simulate(
        make_controller("bf-sta", two_link, DT),
        SineReference(0.5, 1.0, phase=[0.0, math.pi / 2]),
        duration=0.5,
        disturbance=disturbance,
        plant_tolerance=DEFAULT_PLANT_TOLERANCE,
        progress=False,
    )
    assert result.completed and result.meta["integrator"] == "dp54"
    x = np.concatenate([result.q[0], result.v[0]])
    worst = 0.0
    for k in range(result.t.shape[0] - 1):
        x = _solve_period(x, k * DT, (k + 1) * DT, result.tau[k], lambda t: disturbance(t).copy())
        worst = max(worst, float(np.max(np.abs(x[:2] - result.q[k + 1]))))
    assert np.ptp(result.q[:, 1]) > 0.5  # the arm moved
    assert worst < 1e-9


def _stiff_torques(n: int) -> np.ndarray:
    """Large torques of alternating sign each sample, as a high-gain law's chattering gives."""
    rng = np.random.default_rng(7)
    return rng.uniform(300.0, 600.0, (n, 2)) * np.where(np.arange(n) % 2, 1.0, -1.0)[:, None]


@pytest.mark.parametrize("tableau", [DORMAND_PRINCE_54, BOGACKI_SHAMPINE_32], ids=["dp54", "bs32"])
def test_tolerance_honoured_on_a_stiff_case(two_link: RobotModel, tableau: Any) -> None:
    """Each period's error is within the tolerance per step taken; fixed RK4 misses it by far."""
    tol = 1e-8
    disturbance = make_disturbance("sine", 2, amplitude=40.0, frequency=150.0)
    x0 = np.array([0.3, -0.4, 12.0, -15.0])  # fast: the Coriolis terms turn quickly
    torques = _stiff_torques(20)
    integrators: dict[str, RungeKutta] = {
        "adaptive": AdaptiveRK(tol, tableau),
        "rk4": FixedStepRK(),
    }
    errors: dict[str, list[float]] = {name: [] for name in integrators}
    steps = []
    for name, integrator in integrators.items():
        integrator.reset(_pinocchio_fd(two_link), x0, disturbance)
        for k, tau in enumerate(torques):
            start, before = integrator.x.copy(), integrator.steps
            assert integrator.period(k * DT, (k + 1) * DT, tau) == 0
            exact = _solve_period(start, k * DT, (k + 1) * DT, tau, lambda t: disturbance(t).copy())
            errors[name].append(float(np.max(np.abs(integrator.x - exact))))
            if name == "adaptive":
                steps.append(integrator.steps - before)
    assert min(steps) >= 2  # the case is stiff enough to need several steps per period
    assert all(e <= tol * n for e, n in zip(errors["adaptive"], steps, strict=True))
    assert min(errors["rk4"]) > 100 * tol
    assert integrators["adaptive"].aba_calls > 20 * tableau.stages


def _plain_adaptive_period(
    fd: Any,
    x: np.ndarray,
    span: float,
    tau: np.ndarray,
    tol: float,
    dt: float,
    pair: Any,
    raw: bool = False,
) -> tuple[np.ndarray, float, int, int, float]:
    """One control period of an embedded pair with the step rule of :class:`AdaptiveRK`'s docstring.

    Written afresh on scipy's coefficients (``pair`` is ``RK45`` or ``RK23``):
    accept when the largest ``|dt_step E.k|`` is at most ``tol`` (or the step
    is down to 1e-9 of the period), propose ``0.9 err^(-1/order)`` times the
    step (between 0.2x and 5x), shorten the step that would pass the sample
    (within 1e-12 of it counts as reaching it) and keep the longer proposal
    for the next period; the last stage's derivative starts the next step.

    Returns:
        The state at the end of the period, the step proposed for the next,
        the steps accepted, the calls of ``fd`` and the first step's error
        estimate (with ``raw``, the period stops after that first step).
    """
    nv, s = x.shape[0] // 2, len(pair.B)
    expo, dt_min = -1.0 / (pair.error_estimator_order + 1), 1e-9 * span

    def f(y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[nv:], fd(y[:nv], y[nv:], tau)])

    t, dt, k0 = 0.0, min(dt, span), None
    accepted = calls = 0
    while True:
        proposed, remaining = dt, span - t
        last = dt >= remaining * (1.0 - 1e-12)
        h = remaining if last else dt
        k = np.zeros((s + 1, x.shape[0]))
        k[0] = f(x) if k0 is None else k0
        calls += k0 is None
        for i in range(1, s):
            k[i] = f(x + h * sum(pair.A[i, j] * k[j] for j in range(i)))
        x_new = x + h * sum(pair.B[j] * k[j] for j in range(s))
        k[s] = f(x_new)
        calls += s
        err = float(np.max(np.abs(h * sum(pair.E[j] * k[j] for j in range(s + 1)))))
        if raw:
            return x_new, dt, 1, calls, err
        err /= tol
        if err <= 1.0 or h <= dt_min:
            x, k0, accepted = x_new, k[s], accepted + 1
            grow = 5.0 if err == 0.0 else min(5.0, 0.9 * err**expo)
            dt = max(h * grow, dt_min)
            if last:
                return x, max(dt, proposed) if h < proposed else dt, accepted, calls, err
            t += h
        else:
            dt, k0 = max(h * max(0.2, 0.9 * err**expo), dt_min), k[0]


@pytest.mark.parametrize("tol", [1e-12, 1e-5], ids=["tight", "loose"])
@pytest.mark.parametrize(
    ("tableau", "pair"),
    [(DORMAND_PRINCE_54, RK45), (BOGACKI_SHAMPINE_32, RK23)],
    ids=["dp54", "bs32"],
)
def test_adaptive_steps_are_those_of_a_plain_embedded_pair(
    two_link: RobotModel, tableau: Any, pair: Any, tol: float
) -> None:
    """The same steps accepted, ABA calls and states, period by period, as the written-afresh rule.

    Tight: several steps per period, some rejected first. Loose: one step
    covers a period, and it is one step (the proposal carried over is longer
    than the period: the step ends on the sample, no sliver after it).
    """
    fd = _pinocchio_fd(two_link)
    x = np.array([0.3, -0.4, 12.0, -15.0])
    integrator = AdaptiveRK(tol, tableau)
    integrator.reset(fd, x)
    dt, periods = math.inf, 12
    for k, tau in enumerate(_stiff_torques(periods)):
        steps, calls = integrator.steps, integrator.aba_calls
        assert integrator.period(k * DT, (k + 1) * DT, tau) == 0
        x, dt, accepted, evaluated, _ = _plain_adaptive_period(fd, x, DT, tau, tol, dt, pair)
        assert (integrator.steps - steps, integrator.aba_calls - calls) == (accepted, evaluated)
        np.testing.assert_allclose(integrator.x, x, rtol=1e-12, atol=1e-12)
    tries = (integrator.aba_calls - periods) // (tableau.stages - 1)  # FSAL: one call less a try
    if tol < 1e-9:
        assert integrator.steps > 2 * periods and tries > integrator.steps
    else:
        assert integrator.steps == tries == periods


def test_a_step_ending_on_the_sample_unshortened_passes_on_its_own_proposal(
    two_link: RobotModel,
) -> None:
    """Only a step shortened to the sample keeps the longer proposal for the next period.

    The tolerance is chosen so that the first period's one step (the whole
    period) is accepted at 0.8 of it: its proposal, 0.9 0.8^(-1/5) = 0.94 of
    the period, starts the second period, which then takes two steps.
    """
    fd = _pinocchio_fd(two_link)
    x0, taus = np.array([0.3, -0.4, 12.0, -15.0]), _stiff_torques(3)
    *_, raw = _plain_adaptive_period(fd, x0, DT, taus[0], math.inf, math.inf, RK45, raw=True)
    tol = raw / 0.8
    integrator = AdaptiveRK(tol)
    integrator.reset(fd, x0)
    x, dt = x0, math.inf
    for k, tau in enumerate(taus):
        steps, calls = integrator.steps, integrator.aba_calls
        assert integrator.period(k * DT, (k + 1) * DT, tau) == 0
        x, dt, accepted, evaluated, _ = _plain_adaptive_period(fd, x, DT, tau, tol, dt, RK45)
        assert (integrator.steps - steps, integrator.aba_calls - calls) == (accepted, evaluated)
        np.testing.assert_allclose(integrator.x, x, rtol=1e-12, atol=1e-12)
        if k == 0:
            assert accepted == 1 and dt == pytest.approx(0.9 * 0.8**-0.2 * DT, rel=1e-12)
        if k == 1:
            assert accepted == 2


def test_a_plant_at_rest_takes_one_step_a_period() -> None:
    """Zero error (every stage derivative 0): the step is accepted and grows, nothing moves."""
    x0 = np.array([0.3, -0.4, 0.0, 0.0])
    integrator = AdaptiveRK(1e-8)
    integrator.reset(lambda q, v, u: np.zeros(2), x0)
    for k in range(3):
        assert integrator.period(k * DT, (k + 1) * DT, np.zeros(2)) == 0
    assert integrator.steps == 3
    np.testing.assert_array_equal(integrator.x, x0)


@pytest.mark.parametrize("substeps", [1, 3])
def test_fixed_rk4_counts_four_aba_calls_per_step(two_link: RobotModel, substeps: int) -> None:
    result = simulate(
        make_controller("ct-pd", two_link, DT),
        SineReference(0.3, 0.5, nv=2),
        duration=0.1,
        substeps=substeps,
        progress=False,
    )
    periods = result.t.shape[0] - 1
    assert result.meta["aba_calls"] == 4 * substeps * periods
    assert result.meta["plant_steps"] == substeps * periods
    assert result.meta["integrator"] == "rk4" and result.meta["plant_tolerance"] is None
    calls: list[int] = []
    integrator = FixedStepRK(substeps)
    integrator.reset(_counted(_pinocchio_fd(two_link), calls), np.array([0.3, -0.2, 0.0, 0.0]))
    for k in range(5):
        integrator.period(k * DT, (k + 1) * DT, np.array([1.0, 0.0]))
    assert (
        integrator.aba_calls == len(calls) == 4 * substeps * 5 and integrator.steps == substeps * 5
    )


def test_adaptive_counts_its_aba_calls(two_link: RobotModel) -> None:
    """One ABA per stage evaluated: counted by wrapping the forward dynamics."""
    calls: list[int] = []
    integrator = AdaptiveRK(1e-12)
    integrator.reset(_counted(_pinocchio_fd(two_link), calls), np.array([0.1, 0.2, 12.0, -15.0]))
    for k, tau in enumerate(_stiff_torques(10)):
        integrator.period(k * DT, (k + 1) * DT, tau)
    assert integrator.aba_calls == len(calls) > 2 * 10 * 7  # several steps per period


def test_step_shortened_to_end_on_the_sample(two_link: RobotModel) -> None:
    """Periods end on the samples whatever the step size carried over."""
    integrator = AdaptiveRK(1e-6)
    integrator.reset(_pinocchio_fd(two_link), np.array([0.3, -0.2, 0.0, 0.0]))
    tau = np.array([120.0, 20.0])
    x = integrator.x.copy()
    for k in range(5):
        integrator.period(k * DT, (k + 1) * DT, tau)
        x = _solve_period(x, k * DT, (k + 1) * DT, tau)
        np.testing.assert_allclose(integrator.x, x, rtol=0, atol=1e-8)


def test_non_finite_torque_leaves_the_state(two_link: RobotModel) -> None:
    for integrator in (FixedStepRK(1), FixedStepRK(2), AdaptiveRK(1e-8)):
        calls: list[int] = []
        integrator.reset(_counted(_pinocchio_fd(two_link), calls), np.array([0.3, -0.2, 0, 0]))
        assert integrator.period(0.0, DT, np.array([np.nan, 0.0])) == 1
        np.testing.assert_array_equal(integrator.x, [0.3, -0.2, 0.0, 0.0])
        assert integrator.aba_calls == len(calls) == 1  # stage 0's, counted
        assert integrator.period(0.0, DT, np.array([1.0, 0.0])) == 0
        assert integrator.aba_calls == len(calls) > 1


@pytest.mark.parametrize("bad", [math.inf, -math.inf])
def test_an_infinite_torque_is_reported_not_integrated(bad: float) -> None:
    """A plant whose acceleration is then infinite but not nan: still code 1, state untouched.

    (Pinocchio's ABA turns an infinite torque into nan; a decoupled plant
    ``a = u / m - q`` keeps it infinite.)
    """
    x0 = np.array([0.3, -0.2, 0.1, 0.0])
    for integrator in (FixedStepRK(1), FixedStepRK(2), AdaptiveRK(1e-8)):
        integrator.reset(lambda q, v, u: u / np.array([2.0, 1.0]) - q, x0)
        assert integrator.period(0.0, DT, np.array([bad, 0.0])) == 1
        np.testing.assert_array_equal(integrator.x, x0)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_acceleration_from_a_finite_torque_is_divergence(bad: float) -> None:
    """The plant, not the torque, went wrong: code 2 (the state is not finite), not code 1."""
    x0 = np.array([0.3, -0.2, 0.1, 0.0])
    for integrator in (FixedStepRK(1), FixedStepRK(2), AdaptiveRK(1e-8)):
        integrator.reset(lambda q, v, u: np.array([bad, 0.0]), x0)
        assert integrator.period(0.0, DT, np.array([1.0, 0.0])) == 2
        assert not np.all(np.isfinite(integrator.x))


def test_a_period_stops_at_the_step_cap(two_link: RobotModel) -> None:
    """Beyond ``max_steps`` tries a period ends short of its sample, with the state reached."""
    fd = _pinocchio_fd(two_link)
    tau = _stiff_torques(1)[0]
    x0 = np.array([0.1, 0.2, 12.0, -15.0])
    free = AdaptiveRK(1e-12)
    free.reset(fd, x0)
    assert free.period(0.0, DT, tau) == 0 and free.t_reached == DT
    reached = []
    for cap in range(1, 50):
        capped, calls = AdaptiveRK(1e-12, max_steps=cap), list[int]()
        capped.reset(_counted(fd, calls), x0)
        if capped.period(0.0, DT, tau) == 0:
            break
        assert 0.0 <= capped.t_reached < DT and 0 < capped.aba_calls == len(calls) <= 7 * cap
        # The state is the closed form's at the time reached: no step is half taken.
        x = _solve_period(x0, 0.0, capped.t_reached, tau) if capped.t_reached > 0 else x0
        np.testing.assert_allclose(capped.x, x, rtol=0, atol=1e-9)
        reached.append(capped.t_reached)
    else:
        pytest.fail("the period never completed")
    assert len(reached) >= 2 and max(reached) > 0.0  # stopped mid-period at least once
    np.testing.assert_allclose(capped.x, free.x, rtol=0, atol=0)  # the cap changes nothing else


@pytest.mark.parametrize("t0", [0.0, 5.0])
def test_a_step_of_the_minimum_length_is_accepted_whatever_its_error(
    two_link: RobotModel, t0: float
) -> None:
    """Below the arithmetic's reach the steps shrink to 1e-9 of the period, then are taken."""
    integrator = AdaptiveRK(1e-300, max_steps=200)
    integrator.reset(_pinocchio_fd(two_link), np.array([0.1, 0.2, 12.0, -15.0]))
    assert integrator.period(t0, t0 + DT, _stiff_torques(1)[0]) == 3
    assert integrator.steps > 150  # all but the first few tries, which shrink the step
    # (rounded to the grid of t0's last bit: 9e-16 s at 5 s)
    assert integrator.t_reached - t0 == pytest.approx(integrator.steps * 1e-9 * DT, rel=1e-2)
    assert integrator.x[2] != 12.0  # the state moved with them


def test_a_run_that_cannot_meet_its_tolerance_stops_with_time_and_state(
    two_link: RobotModel,
) -> None:
    """A tolerance below the arithmetic's reach ends the run at the cap, not after hours."""
    ctrl = make_controller("ct-pd", two_link, DT)
    result = simulate(
        ctrl,
        SineReference(0.3, 0.5, nv=2),
        duration=0.05,
        integrator=AdaptiveRK(1e-300, max_steps=200),
        progress=False,
    )
    assert result.status == "step_limit"
    assert result.t.shape == (1,)  # the first sample is logged, the plant never reached the next
    assert result.meta["aba_calls"] <= 200 * 7
    assert result.message.startswith("stopped at t = ")
    assert "q = [" in result.message and "v = [" in result.message
    assert "raise simulation.plant_tolerance" in result.message


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: AdaptiveRK(1e-8, max_steps=0), "max_steps: expected an integer >= 1"),
        (lambda: AdaptiveRK(0.0), "plant_tolerance: expected a finite number > 0"),
        (lambda: AdaptiveRK(math.nan), "plant_tolerance"),
        (lambda: AdaptiveRK(1e-8, RK4), "'rk4' has no error estimate"),
        (lambda: FixedStepRK(0), "substeps: expected an integer >= 1"),
    ],
)
def test_bad_integrator_parameters(make: Any, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        make()


def test_simulate_refuses_two_plant_steps(two_link: RobotModel) -> None:
    ctrl = make_controller("ct-pd", two_link, DT)
    with pytest.raises(ParameterError, match="substeps, plant_tolerance: give one"):
        simulate(
            ctrl, SineReference(0.3, 0.5, nv=2), duration=0.01, substeps=2, plant_tolerance=1e-8
        )


def test_config_plant_tolerance_and_substeps(tmp_path: Path) -> None:
    base = paper_case_config(duration=0.05)
    adaptive = Experiment.from_dict(base).run(progress=False)
    assert adaptive.meta["plant_tolerance"] == DEFAULT_PLANT_TOLERANCE
    assert adaptive.meta["substeps"] is None and adaptive.meta["aba_calls"] >= 7 * 50
    base["simulation"]["plant_tolerance"] = 1e-6
    assert Experiment.from_dict(base).run(progress=False).meta["plant_tolerance"] == 1e-6
    del base["simulation"]["plant_tolerance"]
    base["simulation"]["substeps"] = 4
    exp = Experiment.from_dict(base)
    assert "plant_tolerance" not in exp.config["simulation"]
    fixed = exp.run(progress=False)
    assert fixed.meta["integrator"] == "rk4" and fixed.meta["aba_calls"] == 16 * 50
    # The resolved configuration loads back to the same plant step.
    path = tmp_path / "config.toml"
    path.write_text(exp.to_toml())
    assert Experiment.from_toml(path).config["simulation"]["substeps"] == 4


@pytest.mark.parametrize(
    ("simulation", "message"),
    [
        ({"plant_tolerance": 0.0}, "simulation.plant_tolerance: "),
        ({"plant_tolerance": 1e-15}, "simulation.plant_tolerance: expected a number >= 1e-14"),
        ({"plant_tolerance": "tight"}, "simulation.plant_tolerance: "),
        ({"plant_tolerance": 1e-8, "substeps": 2}, "simulation.substeps: give substeps"),
    ],
)
def test_config_refuses_bad_plant_keys(simulation: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Experiment.from_dict({"simulation": simulation})


class DisturbanceResolvingRK(FixedStepRK):
    """Classic RK4 with steps of at most ``h0`` and at most 1/``per_period`` of the paper
    disturbance's local period.

    ``sin(20 / (pi t))`` turns at ``20 / (pi t^2)`` rad/s, a period of
    ``pi^2 t^2 / 10`` (1 us at t = 1 ms, below which its argument is held):
    fixed steps longer than that sample it at arbitrary phases. This
    reference resolves it wherever it turns, at some 20,000 extra steps.
    """

    def __init__(self, h0: float, per_period: float) -> None:
        super().__init__(1)
        self.h0, self.per_period = h0, per_period

    def period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        period = math.pi**2 * max(t0, PAPER_HOLD_TIME) ** 2 / 10.0
        h = min(self.h0, period / self.per_period)
        self.substeps = max(1, math.ceil((t1 - t0) / h - 1e-9))
        return super().period(t0, t1, tau)


def _paper_run(config: dict[str, Any], integrator: RungeKutta | None = None) -> Any:
    """The configuration's run, with ``integrator`` as its plant if given."""
    experiment = Experiment.from_dict(config)
    if integrator is None:
        return experiment.run(progress=False)
    return simulate(
        experiment.controller,
        experiment.reference,
        duration=config["simulation"]["duration"],
        plant=experiment.plant,
        disturbance=experiment.disturbance,
        integrator=integrator,
        v_max=experiment.config["simulation"]["v_max"],
        progress=False,
    )


def test_default_plant_within_1e9_rad_of_a_plant_resolving_the_disturbance() -> None:
    """The paper case's first 0.2 s, where its disturbance turns fastest.

    Fixed 0.1 ms RK4 steps (the former default) alias it and end 6e-6 rad
    away; the default adaptive plant stays within 1e-9 rad of a reference
    that resolves it, and that reference agrees with itself at twice as
    many steps per period.
    """
    config = paper_case_config("bf-sta", 1000.0, "implicit", duration=0.2)
    reference = _paper_run(config, DisturbanceResolvingRK(1e-4, 20.0)).q
    finer = _paper_run(config, DisturbanceResolvingRK(5e-5, 40.0)).q
    assert np.max(np.abs(finer - reference)) < 1e-11
    default = _paper_run(config)
    assert default.meta["plant_tolerance"] == DEFAULT_PLANT_TOLERANCE
    assert np.max(np.abs(default.q - reference)) < 1e-9
    former = _paper_run(config, FixedStepRK(10)).q
    assert np.max(np.abs(former - reference)) > 1e-6


@pytest.mark.slow
def test_paper_case_table_prints_the_digits_of_a_plant_resolving_the_disturbance() -> None:
    """The demo's comparison rows, every rate, with the default plant and with the reference.

    The reference is :class:`DisturbanceResolvingRK` (RK4, at most 0.1 ms
    and 1/20 of the disturbance's period per step). The explicit 10 kHz row
    chatters in one of several nearby limit cycles which the first
    milliseconds select: fixed 0.1 ms steps print its q2 RMS error as
    9.22e-07 where the reference and the default plant print 9.26e-07.
    """
    rows: dict[str, list[tuple[str, dict[str, Any]]]] = {"reference": [], "default": []}
    for label, kind, discretization, rate in DEMO_VARIANTS:
        config = paper_case_config(kind, rate, discretization)
        rows["default"].append((label, compute_metrics(_paper_run(config))))
        reference = _paper_run(config, DisturbanceResolvingRK(1e-4, 20.0))
        rows["reference"].append((label, compute_metrics(reference)))
    assert len(rows["default"]) == len(DEMO_VARIANTS) == 6
    table = comparison_table(rows["default"], paper_case=True)
    assert table == comparison_table(rows["reference"], paper_case=True)
