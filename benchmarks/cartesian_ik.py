"""Cost of solving a task-space path into a joint reference (pink IK at the control rate).

    python benchmarks/cartesian_ik.py [--duration 1.0] [--repeat 3]

For the UR5 (``tool0``) and the Panda (``panda_hand_tcp``) drawing a circle
of 5 cm radius at 0.5 Hz through where the frame starts, prints the median
over ``repeat`` solves of the CPU time per control sample (1 kHz), and the
same for a closed-loop simulation of the path, so the two compare in one
run. The IK cache is cleared before every solve.
"""

from __future__ import annotations

import argparse
import statistics
from functools import partial

import numpy as np
from _common import load_robot, print_table, timed

from stsmc_pin import RobotModel, cartesian
from stsmc_pin.cartesian import TaskSpaceReference
from stsmc_pin.control import make_controller
from stsmc_pin.simulate import simulate
from stsmc_pin.task_space import frame_poses

CASES = {
    "ur5": ("tool0", np.array([0.0, -1.2, 1.2, -1.57, -1.57, 0.0])),
    "panda": ("panda_hand_tcp", None),
}


def solve(robot: RobotModel, frame: str, q0: np.ndarray, duration: float) -> TaskSpaceReference:
    """The circle through the frame's initial position, solved afresh (cache cleared)."""
    cartesian._CACHE.clear()
    start = frame_poses(robot.model, frame, q0[None])[0][0]
    return cartesian.circle_reference(
        robot, frame, start - [0.05, 0.0, 0.0], 0.05, duration=duration, q0=q0
    )


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="path length [s]")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for name, (frame, q0) in CASES.items():
        robot = load_robot(name)
        q_init = robot.home() if q0 is None else q0
        plant = robot.perturbed(1.2)
        ik, loop = [], []
        for _ in range(args.repeat):
            _, cpu, reference = timed(partial(solve, robot, frame, q_init, args.duration))
            n = len(reference.t)
            ik.append(cpu / n * 1e3)
            run = partial(
                simulate,
                make_controller("bf-sta", robot, 1e-3),
                reference,
                duration=args.duration,
                plant=plant,
                substeps=10,
                q0=q_init,
                progress=False,
            )
            loop.append(timed(run)[1] / n * 1e3)
        ik_ms, loop_ms = statistics.median(ik), statistics.median(loop)
        rows.append([name, frame, n, ik_ms, loop_ms, ik_ms / loop_ms])
    print_table(
        ["robot", "frame", "samples", "IK [ms/sample]", "closed loop [ms/sample]", "IK / loop"],
        rows,
    )


if __name__ == "__main__":
    main()
