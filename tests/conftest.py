"""Shared fixtures.

The robot models are loaded once per session and shared by every test: do not
mutate them (their ``model``); take ``robot.copy()`` or ``robot.perturbed(...)``.
"""

from __future__ import annotations

import pytest

from stsmc_pin.robot import RobotModel

#: The Panda's fingers: locked so the arm has 7 joints and no mimic joint.
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@pytest.fixture(scope="session")
def two_link() -> RobotModel:
    """The packaged paper 2-link arm."""
    return RobotModel.default()


@pytest.fixture(scope="session")
def ur5() -> RobotModel:
    """UR5 from example-robot-data."""
    return RobotModel.from_example("ur5")


@pytest.fixture(scope="session")
def panda() -> RobotModel:
    """Panda from example-robot-data with both fingers locked."""
    return RobotModel.from_example("panda", locked_joints=PANDA_FINGERS)
