"""Runs per second of whole experiments with each plant integration, and their accuracy.

Usage: ``python benchmarks/plant_integration.py [--repeat N] [--cases ...]``

Each case is an :class:`~stsmc_pin.config.Experiment` at the configuration's
defaults (5 s at 1 kHz, BF-STA with the "paper" preset): the Panda (fingers
locked) and the UR5 tracking the default sine, and the paper's 2-link case.
Its plant is integrated

- ``rk4 0.1 ms``: 10 classic RK4 steps per sample, the default before the
  adaptive plant (``substeps = 10``);
- ``rk4 1 ms``: one RK4 step per sample (``substeps = 1``);
- ``dp54 <tol>``: the default, Dormand-Prince 5(4) adapted to
  ``plant_tolerance`` (and, for comparison, other tolerances).

runs interleaved (serial ``Experiment.run``, medians of process CPU and wall
time). ``max |q - q_ref|`` is the largest gap of the logged positions from a
reference run with 0.01 ms RK4 steps (``substeps = 100``; for the paper's
case steps also at most 1/40 of its disturbance's local period, which
0.01 ms steps do not resolve near t = 0: benchmarks/paper_start.py);
``... t >= 0.5 s`` the same after the first half second.
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import numpy as np
from _common import PANDA_FINGERS, ResolvingRK, print_table, run_with, timed

from stsmc_pin.config import DEFAULT_PLANT_TOLERANCE, Experiment

CASES: dict[str, dict[str, Any]] = {
    "panda": {"robot": {"example": "panda", "locked_joints": list(PANDA_FINGERS)}},
    "ur5": {"robot": {"example": "ur5"}},
    "paper": {},
}


def _with(config: dict[str, Any], **simulation: Any) -> Experiment:
    return Experiment.from_dict({**config, "simulation": simulation})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (median)")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument(
        "--tolerances", nargs="*", type=float, default=[1e-6, 1e-10], help="more dp54 rows"
    )
    args = parser.parse_args()
    rows = []
    for case in args.cases:
        config = CASES[case]
        experiments = {
            "rk4 0.1 ms (before)": _with(config, substeps=10),
            "rk4 1 ms": _with(config, substeps=1),
            f"dp54 {DEFAULT_PLANT_TOLERANCE:g} (default)": _with(config),
            **{f"dp54 {tol:g}": _with(config, plant_tolerance=tol) for tol in args.tolerances},
        }
        # The paper's disturbance turns faster than 0.01 ms steps resolve near t = 0:
        # its reference also resolves the disturbance's period (benchmarks/paper_start.py).
        reference = (
            run_with(_with(config).config, ResolvingRK(1e-5, 40.0))
            if case == "paper"
            else _with(config, substeps=100).run(progress=False)
        )
        late = reference.t >= 0.5
        wall: dict[str, list[float]] = {label: [] for label in experiments}
        cpu: dict[str, list[float]] = {label: [] for label in experiments}
        results = {}
        for _ in range(args.repeat):  # interleaved: load drifts hit every row alike
            for label, experiment in experiments.items():
                w, c, results[label] = timed(lambda e=experiment: e.run(progress=False))
                wall[label].append(w)
                cpu[label].append(c)
        base = "rk4 0.1 ms (before)"
        for label in experiments:
            result = results[label]
            gap = np.abs(result.q - reference.q)
            mc, mw = statistics.median(cpu[label]), statistics.median(wall[label])
            rows.append(
                [
                    case,
                    label,
                    result.meta["aba_calls"],
                    1.0 / mc,
                    1.0 / mw,
                    f"{statistics.median(cpu[base]) / mc:.2f} / {statistics.median(wall[base]) / mw:.2f}",
                    f"{gap.max():.1e}",
                    f"{gap[late].max():.1e}",
                    result.status,
                ]
            )
    print(f"5 s at 1 kHz, BF-STA, serial Experiment.run; medians of {args.repeat} runs")
    print_table(
        [
            "case",
            "plant",
            "ABA calls",
            "runs/s (cpu)",
            "runs/s (wall)",
            "x before (cpu / wall)",
            "max |q - q_ref| [rad]",
            "... t >= 0.5 s",
            "status",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
