"""The paper's 2-link case with the Python API, piece by piece.

    python examples/paper_2link.py [--duration 5] [--rate 1000]

The same run as ``stsmc-pin run examples/paper_2link.toml``: the packaged
2-link arm, q_ref = [sin(pi t), cos(pi t)], the paper's disturbance,
q(0) = [0, 0], the BF-STA-TSMC with the "paper" preset. Prints the settle
times and the RMS error after 1 s per joint; exits 1 if the run diverged.
"""

from __future__ import annotations

import argparse
import sys

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.disturbance import PaperDisturbance
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.reference import PaperReference
from stsmc_pin.simulate import simulate


def main(argv: list[str] | None = None) -> int:
    """Run the case and print its metrics; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    args = parser.parse_args(argv)

    robot = RobotModel.default()  # the paper's arm, g = 9.8 m/s^2
    dt = 1.0 / args.rate
    controller = make_controller("bf-sta", robot, dt, discretization="implicit", preset="paper")
    result = simulate(
        controller,
        PaperReference(),
        duration=args.duration,
        disturbance=PaperDisturbance(robot.nv),
        plant_tolerance=1e-9,  # the plant's local error per step [rad, rad/s]
        q0=[0.0, 0.0],
        v0=[0.0, 0.0],
    )
    metrics = compute_metrics(result)
    print(f"status: {result.status} {result.message}")
    for j, name in enumerate(result.joint_names):
        settle = metrics["settle_time"]["0.01"][j]
        rms = metrics["rms_error"][j]
        print(
            f"{name}: settles to 0.01 rad at {settle if settle is None else f'{settle:.3f}'} s, "
            f"RMS error after 1 s {rms if rms is None else f'{rms:.2e}'} rad"
        )
    return 0 if result.completed else 1


if __name__ == "__main__":
    sys.exit(main())
