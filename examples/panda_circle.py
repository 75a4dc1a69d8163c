"""Franka Panda (fingers locked) drawing a circle with its tool centre point, from Python.

    python examples/panda_circle.py [--duration 5]

Builds with the Python API what ``panda_circle.toml`` describes: a circle
10 cm across at 0.5 Hz on a vertical plane, through where the tool centre
point is at home, turned into a joint reference by differential IK (pink;
``pip install "stsmc_pin[task]"``), tracked with a plant 20 % heavier than
the model. Prints the RMS of the tool's position and orientation errors
after 1 s; exits 1 if the run diverged.
"""

from __future__ import annotations

import argparse
import sys

from stsmc_pin import RobotModel, compute_metrics, make_reference
from stsmc_pin.control import make_controller
from stsmc_pin.simulate import simulate
from stsmc_pin.task_space import frame_poses

FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
FRAME = "panda_hand_tcp"


def main(argv: list[str] | None = None) -> int:
    """Run the Panda circle and print its task-space errors; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    robot = RobotModel.from_example("panda", locked_joints=FINGERS)  # 7 joints
    home = robot.home()
    start = frame_poses(robot.model, FRAME, home[None])[0][0]  # [m], the tool at home
    reference = make_reference(
        "circle",
        robot,
        frame=FRAME,
        center=start - [0.0, 0.0, 0.05],  # 5 cm below: the circle passes through the tool
        radius=0.05,  # [m]
        normal=[1.0, 0.0, 0.0],  # a vertical plane facing the robot
        frequency=0.5,  # [Hz]
        duration=args.duration,  # [s], the path is solved for the run
        q0=home,
    )
    controller = make_controller("bf-sta", robot, 1e-3)  # default discretization, "paper" preset
    result = simulate(
        controller,
        reference,
        duration=args.duration,
        plant=robot.perturbed(1.2),  # the true arm is 20 % heavier than the model
        plant_tolerance=1e-9,  # the plant integrated to the default tolerance
        q0=home,
        torque_limit="urdf",
    )
    print(f"status: {result.status} {result.message}")
    metrics = compute_metrics(result)
    if metrics["ee_position_rms"] is not None:
        print(
            f"{FRAME}: RMS position error after 1 s {metrics['ee_position_rms']:.2e} m, "
            f"orientation {metrics['ee_orientation_rms']:.2e} rad"
        )
    return 0 if result.completed else 1


if __name__ == "__main__":
    sys.exit(main())
