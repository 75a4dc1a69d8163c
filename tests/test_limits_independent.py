"""The saturation-aware law (docs/theory.md, section 5b) against a plain implementation.

``independent.py`` (no ``stsmc_pin`` import) writes the torque box, the
scaling of the request into it (the largest ``lam`` of [0, 1] that every
joint's interval allows, found here from the intervals), the conditioned STA
integral and the held gain schedule, as the theory page states them. Here:

- every controller variant with a torque limit, sample by sample, on states
  that are free, limited, beyond what the arm can hold, and held after a
  limited sample: ``tau``, ``s``, ``k1``, ``k2``, ``w``, ``u`` and the flags;
- the paper's case with a torque limit in closed loop (fixed-step RK4 plant)
  against the independent simulation on ``q``, ``s``, ``k1``, ``k2`` at every
  sample, for the three discretizations and an arm that cannot hold itself;
- the same with the plant's joint effects (damping, Coulomb friction,
  armature), on the fixed-step plant and on the default adaptive plant (the
  independent loop then integrates each period with SciPy's DOP853).
"""

from __future__ import annotations

from typing import Any

import independent as ind
import numpy as np
import pytest
from law_cases import CASES, DT, assert_same_step, controllers

from stsmc_pin.config import Experiment, paper_case_config
from stsmc_pin.control import make_controller
from stsmc_pin.control.limits import scale_into_limits
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

# Above the 2-link arm's gravity torque at rest, below what the wandering
# states' requests and fast motions need.
STEP_LIMIT = np.array([300.0, 60.0])  # [N m]
# The paper's case needs 3100 / 730 N m in its first 50 ms and about
# 205 / 25 N m to track afterwards: this limit binds for its first 0.45 s.
PAPER_LIMIT = np.array([400.0, 100.0])  # [N m]
# Below joint 1's gravity torque at q = 0 (117.6 N m): the arm cannot hold itself.
WEAK_LIMIT = np.array([110.0, 100.0])  # [N m]
EFFECTS = ind.JointEffects(damping=(2.0, 0.5), friction=(4.0, 1.0), armature=(0.5, 0.2), v_s=0.02)


