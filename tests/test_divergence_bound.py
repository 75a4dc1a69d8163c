"""The divergence bound ``v_max`` holds on every joint, whichever crosses it alone."""

from __future__ import annotations

import numpy as np
import pytest

from stsmc_pin.control.base import ControllerSignals
from stsmc_pin.reference import PaperReference
from stsmc_pin.robot import RobotModel
from stsmc_pin.simulate import simulate


class ConstantTorque:
    """Applies the same torque at every sample."""

    def __init__(self, robot: RobotModel, torque: tuple[float, ...]) -> None:
        self.robot, self.dt, self.torque = robot, 1e-3, np.array(torque)
        self.signals = ControllerSignals.zeros(robot.nv)

    def reset(self) -> None:
        pass

    def step(self, t, q, v, q_ref, v_ref, a_ref) -> np.ndarray:
        return self.torque


@pytest.mark.parametrize(
    ("torque", "bound", "joint"), [((400.0, 0.0), 12.0, 0), ((0.0, 40.0), 5.0, 1)]
)
def test_v_max_stops_the_run_when_one_joint_alone_exceeds_it(
    two_link: RobotModel, torque: tuple[float, float], bound: float, joint: int
) -> None:
    ctrl = ConstantTorque(two_link, torque)
    free = simulate(ctrl, PaperReference(), duration=0.5, v_max=1e9, progress=False)
    speed = np.abs(free.v)
    first = int(np.argmax(speed.max(axis=1) > bound))
    # At the first sample past the bound, only `joint` is past it.
    assert first > 0 and speed[first, joint] > bound >= speed[first, 1 - joint]
    run = simulate(ctrl, PaperReference(), duration=0.5, v_max=bound, progress=False)
    assert run.status == "diverged" and "v_max" in run.message
    assert run.t.size == first  # stopped there: the last sample logged is the one before
    np.testing.assert_array_equal(run.v, free.v[:first])
