"""The control law against a plain implementation written from docs/theory.md.

``independent.py`` (no ``stsmc_pin`` import) states the surface, the gain
schedule, the three STA discretizations, delay compensation and the computed
torque as the theory page writes them. Here the package's controllers, gain
law and STA steps are driven with the same inputs and must give the same
numbers, every switch flag and clamp count included.
"""

from __future__ import annotations

from typing import Any

import independent as ind
import numpy as np
import pytest

from stsmc_pin.control import (
    BarrierGainLaw,
    BarrierGainParams,
    BfStaController,
    BfStaParams,
    FixedGainSta,
    FixedStaParams,
    GainScheduleParams,
    explicit_sta_step,
    implicit_sta_step,
)
from stsmc_pin.robot import RobotModel

DT = 1e-3
# Per-joint schedules with different widths, so eps_sw = min(eps1, eps2) matters.
K1 = {"rho": [7000.0, 300.0], "zeta": [1.0, 2.0], "b": [600.0, 50.0], "eps": [0.1, 0.2]}
K2 = {"rho": [500.0, 40.0], "zeta": [5.0, 3.0], "b": [100.0, 20.0], "eps": [0.05, 0.2]}
TERMINAL = {"surface": "terminal", "beta": [17.0, 20.0], "alpha": [0.9, 0.7], "e_min": 1e-6}
NONSINGULAR = {"surface": "nonsingular", "beta": [17.0, 20.0], "gamma": 5.0 / 3.0, "de_min": 1e-3}


def _case(
    surface: dict[str, Any],
    gains: dict[str, Any] | None,
    discretization: str,
    delay: bool = False,
    w0: list[float] | float = 0.0,
) -> tuple[dict[str, Any], ind.Law]:
    """The package's parameter dict and the plain Law with the same numbers."""
    fixed = gains is None
    pkg_gains = {"k1": [40.0, 30.0], "k2": [20.0, 10.0]} if fixed else gains
    params = {
        "surface": surface,
        "gains": pkg_gains,
        "discretization": discretization,
        "delay_compensation": delay,
        "w0": w0,
    }
    a = np.asarray
    if fixed:
        k1, k2 = a(pkg_gains["k1"]), a(pkg_gains["k2"])
        extra: dict[str, Any] = {}
    else:
        k1 = ind.Schedule(
            *(a(pkg_gains["k1"][n], dtype=float) for n in ("rho", "zeta", "b", "eps"))
        )
        k2 = ind.Schedule(
            *(a(pkg_gains["k2"][n], dtype=float) for n in ("rho", "zeta", "b", "eps"))
        )
        extra = {"t1": pkg_gains["t1"], "mode": pkg_gains["mode"], "delta": pkg_gains["delta"]}
    p = surface["alpha"] if surface["surface"] == "terminal" else surface["gamma"]
    floor = surface["e_min"] if surface["surface"] == "terminal" else surface["de_min"]
    law = ind.Law(
        surface=surface["surface"],
        beta=a(surface["beta"], dtype=float),
        p=np.broadcast_to(a(p, dtype=float), (2,)).copy(),
        floor=np.broadcast_to(a(floor, dtype=float), (2,)).copy(),
        k1=k1,
        k2=k2,
        discretization=discretization,
        delay_compensation=delay,
        w0=a(w0, dtype=float),
        **extra,
    )
    return params, law


def _bf(mode: str, t1: float = 0.02, delta: float = 0.01) -> dict[str, Any]:
    return {"k1": K1, "k2": K2, "t1": t1, "mode": mode, "delta": delta}


CASES: dict[str, tuple[dict[str, Any], ind.Law]] = {}
for _disc in ("explicit", "implicit", "implicit-dc"):
    for _mode in ("latch", "time", "event"):
        CASES[f"bf-{_disc}-{_mode}"] = _case(TERMINAL, _bf(_mode), _disc)
