"""Shared fixtures.

The robot models are loaded once per session and shared by every test: do not
mutate them (their ``model``); take ``robot.copy()`` or ``robot.perturbed(...)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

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


@pytest.fixture
def dask_client() -> Iterator[Any]:
    """A Dask client of a 2-process ``LocalCluster`` bound to 127.0.0.1 (no dashboard)."""
    distributed = pytest.importorskip("distributed")  # in the dev extra: always there in CI
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client
