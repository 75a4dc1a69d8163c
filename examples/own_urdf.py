"""Track a sine on your own arm with the Python API.

    python examples/own_urdf.py [ARM.urdf] [--lock JOINT ...] [--duration 5]

Give the URDF of a fixed-base arm (revolute or prismatic joints with limits;
``package://`` meshes are searched in the URDF's folder and its parents).
Without one, the script writes a URDF it generates with yourdfpy (a seeded
random serial chain) into a temporary folder and uses that.

The controller uses the URDF's model; the simulated plant is 20 % heavier;
the reference is a 0.5 Hz sine on every joint about the middle of its range,
of amplitude 0.3 rad (less where the range is narrower), starting at rest on
the trajectory. Prints the RMS error after 1 s per joint; exits 1 if the run
diverged.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import yourdfpy

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.reference import SineReference
from stsmc_pin.simulate import simulate

_AXES = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))


def chain_urdf(n_joints: int, seed: int) -> yourdfpy.URDF:
    """A random serial chain: revolute joints about random axes, links along +z.

    Each link is a uniform rod of random length [0.2, 0.6] m and mass
    [0.5, 5] kg; joint limits are +-2.5 rad.
    """
    rng = np.random.default_rng(seed)
    links = [yourdfpy.Link(name="base")]
    joints = []
    parent_length = 0.1
    for i in range(n_joints):
        length = float(rng.uniform(0.2, 0.6))
        mass = float(rng.uniform(0.5, 5.0))
        radius = 0.03
        com = np.eye(4)
        com[2, 3] = length / 2.0
        transverse = mass * (3 * radius**2 + length**2) / 12.0
        inertia = np.diag([transverse, transverse, mass * radius**2 / 2.0])
        links.append(
            yourdfpy.Link(
                name=f"link{i + 1}",
                inertial=yourdfpy.Inertial(origin=com, mass=mass, inertia=inertia),
                visuals=[
                    yourdfpy.Visual(
                        name=f"rod{i + 1}",
                        origin=com,
                        geometry=yourdfpy.Geometry(
                            cylinder=yourdfpy.Cylinder(radius=radius, length=length)
                        ),
                    )
                ],
            )
        )
        origin = np.eye(4)
        origin[2, 3] = parent_length
        joints.append(
            yourdfpy.Joint(
                name=f"joint{i + 1}",
                type="revolute",
                parent=links[i].name,
                child=f"link{i + 1}",
                origin=origin,
                # The first joint turns about z (a base yaw), the others about x or y.
                axis=_AXES[2] if i == 0 else _AXES[int(rng.integers(0, 2))],
                limit=yourdfpy.Limit(effort=1000.0, velocity=20.0, lower=-2.5, upper=2.5),
            )
        )
        parent_length = length
    robot = yourdfpy.Robot(name=f"chain{n_joints}_seed{seed}", links=links, joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def write_chain_urdf(path: Path, n_joints: int = 4, seed: int = 0) -> Path:
    """Write :func:`chain_urdf` to ``path``; returns the path."""
    chain_urdf(n_joints, seed).write_xml_file(str(path))
    return path


def track_sine(
    urdf: Path, locked_joints: tuple[str, ...] = (), duration: float = 5.0
) -> tuple[RobotModel, np.ndarray, str]:
    """Run the sine on ``urdf``; returns the model, RMS error after 1 s per joint, status."""
    robot = RobotModel.from_urdf(urdf, locked_joints=locked_joints)
    plant = robot.perturbed(1.2)
    home = robot.home()
    half_range = 0.5 * (robot.upper_position_limit - robot.lower_position_limit)
    amplitude = np.minimum(0.3, 0.8 * np.where(half_range > 0, half_range, np.inf))
    # phase = pi/2 (a cosine): at rest at t = 0, at home + amplitude.
    reference = SineReference(amplitude, 0.5, phase=0.5 * math.pi, offset=home)
    controller = make_controller("bf-sta", robot, 1e-3)
    result = simulate(
        controller,
        reference,
        duration=duration,
        plant=plant,
        plant_tolerance=1e-9,
        q0=home + amplitude,
    )
    steady = result.t >= 1.0
    rms = (
        np.sqrt(np.mean(result.e[steady] ** 2, axis=0))
        if steady.any()
        else np.full(robot.nv, np.nan)
    )
    return robot, rms, f"{result.status} {result.message}".strip()


def main(argv: list[str] | None = None) -> int:
    """Run the sine on the given (or a generated) URDF; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("urdf", nargs="?", type=Path, help="the arm's URDF (default: generated)")
    parser.add_argument("--lock", nargs="*", default=[], help="joints to lock, e.g. fingers")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        urdf = args.urdf if args.urdf is not None else write_chain_urdf(Path(tmp) / "chain.urdf")
        robot, rms, status = track_sine(urdf, tuple(args.lock), args.duration)
    print(f"{urdf.name}: {robot.nv} joints {robot.joint_names}: {status}")
    for name, value in zip(robot.joint_names, rms, strict=True):
        print(f"{name}: RMS error after 1 s {value:.2e} rad")
    return 0 if status.startswith("completed") else 1


if __name__ == "__main__":
    sys.exit(main())
