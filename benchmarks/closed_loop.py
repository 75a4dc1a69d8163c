"""The closed loop, wall time per simulated second, side by side with peers.

Usage: ``python benchmarks/closed_loop.py [--duration S] [--repeat N] [--robots ...]``

Each robot tracks a sine around its home configuration at 1 kHz with one RK4
step per sample (10 s simulated by default), with the loops below run
interleaved so the machine's load hits them alike:

- ``reference``: the plain Python loop of ``reference_loop.py`` (written for
  clarity) with its own computed-torque PD;
- ``package``: :func:`stsmc_pin.simulate.simulate` with the package's
  computed-torque PD (same gains) or its default BF-STA, logging everything it
  logs; ``rk4`` is its plant with one classic RK4 step per sample (as the
  other loops), ``dp54 <tolerance>`` its error-controlled plant at the
  configuration's default tolerance (Dormand-Prince 5(4), 7 ABA calls per
  sample where one step meets the tolerance);
- ``mujoco rk4``: MuJoCo stepping the same URDF with its RK4 integrator
  (``mj_step``), driven by the same package controller and reference,
  logging q, v, tau (needs the ``bench`` extra; skipped without it).

Figures are medians of wall and process CPU time per simulated second
[ms/s]; ratios are taken between medians of the same run, on CPU time (the
steadier on a shared machine) and on wall time. ``max |q - q_ref|`` is the
largest gap between the run's logged positions and the plain reference loop's
with the same law (the package's CT-PD rows must be at round-off level).
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable

import numpy as np
from _common import ROBOT_NAMES, load_robot, print_table, sine_reference, timed
from reference_loop import ReferenceComputedTorque, reference_closed_loop

from stsmc_pin.config import DEFAULT_PLANT_TOLERANCE
from stsmc_pin.control import make_controller
from stsmc_pin.reference import SineReference
from stsmc_pin.simulate import simulate

try:
    import mujoco
    from _mujoco import max_acceleration_gap, mujoco_closed_loop, mujoco_model
except ImportError:  # the bench extra is optional
    mujoco = None

KP, KD = 100.0, 20.0
AMPLITUDE, FREQUENCY = 0.3, 0.5


def _package(controller: object, **kwargs: object) -> Callable[[], np.ndarray]:
    def run() -> np.ndarray:
        return simulate(controller, **kwargs).q  # type: ignore[arg-type]

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (median)")
    parser.add_argument("--robots", nargs="+", default=list(ROBOT_NAMES), choices=ROBOT_NAMES)
    args = parser.parse_args()
    T, dt = args.duration, 1e-3

    rows = []
    notes = []
    for name in args.robots:
        robot = load_robot(name)
        plant = robot.copy()
        reference = SineReference(
            AMPLITUDE, FREQUENCY, phase=np.linspace(0.0, np.pi / 2, robot.nv), offset=robot.home()
        )
        q0 = reference.sample(0.0)[0] + 0.05
        v0 = np.zeros(robot.nv)
        common = dict(reference=reference, duration=T, plant=plant, q0=q0, v0=v0, progress=False)
        laws = {
            "ct-pd": make_controller("ct-pd", robot, dt, kp=KP, kd=KD),
            "bf-sta": make_controller("bf-sta", robot, dt),
        }
        runs: dict[str, Callable[[], np.ndarray]] = {
            "ct-pd reference": lambda robot=robot, plant=plant, q0=q0, v0=v0: (
                reference_closed_loop(
                    plant,
                    ReferenceComputedTorque(robot, KP, KD),
                    sine_reference(robot, AMPLITUDE, FREQUENCY),
                    q0,
                    v0,
                    dt,
                    T,
                ).q
            ),
            "bf-sta reference": lambda robot=robot, plant=plant, q0=q0, v0=v0: (
                reference_closed_loop(
                    plant,
                    make_controller("bf-sta", robot, dt),
                    sine_reference(robot, AMPLITUDE, FREQUENCY),
                    q0,
                    v0,
                    dt,
                    T,
                ).q
            ),
        }
        mj_model = mujoco_model(robot, dt) if mujoco is not None else None
        for law, controller in laws.items():
            runs[f"{law} package, rk4"] = _package(controller, substeps=1, **common)
            runs[f"{law} package, dp54 {DEFAULT_PLANT_TOLERANCE:g}"] = _package(
                controller, plant_tolerance=DEFAULT_PLANT_TOLERANCE, **common
            )
            if mj_model is not None:
                runs[f"{law} mujoco rk4"] = (
                    lambda m=mj_model, c=controller, r=reference, q0=q0, v0=v0: mujoco_closed_loop(
                        m, c, r, q0, v0, T
                    )[0]
                )
        if mj_model is not None:
            gap = max_acceleration_gap(robot, mj_model)
            notes.append(f"{name}: |a_mujoco - a_pinocchio| <= {gap:.0e} on random states")

        wall: dict[str, list[float]] = {label: [] for label in runs}
        cpu: dict[str, list[float]] = {label: [] for label in runs}
        q_logged: dict[str, np.ndarray] = {}
        for _ in range(args.repeat):  # interleaved: load drifts hit every loop alike
            for label, run in runs.items():
                w, c, q_logged[label] = timed(run)
                wall[label].append(w / T)
                cpu[label].append(c / T)
        mw = {label: statistics.median(s) for label, s in wall.items()}
        mc = {label: statistics.median(s) for label, s in cpu.items()}
        for label in runs:
            law = label.split()[0]
            base = f"{law} reference"
            n = min(len(q_logged[label]), len(q_logged[base]))
            gap = float(np.max(np.abs(q_logged[label][:n] - q_logged[base][:n])))
            mj = f"{law} mujoco rk4"
            rows.append(
                [
                    name,
                    label,
                    mw[label] * 1e3,
                    mc[label] * 1e3,
                    f"{mc[label] / mc[base]:.2f} / {mw[label] / mw[base]:.2f}",
                    f"{mc[label] / mc[mj]:.2f} / {mw[label] / mw[mj]:.2f}" if mj in mc else "n/a",
                    f"{gap:.1e}",
                ]
            )
    print(
        f"1 kHz control, RK4 one step per sample unless named, {T:g} s simulated, "
        f"medians of {args.repeat} runs"
    )
    for note in notes:
        print(note)
    print_table(
        [
            "robot",
            "loop",
            "wall ms/s",
            "cpu ms/s",
            "x reference loop, same law (cpu / wall)",
            "x mujoco rk4, same law (cpu / wall)",
            "max |q - q_ref|",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
