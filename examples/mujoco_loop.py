"""The package's controller in your own 1 kHz loop: a MuJoCo UR5 it does not fully know.

    pip install "stsmc_pin[mujoco]"
    python examples/mujoco_loop.py [--duration 5] [--kind bf-sta]

MuJoCo integrates a UR5 built from the same URDF, plus joint damping and
armature (rotor inertia) that the controller's Pinocchio model leaves out.
The loop is what you would write on hardware: read q and v, sample the
reference, call ``controller.step``, send the torque, advance. It starts at
rest at home on the default sine (the reference moves at 0.94 rad/s at
t = 0), so the torque starts at the URDF effort limits, which the controller
knows and respects. Prints the tracking error and exits 1 if a joint left
its velocity limit.

The rules it follows (docs/robot-loop.md):

* ``warm_up()`` before the loop: the first step would otherwise compile;
* ``reset(t0=...)`` with the loop's clock at its start (here MuJoCo's time):
  the gain ramp runs on the time since then;
* the returned torque is the controller's own buffer, overwritten by the
  next step: it is copied into MuJoCo's ``qfrc_applied`` at once.
"""

from __future__ import annotations

import argparse

import numpy as np

from stsmc_pin.control import make_controller
from stsmc_pin.mujoco_plant import mujoco_model
from stsmc_pin.reference import SineReference
from stsmc_pin.robot import RobotModel

RATE = 1000.0  # control rate [Hz]
#: What MuJoCo adds and the controller's model lacks, per joint (shoulder pan
#: ... wrist 3): viscous damping [N m s/rad] and armature [kg m^2].
DAMPING = [2.0, 2.0, 1.0, 0.2, 0.2, 0.2]
ARMATURE = [0.1, 0.1, 0.05, 0.01, 0.01, 0.01]


def run(duration: float, kind: str) -> dict[str, np.ndarray]:
    """Run the loop for ``duration`` [s]; the logged ``t``, ``e``, ``v``, ``tau``."""
    import mujoco

    robot = RobotModel.from_example("ur5")
    dt = 1.0 / RATE
    model = mujoco_model(robot, dt, damping=DAMPING, armature=ARMATURE)
    data = mujoco.MjData(model)
    # The configurations' default sine: 0.3 rad, 0.5 Hz about home.
    reference = SineReference(0.3, 0.5, offset=robot.home(), nv=robot.nv)
    controller = make_controller(kind, robot, dt, tau_max="urdf")
    controller.warm_up()

    data.qpos[:] = robot.home()
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    controller.reset(t0=data.time)
    n = int(round(duration * RATE))
    log = {k: np.empty((n, robot.nv)) for k in ("e", "v", "tau")}
    for k in range(n):
        t = data.time
        q_ref, v_ref, a_ref = reference.sample(t)
        tau = controller.step(t, data.qpos, data.qvel, q_ref, v_ref, a_ref)
        data.qfrc_applied[:] = tau  # copied: tau is overwritten by the next step
        log["e"][k] = data.qpos - q_ref
        log["v"][k] = data.qvel
        log["tau"][k] = tau
        mujoco.mj_step(model, data)
    log["t"] = np.arange(n) * dt
    return log


def main(argv: list[str] | None = None) -> int:
    """Run the loop and print its tracking error; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="loop time [s]")
    parser.add_argument(
        "--kind", default="bf-sta", choices=("bf-sta", "fixed-sta", "ct-pd"), help="controller"
    )
    args = parser.parse_args(argv)
    log = run(args.duration, args.kind)
    robot = RobotModel.from_example("ur5")
    e, t = np.abs(log["e"]), log["t"]
    v_ratio = float(np.max(np.abs(log["v"]) / robot.velocity_limit))
    tau_ratio = float(np.max(np.abs(log["tau"]) / robot.effort_limit))
    ok = v_ratio <= 1.0
    print(f"ur5 in MuJoCo, {args.kind} at {RATE:g} Hz: {'completed' if ok else 'limit_exceeded'}")
    print(f"peak |v| / velocity limit {v_ratio:.2f}, peak |tau| / effort limit {tau_ratio:.2f}")
    for start in (0.5, 1.0, 2.0):
        window = t >= start
        if window.any():
            rms = np.sqrt(np.mean(e[window] ** 2, axis=0))
            print(f"worst-joint RMS error after {start:g} s: {rms.max():.2e} rad")
    print(f"worst-joint |e| at the end: {e[-1].max():.2e} rad")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
