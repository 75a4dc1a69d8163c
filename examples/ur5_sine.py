"""UR5 tracking a six-joint sine, from its configuration file.

    python examples/ur5_sine.py [--duration 5] [--out DIR]

Loads ``ur5_sine.toml`` (next to this script) with
:class:`stsmc_pin.config.Experiment`, optionally shortens it, runs it and
prints the worst RMS error after 1 s. With ``--out`` it writes what
``stsmc-pin run`` writes (run.npz, metrics.json, config.toml, figures,
replay.html). Exits 1 if the run diverged.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stsmc_pin.config import Experiment, run_experiment

CONFIG = Path(__file__).with_name("ur5_sine.toml")


def main(argv: list[str] | None = None) -> int:
    """Run the configured experiment; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=None, help="write the outputs here")
    args = parser.parse_args(argv)

    experiment = Experiment.from_toml(CONFIG)
    if args.duration is not None:
        # Any table can be replaced; the rest of the resolved configuration is kept.
        simulation = {**experiment.config["simulation"], "duration": args.duration}
        experiment = experiment.with_changes({"simulation": simulation})
    if args.out is not None:
        result = run_experiment(experiment, args.out).result
    else:
        result = experiment.run()
    steady = result.t >= 1.0
    print(f"{experiment.robot.source.name}: {result.status} {result.message}")
    if steady.any():
        rms = np.sqrt(np.mean(result.e[steady] ** 2, axis=0))
        worst = int(np.argmax(rms))
        print(f"worst RMS error after 1 s: {rms[worst]:.2e} rad ({result.joint_names[worst]})")
    return 0 if result.completed else 1


if __name__ == "__main__":
    sys.exit(main())
