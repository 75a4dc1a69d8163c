"""The 2-link arm the way papers are usually reproduced: numpy + solve_ivp.

Usage: ``python benchmarks/paper_scipy.py [--duration S] [--repeat N]``

The closed form of the paper's arm (point masses m1 = 10 kg, m2 = 1 kg at the
tips of 1 m links, g = 9.8 m/s^2) is integrated by
``scipy.integrate.solve_ivp`` with the same computed-torque PD law as the other
benchmarks and the paper's reference ``q_ref = [sin(pi t), cos(pi t)]``:

- ``solve_ivp continuous``: the control law inside the right-hand side (no
  sampling), RK45 at the default and at tight tolerances;
- ``solve_ivp sampled``: one solve_ivp call per 1 kHz sample with the torque
  held, the honest discrete-time version of the same thing;
- ``solve_ivp continuous BF-STA``: the paper's controller itself inside the
  right-hand side (its ``sign(s)`` makes the ODE discontinuous, so the step
  size collapses once sliding starts);
- ``reference loop``: the plain Python loop around Pinocchio (RK4, 1 kHz);
- ``package``: :func:`stsmc_pin.simulate.simulate` with the package's
  computed-torque PD, same gains, RK4 at 1 kHz.

Prints wall seconds per simulated second (medians) and ratios to the
reference loop, plus the gap between the closed form and Pinocchio's model.
"""

from __future__ import annotations

import argparse
import math
import statistics
from collections.abc import Callable

import numpy as np
from _common import print_table, timed
from reference_loop import ReferenceComputedTorque, reference_closed_loop
from scipy.integrate import solve_ivp

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.reference import make_reference
from stsmc_pin.simulate import simulate

M1, M2, R1, R2, G = 10.0, 1.0, 1.0, 1.0, 9.8
KP, KD = 100.0, 20.0


