"""The replay's visual geometry, read from the URDF without loading meshes, against Pinocchio's."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stsmc_pin.errors import RobotModelError
from stsmc_pin.meshes import parse_xml
from stsmc_pin.robot import RobotModel
from stsmc_pin.visual import visual_geometry

# A binary STL of one triangle: 80-byte header, count, normal, three vertices, attribute.
STL = (
    bytes(80)
    + struct.pack("<I", 1)
    + struct.pack("<12f", 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0)
    + bytes(2)
)

URDF = """<?xml version="1.0"?>
<robot name="shapes">
  <material name="blue"><color rgba="0.1 0.2 0.7 1.0"/></material>
  <link name="base">
    <visual>
      <origin xyz="0 0 0.05" rpy="0.1 -0.2 0.3"/>
      <geometry><box size="0.2 0.1 0.1"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1" rpy="0 0.4 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
  </joint>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 0.5"/></material>
    </visual>
    <visual>
      <origin xyz="0.4 0 0"/>
      <geometry><mesh filename="meshes/tip.stl" scale="0.001 0.002 0.003"/></geometry>
      <material name="red"/>
    </visual>
  </link>
  <joint name="fixed_tool" type="fixed">
    <parent link="arm"/><child link="tool"/><origin xyz="0.45 0 0" rpy="0.3 0 0"/>
  </joint>
  <link name="tool">
    <visual><geometry><sphere radius="0.03"/></geometry></visual>
  </link>
</robot>
"""


def _same(ours: pin.GeometryModel, theirs: pin.GeometryModel) -> None:
    assert [g.name for g in ours.geometryObjects] == [g.name for g in theirs.geometryObjects]
    for a, b in zip(ours.geometryObjects, theirs.geometryObjects, strict=True):
        assert (a.parentJoint, a.parentFrame) == (b.parentJoint, b.parentFrame), a.name
        np.testing.assert_allclose(a.placement.homogeneous, b.placement.homogeneous, atol=1e-12)
        np.testing.assert_array_equal(a.meshScale, b.meshScale)
        np.testing.assert_array_equal(a.meshColor, b.meshColor)
        assert a.overrideMaterial == b.overrideMaterial, a.name
        if Path(b.meshPath).suffix:
            assert Path(a.meshPath).resolve() == Path(b.meshPath).resolve()
        else:
            assert a.meshPath == b.meshPath  # "BOX", "CYLINDER", "SPHERE"
            assert type(a.geometry) is type(b.geometry)


def _pinocchio(robot: RobotModel) -> tuple[pin.Model, str, pin.GeometryModel]:
    xml = robot.urdf_path.read_text(encoding="utf-8")
    full = pin.buildModelFromXML(xml)
    dirs = [str(robot.urdf_path.parent), *robot.package_dirs]
    return (
        full,
        xml,
        pin.buildGeomFromUrdfString(full, xml, pin.GeometryType.VISUAL, package_dirs=dirs),
    )


def test_primitives_meshes_materials_and_fixed_links_as_pinocchio_places_them(
    tmp_path: Path,
) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tip.stl").write_bytes(STL)
    urdf = tmp_path / "shapes.urdf"
    urdf.write_text(URDF, encoding="utf-8")
    full = pin.buildModelFromXML(URDF)
    theirs = pin.buildGeomFromUrdfString(
        full, URDF, pin.GeometryType.VISUAL, package_dirs=[str(tmp_path)]
    )
    ours = visual_geometry(full, parse_xml(URDF.encode(), "URDF"), lambda name: tmp_path / name)
    assert len(ours.geometryObjects) == 4
    _same(ours, theirs)
    # The robot's own visual model is this geometry, on its (here unreduced) model.
    robot = RobotModel.from_urdf(urdf)
    _same(robot.visual_model(), theirs)


@pytest.mark.parametrize("example", ["ur5", "allegro_right_hand"])
def test_example_arms_as_pinocchio_places_them(example: str) -> None:
    robot = RobotModel.from_example(example)
    full, xml, theirs = _pinocchio(robot)
    _same(robot.visual_model(), theirs)


def test_the_panda_with_locked_fingers_as_pinocchio_reduces_it() -> None:
    from stsmc_pin.config import Experiment

    robot = Experiment.from_dict(
        {
            "robot": {
                "example": "panda",
                "locked_joints": ["panda_finger_joint1", "panda_finger_joint2"],
            }
        }
    ).robot
    full, xml, theirs = _pinocchio(robot)
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    _, reduced = pin.buildReducedModel(full, theirs, lock, pin.neutral(full))
    _same(robot.visual_model(), reduced)


def test_a_visual_without_geometry_names_its_link() -> None:
    xml = '<robot name="r"><link name="l"><visual><origin xyz="0 0 0"/></visual></link></robot>'
    full = pin.buildModelFromXML('<robot name="r"><link name="l"/></robot>')
    with pytest.raises(RobotModelError, match="link 'l': <visual> without a geometry"):
        visual_geometry(full, parse_xml(xml.encode(), "URDF"), lambda name: None)
