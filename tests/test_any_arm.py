"""Any arm: real robots and a URDF never seen track within 1e-3 rad with a 20 % heavier plant.

Each run uses the default discretization at 1 kHz and a plant whose masses and
inertias are 1.2 times the controller's model. The bound is on the RMS error
of every joint after 1 s, and the run must complete with a bounded error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from stsmc_pin.config import Experiment
from stsmc_pin.control import DEFAULT_DISCRETIZATION
from stsmc_pin.result import Result

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
RMS_BOUND = 1e-3  # [rad]


def _check_tracking(experiment: Experiment, result: Result) -> np.ndarray:
    cfg = experiment.config
    assert cfg["controller"]["discretization"] == DEFAULT_DISCRETIZATION
    assert cfg["simulation"]["rate"] == 1000.0
    assert cfg["plant"]["mass_scale"] == [1.2] * experiment.robot.nv
    assert result.status == "completed", result.message
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.tau))
    assert np.max(np.abs(result.e)) < 0.1  # no excursion on the way, not just a good tail
    steady = result.t >= 1.0
    assert steady.sum() >= 1000
    rms = np.sqrt(np.mean(result.e[steady] ** 2, axis=0))
    assert np.all(rms < RMS_BOUND), dict(zip(result.joint_names, rms, strict=True))
    return rms


@pytest.mark.parametrize(("config", "nv"), [("ur5_sine.toml", 6), ("panda_waypoints.toml", 7)])
def test_example_arm_tracks_its_trajectory_with_a_heavier_plant(config: str, nv: int) -> None:
    experiment = Experiment.from_toml(EXAMPLES / config)
    assert experiment.robot.nv == nv
    # The trajectory moves every joint: tracking a still joint would prove little.
    result = experiment.run(progress=False)
    assert np.all(np.ptp(result.q_ref, axis=0) > 0.2)
    _check_tracking(experiment, result)


def _random_chain(path: Path, seed: int) -> tuple[Path, int]:
    """A seeded random serial chain of 3 to 6 revolute joints, written to ``path``."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 7))
    axes = np.eye(3)
    links = [yourdfpy.Link(name="base")]
    joints = []
    offset = np.array([0.0, 0.0, 0.05])
    for i in range(n):
        length = float(rng.uniform(0.15, 0.7))
        mass = float(rng.uniform(0.3, 6.0))
        direction = axes[int(rng.integers(0, 3))]
        com = np.eye(4)
        com[:3, 3] = direction * length * float(rng.uniform(0.3, 0.7))
        # A box-like body: principal moments of random size, positive definite.
        moments = mass * rng.uniform(0.2, 1.0, size=3) * length**2 / 12.0
        links.append(
            yourdfpy.Link(
                name=f"body{i}",
                inertial=yourdfpy.Inertial(origin=com, mass=mass, inertia=np.diag(moments)),
            )
        )
        origin = np.eye(4)
        origin[:3, 3] = offset
        joints.append(
            yourdfpy.Joint(
                name=f"q{i}",
                type="revolute",
                parent=links[i].name,
                child=f"body{i}",
                origin=origin,
                axis=axes[int(rng.integers(0, 3))],
                limit=yourdfpy.Limit(effort=500.0, velocity=10.0, lower=-2.0, upper=2.0),
            )
        )
        offset = direction * length
    robot = yourdfpy.Robot(name=f"unseen_{seed}", links=links, joints=joints)
    yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_file(str(path))
    return path, n


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_a_urdf_never_seen_tracks_a_sine(tmp_path: Path, seed: int) -> None:
    urdf, n = _random_chain(tmp_path / "unseen.urdf", seed)
    # Only a robot and a trajectory named: every other setting is a default.
    experiment = Experiment.from_dict(
        {
            "robot": {"urdf": str(urdf)},
            "plant": {"mass_scale": 1.2},
            "reference": {"kind": "sine"},
            "simulation": {"duration": 3.0},
        }
    )
    assert experiment.robot.nv == n
    _check_tracking(experiment, experiment.run(progress=False))


def test_random_chains_cover_three_to_six_joints(tmp_path: Path) -> None:
    # The seeds above are not all alike: the test sees several chain lengths.
    sizes = {_random_chain(tmp_path / f"c{s}.urdf", s)[1] for s in (11, 12, 13)}
    assert len(sizes) >= 2 and sizes <= {3, 4, 5, 6}
