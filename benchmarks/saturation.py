"""Torque saturation at the start: the controller that knows its limits, before and after.

Usage: ``python benchmarks/saturation.py [--robots ur5 panda] [--duration 5]``

The case of issue 13: the plant 20 % heavier than the model
(``[plant] mass_scale = 1.2``), ``torque_limit = "urdf"``, started at rest at
home on the default sine (0.3 rad, 0.5 Hz, no blend: the reference moves at
0.94 rad/s while the arm is at rest, so the torque saturates at the start).

- ``before``: the law as it was (main at 2bb79ed): the controller does not
  know the limits, the simulator clips its torque, the divergence bound is
  1000 rad/s and the URDF limits are not checked. Since the law without an
  active limit is bit-identical to 2bb79ed's, this is 2bb79ed's run.
- ``after``: the controller gets ``tau_max`` from the configuration (what
  ``stsmc-pin run`` does now), the run stops if the plant leaves its URDF
  position or velocity limits.

Per row: status, worst-joint RMS error after 2 s, peak ``|v|`` over the
URDF velocity limit (all joints), and the time after which every joint stays
within 1e-2 rad ("never" if it does not by the end). The check column holds
the issue's criteria for the BF-STA rows: RMS <= 1e-3 rad, ``|v|`` within
the limits, and a return time no longer than CT-PD's in the same case.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from _common import PANDA_FINGERS, print_table

from stsmc_pin.config import Experiment
from stsmc_pin.reference import REFERENCES
from stsmc_pin.result import Result
from stsmc_pin.simulate import DEFAULT_V_MAX, simulate

KINDS = ("bf-sta", "bf-sta:implicit-dc", "bf-sta:explicit", "fixed-sta", "ct-pd")
RMS_AFTER = 2.0  # [s]
RETURN_BAND = 1e-2  # [rad]


def _config(robot: str, kind: str, duration: float) -> dict[str, Any]:
    name, _, disc = kind.partition(":")
    controller: dict[str, Any] = {"kind": name}
    if disc:
        controller["discretization"] = disc
    source: dict[str, Any] = {"example": robot}
    if robot == "panda":
        source["locked_joints"] = list(PANDA_FINGERS)
    reference: dict[str, Any] = {"kind": "sine"}
    if "blend" in REFERENCES["sine"].key_names():  # once the start blend exists: off
        reference["blend"] = 0.0
    return {
        "robot": source,
        "plant": {"mass_scale": 1.2},
        "reference": reference,
        "controller": controller,
        "simulation": {"duration": duration, "torque_limit": "urdf"},
    }


def _before(experiment: Experiment) -> Result:
    """The run as main at 2bb79ed made it: a controller blind to the limits, clipped outside."""
    sim = experiment.config["simulation"]
    ctrl = experiment.config["controller"]
    from stsmc_pin.control import make_controller

    overrides = {k: v for k, v in ctrl.items() if k not in ("kind", "discretization", "preset")}
    blind = make_controller(
        ctrl["kind"],
        experiment.robot,
        1.0 / sim["rate"],
        discretization=ctrl.get("discretization"),
        preset=ctrl["preset"],
        **overrides,
    )
    return simulate(
        blind,
        experiment.reference,
        duration=sim["duration"],
        plant=experiment.plant,
        substeps=sim.get("substeps"),
        plant_tolerance=sim.get("plant_tolerance"),
        q0=sim["initial_q"],
        v0=sim["initial_v"],
        torque_limit="urdf",
        v_max=DEFAULT_V_MAX,
        check_limits=False,
        progress=False,
    )


def _row(result: Result, v_limit: np.ndarray) -> dict[str, Any]:
    e = np.abs(result.e)
    t = result.t
    window = t >= RMS_AFTER - 1e-12
    rms = float(np.sqrt(np.mean(e[window] ** 2, axis=0)).max()) if window.any() else np.nan
    outside = np.nonzero(np.any(e > RETURN_BAND, axis=1))[0]
    if not outside.size:
        back: float | None = 0.0
    elif outside[-1] + 1 < len(t) and result.completed:
        back = float(t[outside[-1] + 1])
    else:
        back = None  # never back within the band by the end (or the run stopped)
    return {
        "status": result.status,
        "rms": rms,
        "v_ratio": float(np.max(np.abs(result.v) / v_limit)),
        "back": back,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    args = parser.parse_args()
    rows = []
    for robot in args.robots:
        results = {}
        for kind in KINDS:
            experiment = Experiment.from_dict(_config(robot, kind, args.duration))
            v_limit = experiment.robot.velocity_limit
            results[kind] = (
                _row(_before(experiment), v_limit),
                _row(experiment.run(progress=False), v_limit),
            )
        ct_back = results["ct-pd"][1]["back"]
        for kind, (before, after) in results.items():
            check = ""
            if kind.startswith("bf-sta"):
                ok_back = after["back"] is not None and (
                    ct_back is None or after["back"] <= ct_back
                )
                ok = after["rms"] <= 1e-3 and after["v_ratio"] <= 1.0 and ok_back
                check = "pass" if ok else "FAIL"
            rows.append(
                [
                    robot,
                    kind,
                    before["status"],
                    before["rms"],
                    before["v_ratio"],
                    "never" if before["back"] is None else before["back"],
                    after["status"],
                    after["rms"],
                    after["v_ratio"],
                    "never" if after["back"] is None else after["back"],
                    check,
                ]
            )
    print(
        f"plant 1.2x, torque_limit = urdf, default sine from rest at home, {args.duration:g} s; "
        f"RMS after {RMS_AFTER:g} s [rad], peak |v| / URDF limit, back within "
        f"{RETURN_BAND:g} rad [s]"
    )
    print_table(
        [
            "robot",
            "controller",
            "before",
            "RMS",
            "v/vlim",
            "back",
            "after",
            "RMS",
            "v/vlim",
            "back",
            "check",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
