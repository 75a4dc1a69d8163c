"""One control period of the plant alone: the package's integrators against MuJoCo's RK4.

Usage: ``python benchmarks/plant_step.py [--repeat N] [--number N]``

The closed loop spends most of its time in the plant: one ABA call per
stage. This isolates one 1 ms period with the torque held, from rest: the
package's fixed RK4 step (``substeps = 1``, 4 ABA calls), its adaptive
Dormand-Prince 5(4) at the default tolerance (one step of 7 ABA calls when
it meets the tolerance, as here), MuJoCo's ``mj_step`` with its RK4
integrator on the same URDF (when installed), and the floors of 4 and 7
``pin.aba`` calls from Python (world convention, as the package's plant
uses). CPU time, medians.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from _common import ROBOT_NAMES, benchmark_state, load_robot, per_call_us_many, print_table

from stsmc_pin.config import DEFAULT_PLANT_TOLERANCE
from stsmc_pin.integrators import AdaptiveRK, FixedStepRK, RungeKutta
from stsmc_pin.plant import forward_dynamics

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
    rows = []
    for name in ROBOT_NAMES:
        robot = load_robot(name)
        model, data = robot.model, robot.data
        q, v, tau = benchmark_state(robot)
        x0 = np.concatenate([q, v * 0.0])  # at rest, so repeated periods stay bounded
        tau = tau * 0.0

        def aba(m: object = model, d: object = data, q: object = q, u: object = tau) -> object:
            return pin.aba(m, d, q, u, u, pin.Convention.WORLD)  # at rest: v = tau = 0

        fns: dict[str, Callable[[], object]] = {
            "4 aba": lambda f=aba: [f() for _ in range(4)],
            "7 aba": lambda f=aba: [f() for _ in range(7)],
        }
        for label, integrator in (
            ("rk4", FixedStepRK(1)),
            ("dp54", AdaptiveRK(DEFAULT_PLANT_TOLERANCE)),
        ):
            integrator.reset(forward_dynamics(robot), x0)
            fns[label] = lambda i=integrator, u=tau: _period(i, u, h)
        if mujoco is not None:
            mj_model = mujoco_model(robot, h)
            mj_data = mujoco.MjData(mj_model)
            mj_data.qpos[:] = q
            fns["mujoco"] = lambda m=mj_model, d=mj_data: mujoco.mj_step(m, d)
        us = per_call_us_many(fns, args.number, args.repeat)
        mj = us.get("mujoco")
        rows.append(
            [
                name,
                robot.nv,
                us["4 aba"],
                us["rk4"],
                "not installed" if mj is None else mj,
                "n/a" if mj is None else f"{us['rk4'] / mj:.2f}",
                us["7 aba"],
                us["dp54"],
            ]
        )
    print(
        f"one 1 ms period, torque held; CPU time, medians of {args.repeat} batches of {args.number}"
    )
    print_table(
        [
            "robot",
            "nv",
            "4 pin.aba [us]",
            "package rk4 [us]",
            "mujoco mj_step rk4 [us]",
            "rk4 / mujoco",
            "7 pin.aba [us]",
            f"package dp54 {DEFAULT_PLANT_TOLERANCE:g} [us]",
        ],
        rows,
    )


def _period(integrator: RungeKutta, tau: np.ndarray, h: float) -> None:
    """One period of ``integrator`` (its clock only moves forward)."""
    t = integrator.steps * h
    integrator.period(t, t + h, tau)


if __name__ == "__main__":
    main()
