"""The floor of a control step: Pinocchio's calls from Python, per robot.

Usage: ``python benchmarks/pinocchio_floor.py [--repeat N]``

Prints the median CPU time of one call of ``crba``, ``nonLinearEffects`` and
``aba`` (default local convention, and the world convention the package's
plant uses) [us], called from Python on a fixed state, and the floor of one
closed-loop sample of a computed-torque-style controller with an RK4 plant
(crba + nle + 4 aba).
"""

from __future__ import annotations

import argparse

import pinocchio as pin
from _common import ROBOT_NAMES, benchmark_state, load_robot, per_call_us_many, print_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="batches per figure (median)")
    parser.add_argument("--number", type=int, default=20000, help="calls per batch")
    args = parser.parse_args()

    rows = []
    for name in ROBOT_NAMES:
        robot = load_robot(name)
        model, data = robot.model, robot.data
        q, v, tau = benchmark_state(robot)
        us = per_call_us_many(
            {
                "crba": lambda m=model, d=data, q=q: pin.crba(m, d, q),
                "nle": lambda m=model, d=data, q=q, v=v: pin.nonLinearEffects(m, d, q, v),
                "aba": lambda m=model, d=data, q=q, v=v, u=tau: pin.aba(m, d, q, v, u),
                "aba world": lambda m=model, d=data, q=q, v=v, u=tau: pin.aba(
                    m, d, q, v, u, pin.Convention.WORLD
                ),
            },
            args.number,
            args.repeat,
        )
        crba, nle, aba, aba_world = us["crba"], us["nle"], us["aba"], us["aba world"]
        rows.append([name, robot.nv, crba, nle, aba, aba_world, crba + nle, crba + nle + 4 * aba])
    print(
        f"Pinocchio {pin.__version__}, CPU time, medians of {args.repeat} batches "
        f"of {args.number} calls"
    )
    print_table(
        [
            "robot",
            "nv",
            "crba [us]",
            "nle [us]",
            "aba [us]",
            "aba world [us]",
            "crba+nle [us]",
            "crba+nle+4 aba [us]",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
