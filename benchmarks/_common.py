"""Shared helpers of the benchmark scripts: robots, timing, tables.

Benchmarks are scripts (``python benchmarks/<name>.py``), never imported by
the package. The machine they run on is shared and noisy, so every figure is
a median over repeats and every ratio is taken between figures measured in
the same run.
"""

from __future__ import annotations

import gc
import math
import os
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from stsmc_pin import RobotModel
from stsmc_pin.config import Experiment
from stsmc_pin.disturbance import PAPER_HOLD_TIME
from stsmc_pin.integrators import FixedStepRK, RungeKutta
from stsmc_pin.result import Result
from stsmc_pin.simulate import simulate

#: The Panda's fingers are locked out of the model (7 arm joints remain).
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
ROBOT_NAMES = ("2-link", "ur5", "panda")


def load_robot(name: str) -> RobotModel:
    """The benchmark robots: the paper's 2-link arm, the UR5 and the Panda (fingers locked)."""
    if name == "2-link":
        return RobotModel.default()
    if name == "panda":
        return RobotModel.from_example("panda", locked_joints=PANDA_FINGERS)
    return RobotModel.from_example(name)


def benchmark_state(robot: RobotModel, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A reproducible (q, v, tau) inside the joint limits, for per-call timings."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    q = rng.uniform(lo, hi)
    v = rng.uniform(-1.0, 1.0, robot.nv)
    tau = rng.uniform(-1.0, 1.0, robot.nv)
    return q, v, tau


def sine_reference(
    robot: RobotModel, amplitude: float = 0.3, frequency: float = 0.5
) -> Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """q_ref(t) = home + A sin(2 pi f t + phase_i), with analytic v_ref and a_ref.

    Args:
        robot: Gives the home configuration and the number of joints.
        amplitude: A [rad].
        frequency: f [Hz].
    """
    home = robot.home()
    phase = np.linspace(0.0, np.pi / 2, robot.nv)
    omega = 2.0 * np.pi * frequency

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = omega * t + phase
        q_ref = home + amplitude * np.sin(arg)
        v_ref = amplitude * omega * np.cos(arg)
        a_ref = -amplitude * omega**2 * np.sin(arg)
        return q_ref, v_ref, a_ref

    return reference


def per_call_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Median over ``repeat`` batches of the CPU time of one call of ``fn`` [us].

    Process CPU time, not wall time: on a shared machine it leaves out the
    time other processes held the CPU.
    """
    return per_call_us_many({"fn": fn}, number, repeat)["fn"]


def per_call_us_many(
    fns: dict[str, Callable[[], object]], number: int, repeat: int
) -> dict[str, float]:
    """:func:`per_call_us` of several functions, their batches interleaved.

    Interleaving makes a drift of the machine's load hit every function
    alike, so the ratios between them hold even when the figures move.
    """
    samples: dict[str, list[float]] = {name: [] for name in fns}
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            for name, fn in fns.items():
                start = time.process_time()
                for _ in range(number):
                    fn()
                samples[name].append((time.process_time() - start) / number * 1e6)
    finally:
        if gc_was_enabled:
            gc.enable()
    return {name: statistics.median(s) for name, s in samples.items()}


def load_average() -> str:
    """The load average of the last 1, 5 and 15 minutes, for a benchmark's header."""
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}, {five:.2f}, {fifteen:.2f} (1, 5, 15 min)"


def timed(fn: Callable[[], object]) -> tuple[float, float, object]:
    """Run ``fn()`` once: (wall time [s], CPU time of this process [s], its result).

    On a shared machine the wall time includes the time other processes held
    the CPU; the process CPU time does not, so its ratios are the steadier.
    """
    wall0, cpu0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall0, time.process_time() - cpu0, out


def print_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    """Print a Markdown table (floats with 3 significant digits)."""

    def fmt(cell: object) -> str:
        if isinstance(cell, float):
            return f"{cell:.3g}"
        return str(cell)

    cells = [[fmt(c) for c in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(headers)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in cells:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |")


class ResolvingRK(FixedStepRK):
    """RK4 steps of at most ``h0`` and at most ``1 / per_period`` of the paper disturbance's period.

    Args:
        h0: Longest step [s].
        per_period: Steps per local period of ``sin(20 / (pi t))``, ``pi^2 t^2 / 10`` [s].
    """

    def __init__(self, h0: float, per_period: float) -> None:
        super().__init__(1)
        self.h0, self.per_period = h0, per_period

    def period(self, t0: float, t1: float, tau: np.ndarray) -> int:
        h = self.h0
        if t1 > PAPER_HOLD_TIME:
            h = min(h, math.pi**2 * max(t0, PAPER_HOLD_TIME) ** 2 / 10.0 / self.per_period)
        self.substeps = max(1, math.ceil((t1 - t0) / h - 1e-9))
        return super().period(t0, t1, tau)


def run_with(config: dict[str, Any], integrator: RungeKutta) -> Result:
    """The configuration's run with ``integrator`` as its plant."""
    e = Experiment.from_dict(config)
    sim = e._sim
    return simulate(
        e.faulty_controller(),
        e.reference,
        duration=sim.duration,
        plant=e.plant,
        disturbance=e.disturbance,
        integrator=integrator,
        q0=sim.initial_q,
        v0=sim.initial_v,
        v_max=sim.v_max,
        progress=False,
    )
