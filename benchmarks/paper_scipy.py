"""The 2-link arm the way papers are usually reproduced: numpy + solve_ivp.

Usage: ``python benchmarks/paper_scipy.py [--duration S] [--repeat N]``

The closed form of the paper's arm (point masses m1 = 10 kg, m2 = 1 kg at the
tips of 1 m links, g = 9.8 m/s^2) is integrated by
``scipy.integrate.solve_ivp`` with the same computed-torque PD law as the other
benchmarks and the paper's reference ``q_d = [sin(pi t), cos(pi t)]``:

- ``solve_ivp continuous``: the control law inside the right-hand side (no
  sampling), RK45 at the default and at tight tolerances;
- ``solve_ivp sampled``: one solve_ivp call per 1 kHz sample with the torque
  held, the honest discrete-time version of the same thing;
- ``reference loop``: the plain Python loop around Pinocchio (RK4, 1 kHz);
- ``package``: :func:`stsmc_pin.simulate.simulate` (when available).

Prints wall seconds per simulated second (medians) and ratios to the
reference loop, plus the gap between the closed form and Pinocchio's model.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

import numpy as np
from _common import print_table
from reference_loop import ReferenceComputedTorque, reference_closed_loop
from scipy.integrate import solve_ivp

from stsmc_pin import RobotModel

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
    """q_d = [sin(pi t), cos(pi t)] and its derivatives."""
    s, c, w = math.sin(math.pi * t), math.cos(math.pi * t), math.pi
    return np.array([s, c]), np.array([w * c, -w * s]), np.array([-w * w * s, -w * w * c])


def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Computed-torque PD on the closed form [N m]."""
    q_d, v_d, a_d = paper_reference(t)
    M, n = closed_form(q, v)
    return M @ (a_d - KD * (v - v_d) - KP * (q - q_d)) + n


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
        "reference loop (Pinocchio, RK4 1 kHz)": lambda: reference_closed_loop(
            plant, controller, paper_reference, x0[:2], x0[2:], dt, T
        ),
    }
    simulated = {name: (min(T, 1.0) if "sampled" in name else T) for name in methods}
    samples: dict[str, list[float]] = {name: [] for name in methods}
    for _ in range(args.repeat):  # interleaved, so load drifts hit every method alike
        for name, fn in methods.items():
            start = time.perf_counter()
            fn()
            samples[name].append((time.perf_counter() - start) / simulated[name])
    medians = {name: statistics.median(s) for name, s in samples.items()}
    base = medians["reference loop (Pinocchio, RK4 1 kHz)"]
    print(
        f"2-link arm, computed-torque PD, {T:g} s simulated (sampled solve_ivp: "
        f"{min(T, 1.0):g} s), medians of {args.repeat}; closed form vs Pinocchio: {gap:.1e}"
    )
    print_table(
        ["method", "wall s / simulated s", "x reference loop"],
        [[name, m, m / base] for name, m in medians.items()],
    )


if __name__ == "__main__":
    main()
