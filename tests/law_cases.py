"""The controller cases the independent-law tests share: parameters, the plain Law, the states.

Each case is the package's parameter dict and the :class:`independent.Law`
with the same numbers; :func:`states` is a wandering state that reaches the
ramp, the barrier and the clamp.
"""

from __future__ import annotations

import copy
from typing import Any

import independent as ind
import numpy as np

from stsmc_pin.control import BfStaController, BfStaParams, FixedGainSta, FixedStaParams
from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.robot import RobotModel

DT = 1e-3
# Per-joint schedules with different widths, so eps_sw = min(eps1, eps2) matters.
K1 = {"rho": [7000.0, 300.0], "zeta": [1.0, 2.0], "b": [600.0, 50.0], "eps": [0.1, 0.2]}
K2 = {"rho": [500.0, 40.0], "zeta": [5.0, 3.0], "b": [100.0, 20.0], "eps": [0.05, 0.2]}
TERMINAL = {"surface": "terminal", "beta": [17.0, 20.0], "alpha": [0.9, 0.7], "e_min": 1e-6}
NONSINGULAR = {"surface": "nonsingular", "beta": [17.0, 20.0], "gamma": 5.0 / 3.0, "de_min": 1e-3}


def case(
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


def bf(mode: str, t1: float = 0.02, delta: float = 0.01) -> dict[str, Any]:
    return {"k1": K1, "k2": K2, "t1": t1, "mode": mode, "delta": delta}


CASES: dict[str, tuple[dict[str, Any], ind.Law]] = {}
for _disc in ("explicit", "implicit", "implicit-dc"):
    for _mode in ("latch", "time", "event"):
        CASES[f"bf-{_disc}-{_mode}"] = case(TERMINAL, bf(_mode), _disc)
CASES["bf-implicit-delay"] = case(TERMINAL, bf("latch"), "implicit", delay=True)
CASES["bf-dc-delay-w0"] = case(TERMINAL, bf("time"), "implicit-dc", delay=True, w0=[0.3, -1.0])
CASES["bf-nonsingular-dc"] = case(NONSINGULAR, bf("event", delta=0.2), "implicit-dc")
CASES["bf-nonsingular-explicit"] = case(NONSINGULAR, bf("latch"), "explicit")
CASES["fixed-explicit-nonsingular"] = case(NONSINGULAR, None, "explicit")
CASES["fixed-implicit"] = case(TERMINAL, None, "implicit", w0=0.5)
CASES["fixed-dc-delay"] = case(TERMINAL, None, "implicit-dc", delay=True)


def states(robot: RobotModel, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """A wandering state: near the surface first (the barrier), then well off it (the clamp)."""
    rng = np.random.default_rng(seed)
    grow = np.geomspace(1e-4, 3e-1, n)[:, None]
    q = grow * rng.normal(0.0, 1.0, (n, 2))
    v = grow * rng.normal(0.0, 3.0, (n, 2))
    t = np.arange(n) * DT
    q_d = np.stack([0.01 * np.sin(5 * t), 0.02 * np.cos(3 * t)], axis=1)
    v_d = np.stack([0.05 * np.cos(5 * t), -0.06 * np.sin(3 * t)], axis=1)
    a_d = np.stack([-0.25 * np.sin(5 * t), -0.18 * np.cos(3 * t)], axis=1)
    return t, q, v, q_d, v_d, a_d


def controllers(
    robot: RobotModel, name: str, tau_max: np.ndarray | None = None
) -> tuple[BfStaController | FixedGainSta, ind.PlainController]:
    """The package's controller of case ``name`` and the plain one, with the limit ``tau_max``."""
    params, law = CASES[name]
    if tau_max is not None:
        law = copy.copy(law)
        law.tau_max = tau_max
    if isinstance(law.k1, ind.Schedule):
        return (
            BfStaController(robot, DT, BfStaParams.from_dict(params), tau_max=tau_max),
            ind.PlainController(law, robot.nv, DT),
        )
    fixed = FixedGainSta(robot, DT, FixedStaParams.from_dict(params), tau_max=tau_max)
    return fixed, ind.PlainController(law, robot.nv, DT)


def assert_same_step(
    sig: ControllerSignals,
    plain: ind.PlainController,
    tau: np.ndarray,
    expected: np.ndarray,
    where: str,
) -> None:
    """The package's signals and torque of one sample equal the plain controller's."""
    np.testing.assert_allclose(sig.s, plain.s, rtol=1e-12, atol=1e-14, err_msg=where)
    np.testing.assert_allclose(sig.k1, plain.k1, rtol=1e-12, err_msg=where)
    np.testing.assert_allclose(sig.k2, plain.k2, rtol=1e-12, err_msg=where)
    scale = 1e-10 * max(1.0, float(np.abs(plain.w).max()), float(np.abs(plain.u).max()))
    np.testing.assert_allclose(sig.w, plain.w, rtol=1e-10, atol=scale, err_msg=where)
    np.testing.assert_allclose(sig.u, plain.u, rtol=1e-10, atol=scale, err_msg=where)
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9, err_msg=where)
    if isinstance(plain.law.k1, ind.Schedule):
        gs = plain.gain_state
        np.testing.assert_array_equal(sig.switched, gs.switched, err_msg=where)
        np.testing.assert_array_equal(sig.clamp_hit, gs.clamp_hit, err_msg=where)
        np.testing.assert_array_equal(sig.clamp_count, gs.clamp_count, err_msg=where)
