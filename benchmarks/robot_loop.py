"""Cost per step of the controller in a 1 kHz loop around a MuJoCo UR5.

Usage: ``python benchmarks/robot_loop.py [--duration 5] [--repeat 3]``

The loop of ``examples/mujoco_loop.py`` (MuJoCo damping and armature the
model lacks, the default sine from rest, the URDF torque limits inside the
controller), timed per iteration with ``time.perf_counter_ns``:

- ``step``: ``controller.step`` alone (Pinocchio's M and C v + G on the
  model, then the compiled law);
- ``loop``: the whole iteration, reference sample, step, torque copy into
  MuJoCo, ``mj_step``;
- ``step, limited``: the steps whose torque was limited (the scaling and
  conditioning branch), when there are any.

Median and 99th percentile [us] over all iterations of ``--repeat`` runs,
after ``warm_up()``; wall-clock time, so the percentiles include what the
shared machine does to a real-time loop.
"""

from __future__ import annotations

import argparse
import gc
import time

import mujoco
import numpy as np
from _common import print_table

from stsmc_pin.control import make_controller
from stsmc_pin.mujoco_plant import mujoco_model
from stsmc_pin.reference import SineReference
from stsmc_pin.robot import RobotModel

DAMPING = [2.0, 2.0, 1.0, 0.2, 0.2, 0.2]  # as examples/mujoco_loop.py [N m s/rad]
ARMATURE = [0.1, 0.1, 0.05, 0.01, 0.01, 0.01]  # [kg m^2]
KINDS = ("bf-sta", "bf-sta:implicit-dc", "fixed-sta", "ct-pd")


def timed_loop(robot: RobotModel, kind: str, duration: float) -> dict[str, np.ndarray]:
    """One run: per-iteration step and loop times [ns], and which steps were limited."""
    dt = 1e-3
    model = mujoco_model(robot, dt, damping=DAMPING, armature=ARMATURE)
    data = mujoco.MjData(model)
    reference = SineReference(0.3, 0.5, offset=robot.home(), nv=robot.nv)
    name, _, disc = kind.partition(":")
    controller = make_controller(name, robot, dt, discretization=disc or None, tau_max="urdf")
    controller.warm_up()
    data.qpos[:] = robot.home()
    mujoco.mj_forward(model, data)
    controller.reset(t0=data.time)
    n = int(round(duration / dt))
    step_ns = np.empty(n, dtype=np.int64)
    loop_ns = np.empty(n, dtype=np.int64)
    limited = np.empty(n, dtype=bool)
    clock, step, sample, mj_step = (
        time.perf_counter_ns,
        controller.step,
        reference.sample,
        mujoco.mj_step,
    )
    saturated = controller.signals.saturated
    qpos, qvel, qfrc = data.qpos, data.qvel, data.qfrc_applied
    for k in range(n):
        t0 = clock()
        q_ref, v_ref, a_ref = sample(data.time)
        t1 = clock()
        tau = step(data.time, qpos, qvel, q_ref, v_ref, a_ref)
        t2 = clock()
        qfrc[:] = tau
        mj_step(model, data)
        t3 = clock()
        step_ns[k] = t2 - t1
        loop_ns[k] = t3 - t0
        limited[k] = saturated.any()
    return {"step": step_ns, "loop": loop_ns, "limited": limited}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="loop time per run [s]")
    parser.add_argument("--repeat", type=int, default=3, help="runs per controller")
    args = parser.parse_args()
    robot = RobotModel.from_example("ur5")
    runs: dict[str, list[dict[str, np.ndarray]]] = {k: [] for k in KINDS}
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(args.repeat):  # interleaved: load drifts hit every controller alike
            for kind in KINDS:
                runs[kind].append(timed_loop(robot, kind, args.duration))
    finally:
        if gc_was_enabled:
            gc.enable()
    rows = []
    for kind, logs in runs.items():
        step = np.concatenate([r["step"] for r in logs]) / 1e3
        loop = np.concatenate([r["loop"] for r in logs]) / 1e3
        limited = np.concatenate([r["limited"] for r in logs])
        lim = step[limited]
        rows.append(
            [
                kind,
                float(np.median(step)),
                float(np.percentile(step, 99)),
                float(np.median(loop)),
                float(np.percentile(loop, 99)),
                f"{int(limited.sum())} of {limited.size}",
                float(np.median(lim)) if lim.size else "-",
            ]
        )
    print(
        f"UR5 in MuJoCo at 1 kHz, {args.repeat} x {args.duration:g} s per controller, "
        "wall-clock times per iteration [us]"
    )
    print_table(
        [
            "controller",
            "step median",
            "step p99",
            "loop median",
            "loop p99",
            "limited steps",
            "limited step median",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
