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
from _common import ROBOT_NAMES, benchmark_state, load_robot, per_call_us, print_table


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
        crba = per_call_us(lambda: pin.crba(model, data, q), args.number, args.repeat)  # noqa: B023
        nle = per_call_us(
            lambda: pin.nonLinearEffects(model, data, q, v),  # noqa: B023
            args.number,
            args.repeat,
        )
        aba = per_call_us(
            lambda: pin.aba(model, data, q, v, tau),  # noqa: B023
            args.number,
            args.repeat,
        )
        aba_world = per_call_us(
            lambda: pin.aba(model, data, q, v, tau, pin.Convention.WORLD),  # noqa: B023
            args.number,
            args.repeat,
        )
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