CASES["bf-implicit-delay"] = _case(TERMINAL, _bf("latch"), "implicit", delay=True)
CASES["bf-dc-delay-w0"] = _case(TERMINAL, _bf("time"), "implicit-dc", delay=True, w0=[0.3, -1.0])
CASES["bf-nonsingular-dc"] = _case(NONSINGULAR, _bf("event", delta=0.2), "implicit-dc")
CASES["bf-nonsingular-explicit"] = _case(NONSINGULAR, _bf("latch"), "explicit")
CASES["fixed-explicit-nonsingular"] = _case(NONSINGULAR, None, "explicit")
CASES["fixed-implicit"] = _case(TERMINAL, None, "implicit", w0=0.5)
CASES["fixed-dc-delay"] = _case(TERMINAL, None, "implicit-dc", delay=True)


def _states(robot: RobotModel, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """A wandering state: near the surface first (the barrier), then well off it (the clamp)."""
    rng = np.random.default_rng(seed)
    grow = np.geomspace(1e-4, 3e-1, n)[:, None]
    q = grow * rng.normal(0.0, 1.0, (n, 2))
    v = grow * rng.normal(0.0, 3.0, (n, 2))
    t = np.arange(n) * DT
    q_ref = np.stack([0.01 * np.sin(5 * t), 0.02 * np.cos(3 * t)], axis=1)
    v_ref = np.stack([0.05 * np.cos(5 * t), -0.06 * np.sin(3 * t)], axis=1)
    a_ref = np.stack([-0.25 * np.sin(5 * t), -0.18 * np.cos(3 * t)], axis=1)
    return t, q, v, q_ref, v_ref, a_ref


@pytest.mark.parametrize("name", sorted(CASES))
def test_controller_step_equals_the_plain_law(two_link: RobotModel, name: str) -> None:
    params, law = CASES[name]
    kind = FixedGainSta if law.k1.__class__ is np.ndarray else BfStaController
    record = FixedStaParams if kind is FixedGainSta else BfStaParams
    ctrl = kind(two_link, DT, record.from_dict(params))
    plain = ind.PlainController(law, 2, DT)
    t, q, v, q_ref, v_ref, a_ref = _states(two_link, 200, seed=len(name))
    seen = {"ramp": 0, "switched": 0, "clamp": 0}
    for k in range(t.size):
        M0, nle0 = two_link.mass_matrix(q[k]), two_link.nle(q[k], v[k])
        tau = ctrl.step(t[k], q[k], v[k], q_ref[k], v_ref[k], a_ref[k])
        expected = plain.step(t[k], q[k], v[k], q_ref[k], v_ref[k], a_ref[k], M0, nle0)
        sig = ctrl.signals
        where = f"{name}, sample {k}"
        np.testing.assert_allclose(sig.s, plain.s, rtol=1e-12, atol=1e-14, err_msg=where)
        np.testing.assert_allclose(sig.k1, plain.k1, rtol=1e-12, err_msg=where)
        np.testing.assert_allclose(sig.k2, plain.k2, rtol=1e-12, err_msg=where)
        scale = 1e-10 * max(1.0, float(np.abs(plain.w).max()), float(np.abs(plain.u).max()))
        np.testing.assert_allclose(sig.w, plain.w, rtol=1e-10, atol=scale, err_msg=where)
        np.testing.assert_allclose(sig.u, plain.u, rtol=1e-10, atol=scale, err_msg=where)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9, err_msg=where)
        if isinstance(law.k1, ind.Schedule):
            gs = plain.gain_state
            np.testing.assert_array_equal(sig.switched, gs.switched, err_msg=where)
            np.testing.assert_array_equal(sig.clamp_hit, gs.clamp_hit, err_msg=where)
            np.testing.assert_array_equal(sig.clamp_count, gs.clamp_count, err_msg=where)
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
    _, law = _case(TERMINAL, _bf(mode, t1=0.3, delta=0.05), "implicit")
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
    _, law = _case(TERMINAL, _bf(mode, t1=0.5), "implicit")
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