def closed_form(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M(q) [kg m^2] and C(q, v) v + G(q) [N m] of the paper's arm."""
    c2 = math.cos(q[1])
    a22 = M2 * R2**2
    a12 = a22 + M2 * R1 * R2 * c2
    a11 = (M1 + M2) * R1**2 + 2.0 * a12 - a22
    h = M2 * R1 * R2 * math.sin(q[1])
    g2 = M2 * R2 * G * math.cos(q[0] + q[1])
    g1 = (M1 + M2) * R1 * G * math.cos(q[0]) + g2
    M = np.array([[a11, a12], [a12, a22]])
    C = np.array([[-h * v[1], -h * (v[0] + v[1])], [h * v[0], 0.0]])
    return M, C @ v + np.array([g1, g2])


def paper_reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_ref = [sin(pi t), cos(pi t)] and its derivatives."""
    s, c, w = math.sin(math.pi * t), math.cos(math.pi * t), math.pi
    return np.array([s, c]), np.array([w * c, -w * s]), np.array([-w * w * s, -w * w * c])


def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Computed-torque PD on the closed form [N m]."""
    q_ref, v_ref, a_ref = paper_reference(t)
    M, n = closed_form(q, v)
    return M @ (a_ref - KD * (v - v_ref) - KP * (q - q_ref)) + n


BETA, ALPHA, EPS, T1 = np.array([17.0, 20.0]), 0.9, 0.1, 0.5
K1_RAMP, K1_B, K2_RAMP, K2_B = (7000.0, 1.0), 600.0, (500.0, 5.0), 100.0


def bf_sta_rhs(t: float, x: np.ndarray) -> np.ndarray:
    """The paper's BF-STA in continuous time inside the ODE, x = [q, v, w].

    Terminal surface ``s = de + beta sig(e)^alpha``, ``u = -k1 sig(s)^(1/2) + w``,
    ``dw/dt = -k2 sign(s)``, gains ramping until t1 then on the barrier
    (clamped at 0.99 eps), as a paper's ode45 script would write it.
    """
    q, v, w = x[:2], x[2:4], x[4:]
    q_ref, v_ref, a_ref = paper_reference(t)
    e, de = q - q_ref, v - v_ref
    s = de + BETA * np.abs(e) ** ALPHA * np.sign(e)
    if t < T1:
        k1 = K1_RAMP[0] * t + K1_RAMP[1]
        k2 = K2_RAMP[0] * t + K2_RAMP[1]
    else:
        sc = np.minimum(np.abs(s), 0.99 * EPS)
        k1 = EPS * K1_B / (EPS - sc)
        k2 = EPS * K2_B / (EPS - sc)
    u = -k1 * np.sqrt(np.abs(s)) * np.sign(s) + w
    a_eq = -BETA * ALPHA * np.maximum(np.abs(e), 1e-6) ** (ALPHA - 1.0) * de
    M, n = closed_form(q, v)
    tau = M @ (a_ref + a_eq + u) + n
    return np.concatenate([v, np.linalg.solve(M, tau - n), -k2 * np.sign(s)])


def run_bf_sta(duration: float) -> np.ndarray:
    sol = solve_ivp(bf_sta_rhs, (0.0, duration), np.zeros(6), rtol=1e-3, atol=1e-6)
    return sol.y[:, -1]


def plant_rhs(tau: Callable[[float, np.ndarray, np.ndarray], np.ndarray]) -> Callable:
    """dx/dt for x = [q, v] with torque ``tau(t, q, v)``."""

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, v = x[:2], x[2:]
        M, n = closed_form(q, v)
        return np.concatenate([v, np.linalg.solve(M, tau(t, q, v) - n)])

    return rhs


def run_continuous(x0: np.ndarray, duration: float, rtol: float, atol: float) -> np.ndarray:
    sol = solve_ivp(plant_rhs(control), (0.0, duration), x0, rtol=rtol, atol=atol)
    return sol.y[:, -1]


def run_sampled(x0: np.ndarray, duration: float, dt: float) -> np.ndarray:
    x = x0.copy()
    for k in range(round(duration / dt)):
        t = k * dt
        tau = control(t, x[:2], x[2:])
        sol = solve_ivp(plant_rhs(lambda t, q, v, tau=tau: tau), (t, t + dt), x)
        x = sol.y[:, -1]
    return x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (median)")
    args = parser.parse_args()
    T, dt = args.duration, 1e-3

    robot = RobotModel.default()
    rng = np.random.default_rng(0)
    gap = 0.0
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        M, n = closed_form(q, v)
        gap = max(gap, np.abs(M - robot.mass_matrix(q)).max(), np.abs(n - robot.nle(q, v)).max())

    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    plant = robot.copy()
    controller = ReferenceComputedTorque(robot, KP, KD)
    methods: dict[str, Callable[[], object]] = {
        "solve_ivp continuous, rtol 1e-3": lambda: run_continuous(x0, T, 1e-3, 1e-6),
        "solve_ivp continuous, rtol 1e-8": lambda: run_continuous(x0, T, 1e-8, 1e-10),
        "solve_ivp sampled 1 kHz (ZOH)": lambda: run_sampled(x0, min(T, 1.0), dt),
        "solve_ivp continuous BF-STA, rtol 1e-3": lambda: run_bf_sta(min(T, 1.0)),
        "reference loop (Pinocchio, RK4 1 kHz)": lambda: reference_closed_loop(
            plant, controller, paper_reference, x0[:2], x0[2:], dt, T
        ),
        "package simulate (Pinocchio, RK4 1 kHz)": lambda: simulate(
            make_controller("ct-pd", robot, dt, kp=KP, kd=KD),
            make_reference("paper", 2),
            duration=T,
            plant=plant,
            q0=x0[:2],
            v0=x0[2:],
            progress=False,
        ),
    }
    simulated = {
        name: (min(T, 1.0) if "sampled" in name or "BF-STA" in name else T) for name in methods
    }
    wall: dict[str, list[float]] = {name: [] for name in methods}
    cpu: dict[str, list[float]] = {name: [] for name in methods}
    for _ in range(args.repeat):  # interleaved, so load drifts hit every method alike
        for name, fn in methods.items():
            w, c, _ = timed(fn)
            wall[name].append(w / simulated[name])
            cpu[name].append(c / simulated[name])
    mw = {name: statistics.median(s) for name, s in wall.items()}
    mc = {name: statistics.median(s) for name, s in cpu.items()}
    base = "reference loop (Pinocchio, RK4 1 kHz)"
    print(
        f"2-link arm, computed-torque PD unless named, {T:g} s simulated (sampled solve_ivp and "
        f"BF-STA: {min(T, 1.0):g} s), medians of {args.repeat}; closed form vs Pinocchio: {gap:.1e}"
    )
    print_table(
        ["method", "wall s / simulated s", "cpu s / simulated s", "x reference loop (cpu / wall)"],
        [
            [name, mw[name], mc[name], f"{mc[name] / mc[base]:.2f} / {mw[name] / mw[base]:.2f}"]
            for name in methods
        ],
    )


if __name__ == "__main__":
    main()
