"""The control law against a plain implementation written from docs/theory.md.

``independent.py`` (no ``stsmc_pin`` import) states the surface, the gain
schedule, the three STA discretizations, delay compensation and the computed
torque as the theory page writes them. Here the package's controllers, gain
law and STA steps are driven with the same inputs and must give the same
numbers, every switch flag and clamp count included.
"""

from __future__ import annotations

import independent as ind
import numpy as np
import pytest
from law_cases import CASES, K1, K2, TERMINAL, assert_same_step, bf, case, controllers, states

from stsmc_pin.control import (
    BarrierGainLaw,
    BarrierGainParams,
    GainScheduleParams,
    explicit_sta_step,
    implicit_sta_step,
)
from stsmc_pin.robot import RobotModel


@pytest.mark.parametrize("name", sorted(CASES))
def test_controller_step_equals_the_plain_law(two_link: RobotModel, name: str) -> None:
    ctrl, plain = controllers(two_link, name)
    law = plain.law
    t, q, v, q_d, v_d, a_d = states(two_link, 200, seed=len(name))
    seen = {"ramp": 0, "switched": 0, "clamp": 0}
    for k in range(t.size):
        M0, nle0 = two_link.mass_matrix(q[k]), two_link.nle(q[k], v[k])
        tau = ctrl.step(t[k], q[k], v[k], q_d[k], v_d[k], a_d[k])
        expected = plain.step(t[k], q[k], v[k], q_d[k], v_d[k], a_d[k], M0, nle0)
        assert_same_step(ctrl.signals, plain, tau, expected, f"{name}, sample {k}")
        if isinstance(law.k1, ind.Schedule):
            gs = plain.gain_state
            seen["ramp"] += int(not gs.switched.all())
            seen["switched"] += int(gs.switched.any())
            seen["clamp"] += int(gs.clamp_hit.any())
    if isinstance(law.k1, ind.Schedule):
        # The inputs reach the barrier and the clamp of every BF-STA case, and the
        # ramp where the switch waits for t1 (an "event" switch may come at once).
        assert seen["switched"] and seen["clamp"], seen
        assert seen["ramp"] or law.mode == "event", seen


@pytest.mark.parametrize("mode", ["latch", "time", "event"])
def test_gain_law_equals_the_plain_schedule(mode: str) -> None:
    rng = np.random.default_rng(3)
    params = BarrierGainParams(
        GainScheduleParams(**K1), GainScheduleParams(**K2), t1=0.3, mode=mode, delta=0.05
    )
    _, law = case(TERMINAL, bf(mode, t1=0.3, delta=0.05), "implicit")
    gains, state = BarrierGainLaw(params, 2), ind.GainState(2)
    for k in range(400):
        t = k * 2.5e-3
        s = rng.choice([-1.0, 1.0], 2) * 10.0 ** rng.uniform(-4, 0, 2)
        gains.update(t, s)
        k1, k2 = ind.gains(law, state, t, s)
        np.testing.assert_allclose(gains.k1, k1, rtol=1e-13)
        np.testing.assert_allclose(gains.k2, k2, rtol=1e-13)
        np.testing.assert_array_equal(gains.switched, state.switched)
        np.testing.assert_array_equal(gains.clamp_hit, state.clamp_hit)
        np.testing.assert_array_equal(gains.clamp_count, state.clamp_count)
    assert state.switched.all() and state.clamp_count.all()


def test_sta_steps_equal_the_plain_steps() -> None:
    rng = np.random.default_rng(2020)
    n = 20_000
    h = 10.0 ** rng.uniform(-5, -1, n)
    k1, k2 = 10.0 ** rng.uniform(-2, 4, (2, n))
    s = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-10, 1, n)
    w = rng.normal(0.0, 1.0, n) * 10.0 ** rng.uniform(-3, 3, n)
    d = np.where(rng.random(n) < 0.5, 0.0, rng.normal(0.0, 5.0, n))
    inner = rng.random(n) < 1 / 3  # a third inside |z| <= h^2 k2
    w = np.where(inner, rng.uniform(-1, 1, n) * h * k2 - s / h - d, w)
    got = implicit_sta_step(s, w, h, k1, k2, d)
    want = ind.implicit_step(s, w, h, k1, k2, d)
    z = s + h * (w + d)
    assert 2000 < (np.abs(z) <= h * h * k2).sum() < n - 2000
    for name, a, b in zip(("s+", "u", "w+", "sigma"), got, want, strict=True):
        scale = np.maximum.reduce([np.abs(z), np.abs(w), h * k2, h * k1 * np.sqrt(np.abs(z))])
        assert np.all(np.abs(a - b) <= 1e-11 * scale / np.minimum(h, 1.0) + 1e-300), name
    u, w_next = explicit_sta_step(s, w, h, k1, k2)
    u_ref, w_ref = ind.explicit_step(s, w, h, k1, k2)
    np.testing.assert_allclose(u, u_ref, rtol=1e-14, atol=0)
    np.testing.assert_allclose(w_next, w_ref, rtol=1e-14, atol=0)


@pytest.mark.parametrize(
    ("mode", "t", "fraction", "switches"),
    [
        ("latch", 0.5, 1.0, False),  # |s| < eps_sw: not at |s| = eps_sw
        ("latch", 0.5, 1.0 - 2**-52, True),
        ("latch", np.nextafter(0.5, 0.0), 0.5, False),  # t >= t1: not just before
        ("time", 0.5, 3.0, True),  # t >= t1: at t1 exactly, whatever |s|
        ("event", 0.0, 0.5, True),  # |s| <= eps_sw / 2: at |s| = eps_sw / 2
        ("event", 0.0, 0.5 + 2**-52, False),
    ],
)
def test_switch_rules_at_their_boundaries(
    mode: str, t: float, fraction: float, switches: bool
) -> None:
    """docs/theory.md's inequalities, strict or not, at the boundary values exactly."""
    params = BarrierGainParams(
        GainScheduleParams(**K1), GainScheduleParams(**K2), t1=0.5, mode=mode
    )
    _, law = case(TERMINAL, bf(mode, t1=0.5), "implicit")
    eps_sw = np.minimum(K1["eps"], K2["eps"])  # [0.05, 0.2]
    s = np.array([1.0, -1.0]) * eps_sw * fraction
    gains, state = BarrierGainLaw(params, 2), ind.GainState(2)
    gains.update(t, s)
    ind.gains(law, state, t, s)
    np.testing.assert_array_equal(state.switched, [switches, switches])
    np.testing.assert_array_equal(gains.switched, state.switched)


def test_clamp_flag_at_the_clamp_boundary() -> None:
    """The clamp is counted where it changes the gain: |s| > (1 - delta) eps_sw, not at it."""
    params = BarrierGainParams(
        GainScheduleParams(**K1), GainScheduleParams(**K2), t1=0.0, mode="time"
    )
    gains = BarrierGainLaw(params, 2)
    edge = (1.0 - 0.01) * np.minimum(K1["eps"], K2["eps"])
    gains.update(0.0, edge)
    np.testing.assert_array_equal(gains.clamp_hit, [False, False])
    gains.update(0.0, np.nextafter(edge, 1.0))
    np.testing.assert_array_equal(gains.clamp_hit, [True, True])
