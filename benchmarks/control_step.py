"""One control step of each controller against the Pinocchio calls it makes.

Usage: ``python benchmarks/control_step.py [--repeat N] [--number N]``

Every controller of the package calls ``crba`` and ``nonLinearEffects`` once
per step; their sum is the floor of a step written in Python. The table gives
the median time of one ``controller.step`` and its ratio to that floor (the
target is at most 3x), measured in the same run, on a state near the
reference so the sliding-mode branches taken are the usual ones.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from _common import ROBOT_NAMES, load_robot, per_call_us_many, print_table

from stsmc_pin.control import make_controller
from stsmc_pin.reference import SineReference

CONTROLLERS = (
    ("bf-sta", "implicit"),
    ("bf-sta", "implicit-dc"),
    ("bf-sta", "explicit"),
    ("fixed-sta", "implicit"),
    ("ct-pd", None),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="batches per figure (median)")
    parser.add_argument("--number", type=int, default=5000, help="steps per batch")
    args = parser.parse_args()
    dt = 1e-3
    rows = []
    for name in ROBOT_NAMES:
        robot = load_robot(name)
        model, data = robot.model, robot.data
        reference = SineReference(0.3, 0.5, offset=robot.home(), nv=robot.nv)
        q_ref, v_ref, a_ref = (x.copy() for x in reference.sample(0.7))
        rng = np.random.default_rng(1)
        q = q_ref + rng.uniform(-0.01, 0.01, robot.nv)
        v = v_ref + rng.uniform(-0.05, 0.05, robot.nv)
        fns: dict[str, Callable[[], object]] = {
            "crba": lambda m=model, d=data, q=q: pin.crba(m, d, q),
            "nle": lambda m=model, d=data, q=q, v=v: pin.nonLinearEffects(m, d, q, v),
        }
        labels = []
        for kind, discretization in CONTROLLERS:
            controller = make_controller(kind, robot, dt, discretization=discretization)
            controller.reset()
            label = kind if discretization is None else f"{kind} {discretization}"
            labels.append(label)
            # At t = 0.7 s, past t1 = 0.5 s: the barrier branch of the BF-STA gains runs.
            fns[label] = lambda c=controller, q=q, v=v: c.step(0.7, q, v, q_ref, v_ref, a_ref)  # noqa: B023
        us = per_call_us_many(fns, args.number, args.repeat)
        floor = us["crba"] + us["nle"]
        for label in labels:
            rows.append([name, label, us[label], floor, us[label] / floor])
    print(
        f"CPU time, medians of {args.repeat} batches of {args.number} steps; "
        "target: step <= 3x floor"
    )
    print_table(["robot", "controller", "step [us]", "crba+nle [us]", "x floor"], rows)


if __name__ == "__main__":
    main()
