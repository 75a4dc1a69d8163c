"""The torque a run starts with: peak |tau| over the effort limits, blended or not.

Usage: ``python benchmarks/start_torque.py [--duration 1.0] [--blend 0 0.5 1]``

For every example configuration and a file naming only a robot (the UR5,
the Panda), the first ``--duration`` seconds with no torque limit, once per
``[reference] blend`` value: the worst joint's peak ``|tau|`` as a fraction
of its URDF effort limit, and the peak ``|v|``. The paper's case keeps its
own start (it is not blended: its default ``blend`` is 0), so every row
of it shows the same numbers.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from stsmc_pin import Experiment
from stsmc_pin.config import read_toml

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def cases() -> dict[str, tuple[dict[str, Any], Path | None]]:
    """Name -> (configuration tables, folder relative paths resolve from)."""
    out: dict[str, tuple[dict[str, Any], Path | None]] = {
        "ur5, defaults": ({"robot": {"example": "ur5"}}, None),
        "panda, defaults": ({"robot": {"example": "panda", "locked_joints": FINGERS}}, None),
    }
    for path in sorted(EXAMPLES.glob("*.toml")):
        out[path.name] = (read_toml(path), EXAMPLES)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--blend", type=float, nargs="+", default=[0.0, 0.5], help="[s]")
    args = parser.parse_args()
    print(
        "| configuration | blend [s] | status | peak abs(tau) / effort limit | joint | peak abs(v) [rad/s] |"
    )
    print("|---|---|---|---|---|---|")
    for name, (data, base) in cases().items():
        for blend in args.blend:
            tables = {table: dict(entries) for table, entries in data.items()}
            tables.setdefault("simulation", {}).update(duration=args.duration, torque_limit="none")
            if tables.get("reference", {}).get("kind") != "paper":
                tables.setdefault("reference", {})["blend"] = blend
            experiment = Experiment.from_dict(tables, base)
            result = experiment.run(progress=False)
            ratio = np.abs(result.tau).max(axis=0) / experiment.robot.effort_limit
            joint = experiment.robot.joint_names[int(ratio.argmax())]
            used = experiment.config["reference"]["blend"]
            print(
                f"| {name} | {used:g} | {result.status} | {ratio.max():.3f} | {joint} "
                f"| {np.abs(result.v).max():.2f} |"
            )


if __name__ == "__main__":
    main()