def test_scaling_into_the_box_equals_the_plain_scaling() -> None:
    """Random requests on a 3-joint model, holding still inside the box or not.

    When ``nle0_j`` is outside its box, joint j's feasible ``lam`` form an
    interval away from 0: the largest feasible ``lam`` may still exist (the
    request crosses the box), or not (then ``nle0`` is clipped). Either way
    the returned acceleration is what the returned torque gives.
    """
    # A joint whose request equals its nle0 (d tau / d lam = 0) outside the box: no lam.
    M, nle = np.diag([2.0, 3.0, 4.0]), np.array([200.0, 10.0, 10.0])
    a, tau_max = np.array([0.0, 100.0, -100.0]), np.full(3, 100.0)
    tau, at_bound = M @ a + nle, np.zeros(3, dtype=bool)
    assert scale_into_limits(M, nle, a, tau, tau_max, at_bound, np.zeros((3, 3))) == 0.0
    np.testing.assert_allclose(tau, [100.0, 10.0, 10.0], rtol=1e-15)
    np.testing.assert_allclose(a, [-50.0, 0.0, 0.0], rtol=1e-15, atol=1e-15)
    assert at_bound.tolist() == [True, False, False]
    rng = np.random.default_rng(51)
    seen = {"inside": 0, "crossing": 0, "none": 0}
    for _ in range(3000):
        root = rng.normal(0.0, 1.0, (3, 3))
        scale = 10.0 ** rng.uniform(-3.0, 1.0)  # a wrist's inertia to a shoulder's [kg m^2]
        M = (root @ root.T + 0.5 * np.eye(3)) * scale
        tau_max = rng.uniform(20.0, 150.0, 3)
        nle = rng.normal(0.0, 80.0, 3)
        a = rng.normal(0.0, 100.0, 3) / scale
        tau = M @ a + nle
        if not np.any(np.abs(tau) > tau_max):
            continue
        a_pkg, tau_pkg = a.copy(), tau.copy()
        at_bound, work = np.zeros(3, dtype=bool), np.zeros((3, 3))
        lam = scale_into_limits(M, nle, a_pkg, tau_pkg, tau_max, at_bound, work)
        a_ref, tau_ref, lam_ref = ind.scale_into_box(M, nle, a, tau_max)
        assert lam == pytest.approx(lam_ref, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(tau_pkg, tau_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(a_pkg, a_ref, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(M @ a_pkg + nle, tau_pkg, rtol=1e-10, atol=1e-9)
        assert np.all(np.abs(tau_pkg) <= tau_max)
        outside = np.any(np.abs(nle) > tau_max)
        seen["inside" if not outside else "crossing" if lam_ref > 0 else "none"] += 1
    assert min(seen.values()) > 100, seen


def test_a_limit_reached_exactly_is_not_active(two_link: RobotModel) -> None:
    """``|tau_j| = tau_max_j`` is within the limit (section 5b, step 2): the unlimited law's numbers.

    For the STA controllers nothing is scaled, conditioned or held; CT-PD
    flags and counts only the joint beyond its bound.
    """
    zero, pose = np.zeros(2), np.array([1.2, 0.0])
    # Far from the reference first (the largest torque), then on it (within the bound).
    steps = [(0.0, np.array([0.2, -0.8]), np.array([-3.0, -3.0]), pose, zero, zero)]
    steps += [(k * DT, pose + 1e-4 * k, zero, pose, zero, zero) for k in (1, 2)]
    for kind in ("bf-sta", "fixed-sta"):
        free = make_controller(kind, two_link, DT)
        tau = free.step(*steps[0]).copy()
        at_bound = make_controller(kind, two_link, DT, tau_max=np.abs(tau))
        free.reset()
        for args in steps:
            expected = free.step(*args).copy()
            np.testing.assert_array_equal(at_bound.step(*args), expected, err_msg=kind)
            for name in ("w", "u", "k1", "k2"):
                got, want = getattr(at_bound.signals, name), getattr(free.signals, name)
                np.testing.assert_array_equal(got, want, err_msg=f"{kind} {name}")
            assert not at_bound.signals.saturated.any(), kind
    free = make_controller("ct-pd", two_link, DT)
    tau = free.step(*steps[0]).copy()
    bound = np.abs(tau) * np.array([1.0, 0.5])  # joint 1 exactly at its bound, joint 2 beyond
    limited = make_controller("ct-pd", two_link, DT, tau_max=bound)
    np.testing.assert_array_equal(limited.step(*steps[0]), np.sign(tau) * bound)
    assert limited.signals.saturated.tolist() == [False, True]
    assert limited.signals.saturation_count.tolist() == [0, 1]


def limited_states(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """States about a pose, small errors with bursts of large ones, and fast passes.

    Every 40 samples, three have joint 2 turning at 25 rad/s, where the
    Coriolis torque on joint 1 exceeds :data:`STEP_LIMIT` (the arm cannot
    hold itself there).
    """
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    t = k * DT
    burst = np.where(k % 20 >= 16, 30.0, 1.0)[:, None]
    size = np.geomspace(1e-5, 1e-2, n)[:, None] * burst
    fast = np.where((k % 40 >= 30) & (k % 40 < 33), 25.0, 0.0)[:, None] * np.array([0.0, 1.0])
    q_d = np.array([0.3, 1.2]) + np.stack([0.01 * np.sin(5 * t), 0.02 * np.cos(3 * t)], axis=1)
    v_d = fast + np.stack([0.05 * np.cos(5 * t), -0.06 * np.sin(3 * t)], axis=1)
    a_d = np.stack([-0.25 * np.sin(5 * t), -0.18 * np.cos(3 * t)], axis=1)
    q = q_d + size * rng.normal(0.0, 1.0, (n, 2))
    v = v_d + size * rng.normal(0.0, 3.0, (n, 2))
    return t, q, v, q_d, v_d, a_d


@pytest.mark.parametrize("name", sorted(CASES))
def test_limited_controller_step_equals_the_plain_law(two_link: RobotModel, name: str) -> None:
    ctrl, plain = controllers(two_link, name, STEP_LIMIT)
    law = plain.law
    t, q, v, q_d, v_d, a_d = limited_states(400, seed=len(name))
    seen = dict.fromkeys(("free", "limited", "infeasible", "held_then_free"), 0)
    count = np.zeros(2, dtype=np.int64)
    for k in range(t.size):
        M0, nle0 = two_link.mass_matrix(q[k]), two_link.nle(q[k], v[k])
        tau = ctrl.step(t[k], q[k], v[k], q_d[k], v_d[k], a_d[k]).copy()
        expected = plain.step(t[k], q[k], v[k], q_d[k], v_d[k], a_d[k], M0, nle0)
        sig, where = ctrl.signals, f"{name}, sample {k}"
        assert_same_step(sig, plain, tau, expected, where)
        assert np.all(np.abs(tau) <= STEP_LIMIT), where
        assert bool(sig.saturated.any()) == plain.limited, where
        # A joint is saturated on a limited sample where its torque is at its bound.
        at_bound = plain.limited & (np.abs(tau) >= STEP_LIMIT * (1.0 - 1e-12))
        np.testing.assert_array_equal(sig.saturated, at_bound, err_msg=where)
        count += at_bound
        np.testing.assert_array_equal(sig.saturation_count, count, err_msg=where)
        # The rate recorded as applied is what the returned torque gives (section 5b, step 3).
        _, a_eq, b_in = ind.surface(law, q[k] - q_d[k], v[k] - v_d[k])
        given = M0 @ (a_d[k] + a_eq + b_in * sig.u) + nle0
        np.testing.assert_allclose(given, tau, rtol=1e-9, atol=1e-8, err_msg=where)
        seen["free"] += not plain.limited
        seen["limited"] += plain.limited
        seen["infeasible"] += plain.infeasible
        seen["held_then_free"] += plain.held and not plain.limited
    # Every branch of section 5b is reached (the non-singular surface's large
    # input gain leaves some of its cases always limited).
    assert seen["limited"] > 50 and seen["infeasible"] > 5, seen
    assert law.surface == "nonsingular" or (seen["free"] > 20 and seen["held_then_free"] > 5), seen


def _limited_paper_run(
    limit: np.ndarray,
    duration: float,
    discretization: str = "implicit",
    plant: dict[str, Any] | None = None,
    disturbance: dict[str, Any] | None = None,
    fixed_step: bool = True,
    plant_tolerance: float | None = None,
) -> Result:
    config = paper_case_config(duration=duration, discretization=discretization)
    config["simulation"]["torque_limit"] = limit.tolist()
    if fixed_step:
        config["simulation"]["substeps"] = 10
    elif plant_tolerance is not None:
        config["simulation"]["plant_tolerance"] = plant_tolerance
    config["plant"].update(plant or {})
    if disturbance is not None:
        config["disturbance"] = disturbance
    return Experiment.from_dict(config).run(progress=False)


def _assert_same_run(
    run: Result, ref: dict[str, np.ndarray], q_tol: float, s_tol: float, k_tol: float = 1e-9
) -> None:
    n = run.t.size
    np.testing.assert_array_equal(run.t, ref["t"][:n])
    np.testing.assert_allclose(run.q, ref["q"][:n], rtol=0, atol=q_tol)
    np.testing.assert_allclose(run.s, ref["s"][:n], rtol=0, atol=s_tol)
    for name in ("k1", "k2"):
        np.testing.assert_allclose(getattr(run, name), ref[name][:n], rtol=k_tol, err_msg=name)


@pytest.mark.parametrize(
    ("discretization", "duration"),
    [("implicit", 2.0), ("implicit-dc", 2.0), ("explicit", 0.5)],
)
def test_limited_paper_case_equals_an_independent_simulation(
    discretization: str, duration: float
) -> None:
    """The torque limit binds over the first 0.45 s; then the law runs free, barrier included.

    The explicit step at 1 kHz chatters against the limit from sample to
    sample, and two runs that differ by round-off part after about 0.55 s
    (a sign decision flips), so it is compared over its first 0.5 s.
    """
    run = _limited_paper_run(PAPER_LIMIT, duration, discretization)
    assert run.status == "completed" and run.meta["integrator"] == "rk4"
    law = ind.paper_law(tau_max=PAPER_LIMIT, discretization=discretization)
    ref = ind.paper_closed_loop(law, duration=duration, substeps=10)
    _assert_same_run(run, ref, q_tol=1e-10, s_tol=1e-8)
    assert np.all(np.abs(run.tau) <= PAPER_LIMIT)
    limited = ref["limited"]
    assert limited.sum() > 300, limited.sum()  # the limit binds
    # The ramp was held: the gains at 0.5 s are below the unheld ramp's 7000 t + 1.
    assert run.k1[run.t == 0.5].max() < 0.9 * (7000.0 * 0.5 + 1.0)
    if duration > 1.0:  # free after the start, and on the barrier from t1
        assert not limited[run.t > 0.5].any()
        assert np.all(run.k2[run.t > 1.0] > 100.0)


def test_arm_that_cannot_hold_itself_equals_an_independent_simulation() -> None:
    """Below the gravity torque: the torque is clipped from ``nle0`` while the arm falls."""
    run = _limited_paper_run(WEAK_LIMIT, 0.6)
    ref = ind.paper_closed_loop(ind.paper_law(tau_max=WEAK_LIMIT), duration=0.6, substeps=10)
    _assert_same_run(run, ref, q_tol=1e-10, s_tol=1e-8)
    assert ref["infeasible"].sum() > 400  # most samples
    assert run.q[-1, 0] < -0.1  # the arm fell (its reference rose to 0.95 rad)


def test_limited_run_with_joint_effects_equals_an_independent_simulation() -> None:
    """Damping, tanh Coulomb friction and armature in the plant (unknown to the controller)."""
    plant = {
        "damping": list(EFFECTS.damping),
        "friction": list(EFFECTS.friction),
        "armature": list(EFFECTS.armature),
        "friction_velocity": EFFECTS.v_s,
    }
    run = _limited_paper_run(PAPER_LIMIT, 2.0, plant=plant)
    assert run.status == "completed"
    law = ind.paper_law(tau_max=PAPER_LIMIT)
    ref = ind.paper_closed_loop(law, duration=2.0, substeps=10, effects=EFFECTS)
    _assert_same_run(run, ref, q_tol=1e-10, s_tol=1e-8)
    assert ref["limited"].sum() > 300
    # The effects change the run: the rigid plant's is another.
    rigid = ind.paper_closed_loop(law, duration=0.3, substeps=10)
    assert np.max(np.abs(rigid["q"] - ref["q"][: rigid["q"].shape[0]])) > 1e-3


def test_adaptive_plant_with_effects_and_limits_equals_solve_ivp() -> None:
    """The default plant (Dormand-Prince 5(4) to the default tolerance) against DOP853 at 1e-12.

    A smooth disturbance: the paper's oscillates ever faster as t -> 0, which
    no fixed tolerance on either side resolves alike. Measured: 1.6e-10 rad
    apart on q at the default 1e-9 (3e-13 at 1e-11); the test allows 1e-8.
    """
    plant = {
        "damping": list(EFFECTS.damping),
        "friction": list(EFFECTS.friction),
        "armature": list(EFFECTS.armature),
        "friction_velocity": EFFECTS.v_s,
    }
    disturbance = {"kind": "sine", "amplitude": 3.0, "frequency": 2.0}
    run = _limited_paper_run(
        PAPER_LIMIT,
        1.0,
        plant=plant,
        disturbance=disturbance,
        fixed_step=False,
    )
    assert run.status == "completed" and run.meta["integrator"] == "dp54"
    law = ind.paper_law(tau_max=PAPER_LIMIT)
    ref = ind.paper_closed_loop(
        law,
        duration=1.0,
        effects=EFFECTS,
        disturbance=ind.sine_disturbance(3.0, 2.0),
        integrator="dop853",
    )
    _assert_same_run(run, ref, q_tol=1e-8, s_tol=1e-6, k_tol=1e-7)
    assert ref["limited"].sum() > 300
