"""The paper case's first half second: each plant integration against one that resolves the disturbance.

Usage: ``python benchmarks/paper_start.py [--duration S] [--per-period K]``

The paper's disturbance ``sin(20 / (pi t))`` (argument held for t < 1 ms)
turns at ``20 / (pi t^2)`` rad/s: its period is ``pi^2 t^2 / 10``, 1 us at
t = 1 ms and 1 ms at t = 32 ms. A fixed step longer than a fraction of that
period samples it at arbitrary phases (aliasing), and so does an adaptive
step, whose error estimate sees the disturbance only at its stage times.
The reference here is classic RK4 whose step is at most ``h0`` (0.01 ms)
and at most ``1/K`` of the disturbance's local period at the step's start
(:class:`ResolvingRK`; K = 40 by default): about ``10 K / pi^2 / t_0``
extra steps from ``t_0 = 1 ms`` on, some 40,000. Its own convergence is
shown by the same run with ``K / 2``, and with ``h0`` = 0.1 ms (the
cheaper reference the tests use).

For the demo's runs (BF-STA implicit 1 kHz, explicit 10 kHz), the largest
``|q - q_ref|`` [rad] over three windows, for the former default (ten 0.1 ms
RK4 steps per 1 ms sample), the default adaptive plant, fixed 0.01 ms steps
and the reference's halved variants; then the comparison-table cells of
each (RMS error and largest error after 1 s, as the demo prints them).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _common import ResolvingRK, print_table, run_with

from stsmc_pin.config import DEFAULT_PLANT_TOLERANCE, paper_case_config
from stsmc_pin.integrators import AdaptiveRK, FixedStepRK, RungeKutta
from stsmc_pin.metrics import compute_metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s] (5)")
    parser.add_argument("--per-period", type=float, default=40.0, help="reference K (40)")
    args = parser.parse_args()
    k = args.per_period
    windows = ((0.0, 0.1), (0.1, 0.5), (0.5, math.inf))
    cells = []
    for label, disc, rate in (
        ("implicit 1 kHz", "implicit", 1e3),
        ("explicit 10 kHz", "explicit", 1e4),
    ):
        config = paper_case_config("bf-sta", rate, disc, duration=args.duration)

        plants: dict[str, RungeKutta] = {
            f"reference (rk4 <= 0.01 ms and period/{k:g})": ResolvingRK(1e-5, k),
            f"reference, period/{k / 2:g}": ResolvingRK(1e-5, k / 2),
            f"rk4 <= 0.1 ms and period/{k / 2:g}": ResolvingRK(1e-4, k / 2),
            "rk4 0.1 ms (former default)": FixedStepRK(max(1, round(1.0 / rate / 1e-4))),
            "rk4 0.01 ms": FixedStepRK(round(1.0 / rate / 1e-5)),
            **{
                f"dp54 {tol:g}{' (default)' if tol == DEFAULT_PLANT_TOLERANCE else ''}": AdaptiveRK(
                    tol
                )
                for tol in (1e-6, DEFAULT_PLANT_TOLERANCE, 1e-9, 1e-10, 1e-12)
            },
        }
        results = {}
        for name, integrator in plants.items():
            t0 = time.process_time()
            results[name] = run_with(config, integrator)
            results[name].meta["cpu"] = time.process_time() - t0
        ref = results[next(iter(plants))]
        rows = []
        for name, result in results.items():
            gap = np.max(np.abs(result.q - ref.q), axis=1)
            spans = [float(np.max(gap[(ref.t >= a) & (ref.t < b)])) for a, b in windows]
            rows.append(
                [name, result.meta["aba_calls"], f"{result.meta['cpu']:.1f}"]
                + [f"{s:.1e}" for s in spans]
            )
            m = compute_metrics(result)
            cells.append(
                [label, name]
                + [f"{x:.3g}" for x in m["rms_error"]]
                + [f"{x:.3g}" for x in m["max_error"]]
            )
        print(f"BF-STA {label}, {args.duration:g} s: max |q - q_ref| [rad], q_ref = first row")
        print_table(
            ["plant", "ABA calls", "cpu [s]", "t < 0.1 s", "0.1 <= t < 0.5 s", "t >= 0.5 s"], rows
        )
        print()
    print("comparison-table cells after 1 s [rad]")
    print_table(["run", "plant", "RMS q1", "RMS q2", "max q1", "max q2"], cells)


if __name__ == "__main__":
    main()
