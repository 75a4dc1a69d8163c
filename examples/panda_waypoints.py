"""Franka Panda (fingers locked) following waypoints with 20 % model error.

    python examples/panda_waypoints.py [--duration 5]

Builds with the Python API what ``panda_waypoints.toml`` describes: the
controller uses the nominal model, the simulated plant has every body's mass
and inertia 1.2 times larger, the waypoints are joined by a clamped cubic
spline, and the torques are clipped at the URDF effort limits. Prints the
RMS error after 1 s per joint; exits 1 if the run diverged.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.reference import WaypointsReference
from stsmc_pin.simulate import simulate

FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def main(argv: list[str] | None = None) -> int:
    """Run the Panda case and print its errors; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    robot = RobotModel.from_example("panda", locked_joints=FINGERS)  # 7 joints
    plant = robot.perturbed(1.2)  # the true arm is 20 % heavier than the model
    home = robot.home()  # the middle of each joint's range: the first and last waypoint
    waypoints = np.array(
        [
            home,
            [0.5, -0.4, 0.3, -2.0, 0.4, 2.2, 0.6],
            [-0.4, 0.3, -0.3, -1.2, -0.4, 1.5, -0.5],
            [0.2, 0.5, 0.2, -1.8, 0.3, 2.4, 0.3],
            home,
        ]
    )  # [rad], one row per time
    reference = WaypointsReference([0.0, 1.0, 2.0, 3.0, 4.0], waypoints, bc_type="clamped")
    controller = make_controller("bf-sta", robot, 1e-3)  # default discretization, "paper" preset
    result = simulate(
        controller,
        reference,
        duration=args.duration,
        plant=plant,
        plant_tolerance=1e-9,
        q0=home,
        torque_limit="urdf",
    )
    print(f"status: {result.status} {result.message}")
    steady = result.t >= 1.0
    if steady.any():
        rms = np.sqrt(np.mean(result.e[steady] ** 2, axis=0))
        for name, value in zip(result.joint_names, rms, strict=True):
            print(f"{name}: RMS error after 1 s {value:.2e} rad")
    return 0 if result.completed else 1


if __name__ == "__main__":
    sys.exit(main())
