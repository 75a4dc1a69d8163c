"""The MuJoCo loop example: the package's controller in a loop it does not own."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from stsmc_pin.errors import ParameterError
from stsmc_pin.robot import RobotModel

mujoco = pytest.importorskip("mujoco", reason="the dev extra installs mujoco")  # CI has it
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "mujoco_loop.py"


def test_mujoco_loop_tracks_despite_unmodeled_damping_and_armature(ur5: RobotModel) -> None:
    example = runpy.run_path(str(EXAMPLE), run_name="example")
    log = example["run"](1.5, "bf-sta")
    steady = log["t"] >= 1.0
    assert np.max(np.abs(log["e"][steady])) < 1e-3
    assert np.all(np.abs(log["v"]) <= ur5.velocity_limit)
    assert np.all(np.abs(log["tau"]) <= ur5.effort_limit)
    assert np.any(np.isclose(np.abs(log["tau"][0]), ur5.effort_limit))  # it started saturated


def test_mujoco_model_has_the_damping_and_armature_and_matches_aba_without(
    ur5: RobotModel,
) -> None:
    from stsmc_pin.mujoco_plant import mujoco_model

    bare = mujoco_model(ur5, 1e-3)
    damped = mujoco_model(ur5, 1e-3, damping=2.0, armature=[0.1] * 6)
    np.testing.assert_array_equal(damped.dof_damping, 2.0)
    np.testing.assert_array_equal(damped.dof_armature, 0.1)
    rng = np.random.default_rng(1)
    q, v, tau = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6), rng.uniform(-5, 5, 6)
    data = mujoco.MjData(bare)
    data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, v, tau
    mujoco.mj_forward(bare, data)
    np.testing.assert_allclose(data.qacc, ur5.aba(q, v, tau), atol=1e-9)
    # With them: M + diag(armature) and the damping torque, from Pinocchio's own terms.
    data = mujoco.MjData(damped)
    data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, v, tau
    mujoco.mj_forward(damped, data)
    M = ur5.mass_matrix(q) + 0.1 * np.eye(6)
    expected = np.linalg.solve(M, tau - 2.0 * v - ur5.nle(q, v))
    np.testing.assert_allclose(data.qacc, expected, atol=1e-9)
    with pytest.raises(ParameterError, match="^damping: "):
        mujoco_model(ur5, 1e-3, damping=-1.0)
