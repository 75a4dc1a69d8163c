"""One RK4 plant step alone: the package's two plant steps against MuJoCo's.

Usage: ``python benchmarks/plant_step.py [--repeat N] [--number N]``

The closed loop spends most of its time in the plant: four ABA calls per
RK4 step. This isolates that part, one 1 ms RK4 step with the torque held:
the package's pure-Python step, its compiled step (when built), MuJoCo's
``mj_step`` with its RK4 integrator on the same URDF (when installed), and
the floor of four ``pin.aba`` calls from Python (world convention, as the
package's plant uses). CPU time, medians.
"""

from __future__ import annotations

import argparse
import importlib
import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from _common import ROBOT_NAMES, benchmark_state, load_robot, per_call_us_many, print_table

# The module, not the function stsmc_pin.simulate that the package exports.
simulate_module = importlib.import_module("stsmc_pin.simulate")

try:
    import mujoco
    from _mujoco import mujoco_model
except ImportError:  # the bench extra is optional
    mujoco = None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="batches per figure (median)")
    parser.add_argument("--number", type=int, default=5000, help="steps per batch")
    args = parser.parse_args()
    h = 1e-3
    compiled = simulate_module._RK4
    rows = []
    for name in ROBOT_NAMES:
        robot = load_robot(name)
        model, data = robot.model, robot.data
        q, v, tau = benchmark_state(robot)
        x0 = np.concatenate([q, v * 0.0])  # at rest, so repeated steps stay bounded
        tau = tau * 0.0
        fns: dict[str, Callable[[], object]] = {
            "aba": lambda m=model, d=data, q=q, v=v, u=tau: pin.aba(
                m, d, q, v, u, pin.Convention.WORLD
            )
        }
        for label, kernel in (("python", None), ("compiled", compiled)):
            if label == "compiled" and compiled is None:
                continue
            simulate_module._RK4 = kernel
            try:
                advance, _, _ = simulate_module._plant_step(robot, x0, h, 1, math.inf)
            finally:
                simulate_module._RK4 = compiled
            fns[label] = lambda a=advance, u=tau: a(0.0, u, None)
        if mujoco is not None:
            mj_model = mujoco_model(robot, h)
            mj_data = mujoco.MjData(mj_model)
            mj_data.qpos[:] = q
            fns["mujoco"] = lambda m=mj_model, d=mj_data: mujoco.mj_step(m, d)
        us = per_call_us_many(fns, args.number, args.repeat)
        row = [
            name,
            robot.nv,
            4 * us["aba"],
            us["python"],
            us.get("compiled", "not built"),
            us.get("mujoco", "not installed"),
        ]
        rows.append(row)
    print(
        f"one RK4 step of 1 ms, torque held; CPU time, medians of {args.repeat} batches of {args.number}"
    )
    print_table(
        [
            "robot",
            "nv",
            "4 pin.aba (world) from Python [us]",
            "package python rk4 [us]",
            "package compiled rk4 [us]",
            "mujoco mj_step rk4 [us]",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
