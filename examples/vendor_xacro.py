"""Track a trajectory on a vendor's xacro arm, with no edit to its files.

    python examples/vendor_xacro.py [--out FOLDER] [--duration 5] [--gripper]

Writes a description package in the shape vendors ship (a Kinova Gen3-like
7-DoF arm: ``gen3_like_description/robots/gen3.urdf.xacro`` including
``$(find gen3_like_description)/arms/gen3/urdf/gen3_macro.xacro``, arguments
``arm``, ``prefix`` and ``gripper``, joint limits read from a YAML file with
``xacro.load_yaml``, four continuous joints, ``package://`` meshes), then
loads it with :meth:`stsmc_pin.RobotModel.from_xacro` and tracks a sine that
turns each continuous joint through +-pi. The numbers are round values of
the published shape of such an arm, not a vendor's data.

With ``--gripper`` the arm carries a two-finger gripper whose fingers are
mimic joints, locked with ``locked_joints`` as ``stsmc-pin check`` suggests.
Prints the RMS error after 1 s per joint; exits 1 if the run diverged.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np

from stsmc_pin import RobotModel
from stsmc_pin.control import make_controller
from stsmc_pin.metrics import compute_metrics
from stsmc_pin.reference import SineReference
from stsmc_pin.simulate import simulate

PACKAGE = "gen3_like_description"
#: Joint: (xyz, rpy, continuous?, mass of its child link [kg], lower/upper [rad]).
_JOINTS = (
    ("0 0 0.156", "3.1416 0 0", True, 1.38, None),
    ("0 0.005 -0.128", "1.5708 0 0", False, 1.16, 2.41),
    ("0 -0.210 -0.006", "-1.5708 0 0", True, 1.16, None),
    ("0 0.006 -0.210", "1.5708 0 0", False, 0.93, 2.66),
    ("0 -0.208 -0.006", "-1.5708 0 0", True, 0.68, None),
    ("0 0 -0.106", "1.5708 0 0", False, 0.68, 2.23),
    ("0 -0.106 0", "-1.5708 0 0", True, 0.50, None),
)
_LIMITS_YAML = """\
# effort [N m], velocity [rad/s] per joint, as a vendor's config ships them
joint_1: {effort: 39.0, velocity: 1.39}
joint_2: {effort: 39.0, velocity: 1.39}
joint_3: {effort: 39.0, velocity: 1.39}
joint_4: {effort: 39.0, velocity: 1.39}
joint_5: {effort: 9.0, velocity: 1.22}
joint_6: {effort: 9.0, velocity: 1.22}
joint_7: {effort: 9.0, velocity: 1.22}
"""


def _stl_box(half: float) -> bytes:
    """A binary STL cube of half-size ``half`` [m] (12 triangles)."""
    corners = [(x, y, z) for x in (-half, half) for y in (-half, half) for z in (-half, half)]
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    out = bytearray(b"gen3-like link".ljust(80, b" "))
    out += struct.pack("<I", len(faces))
    for face in faces:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)
        for i in face:
            out += struct.pack("<3f", *corners[i])
        out += b"\0\0"
    return bytes(out)


def _link(name: str, mass: float, mesh: str) -> str:
    i = 0.4 * mass * 0.05**2  # a 5 cm sphere's inertia, enough for a tracked arm [kg m^2]
    return f"""
    <link name="${{prefix}}{name}">
      <inertial>
        <origin xyz="0 0 -0.05" rpy="0 0 0"/>
        <mass value="{mass}"/>
        <inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/>
      </inertial>
      <visual>
        <geometry><mesh filename="package://{PACKAGE}/meshes/{mesh}.stl"/></geometry>
      </visual>
      <collision>
        <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      </collision>
    </link>"""


def _macro() -> str:
    parts = ['<?xml version="1.0"?>', '<robot xmlns:xacro="http://www.ros.org/wiki/xacro">']
    parts.append('  <xacro:macro name="load_arm" params="prefix parent">')
    parts.append(
        f'    <xacro:property name="limits" value="${{xacro.load_yaml(\'$(find {PACKAGE})'
        "/arms/gen3/config/joint_limits.yaml')}\"/>"
    )
    parts.append(
        _link("base_link", 1.70, "base_link").replace(
            '<link name="${prefix}', '<link name="${prefix}'
        )
    )
    parts.append(
        '    <joint name="${prefix}base_joint" type="fixed"><parent link="${parent}"/>'
        '<child link="${prefix}base_link"/></joint>'
    )
    previous = "base_link"
    for k, (xyz, rpy, continuous, mass, bound) in enumerate(_JOINTS, start=1):
        link = f"link_{k}"
        parts.append(_link(link, mass, link))
        kind = "continuous" if continuous else "revolute"
        position = "" if bound is None else f'lower="{-bound}" upper="{bound}" '
        parts.append(
            f'    <joint name="${{prefix}}joint_{k}" type="{kind}">\n'
            f'      <origin xyz="{xyz}" rpy="{rpy}"/>\n'
            f'      <parent link="${{prefix}}{previous}"/><child link="${{prefix}}{link}"/>\n'
            '      <axis xyz="0 0 1"/>\n'
            f"      <limit {position}effort=\"${{limits['joint_{k}']['effort']}}\" "
            f"velocity=\"${{limits['joint_{k}']['velocity']}}\"/>\n"
            "    </joint>"
        )
        previous = link
    parts.append(
        '    <link name="${prefix}end_effector_link"/>\n'
        '    <joint name="${prefix}end_effector" type="fixed"><origin xyz="0 0 -0.061"/>'
        '<parent link="${prefix}link_7"/><child link="${prefix}end_effector_link"/></joint>'
    )
    parts += ["  </xacro:macro>", "</robot>"]
    return "\n".join(parts) + "\n"


def _gripper() -> str:
    finger = """
    <link name="${{prefix}}{name}">
      <inertial><mass value="0.05"/>
        <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    </link>
    <joint name="${{prefix}}{name}_joint" type="revolute">
      <origin xyz="0 {y} -0.03"/><parent link="${{prefix}}gripper_base"/>
      <child link="${{prefix}}{name}"/><axis xyz="1 0 0"/>
      <limit lower="0" upper="0.8" effort="10" velocity="2"/>{mimic}
    </joint>"""
    mimic = '\n      <mimic joint="${prefix}left_finger_joint" multiplier="1" offset="0"/>'
    return f"""<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="load_gripper" params="prefix parent">
    <link name="${{prefix}}gripper_base">
      <inertial><mass value="0.6"/>
        <inertia ixx="5e-4" ixy="0" ixz="0" iyy="5e-4" iyz="0" izz="5e-4"/></inertial>
    </link>
    <joint name="${{prefix}}gripper_mount" type="fixed">
      <parent link="${{parent}}"/><child link="${{prefix}}gripper_base"/>
    </joint>{finger.format(name="left_finger", y="0.02", mimic="")}{finger.format(name="right_finger", y="-0.02", mimic=mimic)}
  </xacro:macro>
</robot>
"""


def _top() -> str:
    return f"""<?xml version="1.0"?>
<robot name="gen3_like" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="arm" default="gen3"/>
  <xacro:arg name="prefix" default=""/>
  <xacro:arg name="gripper" default=""/>
  <xacro:include filename="$(find {PACKAGE})/arms/$(arg arm)/urdf/$(arg arm)_macro.xacro"/>
  <link name="world"/>
  <xacro:load_arm prefix="$(arg prefix)" parent="world"/>
  <xacro:if value="${{'$(arg gripper)' == 'two_finger'}}">
    <xacro:include filename="$(find {PACKAGE})/grippers/two_finger_macro.xacro"/>
    <xacro:load_gripper prefix="$(arg prefix)" parent="$(arg prefix)end_effector_link"/>
  </xacro:if>
</robot>
"""


def write_gen3_like(folder: Path, meshes: bool = True) -> Path:
    """Write the Gen3-like description package under ``folder``; returns the top xacro.

    Args:
        folder: Where ``gen3_like_description/`` is written (``package_dirs``).
        meshes: Write the links' STL meshes (False: the package without them,
            as when only the description was copied).
    """
    root = folder / PACKAGE
    files = {
        "robots/gen3.urdf.xacro": _top(),
        "arms/gen3/urdf/gen3_macro.xacro": _macro(),
        "arms/gen3/config/joint_limits.yaml": _LIMITS_YAML,
        "grippers/two_finger_macro.xacro": _gripper(),
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")
    if meshes:
        (root / "meshes").mkdir(exist_ok=True)
        for name in ["base_link", *(f"link_{k}" for k in range(1, 8))]:
            (root / "meshes" / f"{name}.stl").write_bytes(_stl_box(0.04))
    return root / "robots" / "gen3.urdf.xacro"


def track(
    robot: RobotModel, duration: float, amplitude: float = 0.5
) -> tuple[np.ndarray, str, object]:
    """A sine about a start that puts each continuous joint at pi (so it crosses +-pi).

    Returns:
        RMS error after 1 s per joint [rad], the run's status, the result.
    """
    offset = np.where(robot.continuous, math.pi, robot.home())
    # phase = pi/2 (a cosine): at rest at t = 0.
    reference = SineReference(amplitude, 0.25, phase=0.5 * math.pi, offset=offset)
    controller = make_controller("bf-sta", robot, 1e-3)
    result = simulate(
        controller,
        reference,
        duration=duration,
        plant=robot.perturbed(1.2),
        plant_tolerance=1e-8,
        q0=offset + amplitude,
    )
    # RMS after 1 s, the error of a continuous joint taken the short way (Result.e).
    rms = np.array([np.nan if x is None else x for x in compute_metrics(result)["rms_error"]])
    return rms, f"{result.status} {result.message}".strip(), result


def main(argv: list[str] | None = None) -> int:
    """Write the package, load its xacro as shipped, track; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for the package (temp)")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    parser.add_argument("--gripper", action="store_true", help="with the mimic gripper")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.out if args.out is not None else Path(tmp)
        top = write_gen3_like(folder)
        xacro_args = {"gripper": "two_finger"} if args.gripper else {}
        locked = ("left_finger_joint", "right_finger_joint") if args.gripper else ()
        robot = RobotModel.from_xacro(top, xacro_args, [str(folder)], locked)
        rms, status, _ = track(robot, args.duration)
    kinds = ["continuous" if c else "revolute" for c in robot.continuous]
    print(f"{top.name}: {robot.nv} joints: {status}")
    for name, kind, value in zip(robot.joint_names, kinds, rms, strict=True):
        print(f"{name} ({kind}): RMS error after 1 s {value:.2e} rad")
    return 0 if status.startswith("completed") else 1


if __name__ == "__main__":
    sys.exit(main())
