"""Model files written by the tests, in the shape of the ones vendors ship."""

from __future__ import annotations

import runpy
from pathlib import Path
from typing import Any

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

INERTIAL = (
    '<inertial><origin xyz="0 0 0.1"/><mass value="1.5"/>'
    '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial>'
)


def gen3_like() -> dict[str, Any]:
    """The namespace of examples/vendor_xacro.py (its package writer and tracker)."""
    return runpy.run_path(str(EXAMPLES / "vendor_xacro.py"), run_name="example")


def link(name: str, extra: str = "") -> str:
    return f'<link name="{name}">{INERTIAL}{extra}</link>'


def joint(
    name: str,
    parent: str,
    child: str,
    kind: str = "revolute",
    limit: str = '<limit lower="-2" upper="2" effort="50" velocity="3"/>',
    axis: str = "0 1 0",
) -> str:
    return (
        f'<joint name="{name}" type="{kind}"><origin xyz="0 0 0.2"/>'
        f'<parent link="{parent}"/><child link="{child}"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def robot(*parts: str, name: str = "arm") -> str:
    return (
        f'<?xml version="1.0"?>\n<robot name="{name}"><link name="base"/>{"".join(parts)}</robot>\n'
    )


def mesh_visual(filename: str, collision: str = "") -> str:
    return f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>' + (
        f"<collision><geometry>{collision}</geometry></collision>" if collision else ""
    )


def continuous_arm() -> str:
    """Three joints: continuous about z, revolute about y, continuous about an oblique axis."""
    return robot(
        link("l1"),
        link("l2"),
        link("l3"),
        joint("j1", "base", "l1", "continuous", '<limit effort="60" velocity="3"/>', "0 0 1"),
        joint("j2", "l1", "l2"),
        joint("j3", "l2", "l3", "continuous", '<limit effort="20" velocity="3"/>', "0 0.6 0.8"),
    )


XACRO_MACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="lim" value="${xacro.load_yaml('$(find tiny_arm)/config/limits.yaml')}"/>
  <xacro:macro name="segment" params="name parent length">
    <link name="${name}">
      <inertial><origin xyz="0 0 ${length/2}"/><mass value="${lim['mass']}"/>
        <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial>
    </link>
    <joint name="${name}_joint" type="revolute">
      <origin xyz="0 0 ${length}"/><parent link="${parent}"/><child link="${name}"/>
      <axis xyz="0 1 0"/>
      <limit lower="${-lim['bound']}" upper="${lim['bound']}" effort="${lim['effort']}" velocity="3"/>
    </joint>
  </xacro:macro>
</robot>
"""
XACRO_TOP = """<?xml version="1.0"?>
<robot name="tiny" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="prefix" default="arm_"/>
  <xacro:arg name="length" default="0.3"/>
  <xacro:include filename="$(find tiny_arm)/urdf/segment.xacro"/>
  <link name="base"/>
  <xacro:segment name="$(arg prefix)upper" parent="base" length="$(arg length)"/>
  <xacro:segment name="$(arg prefix)lower" parent="$(arg prefix)upper" length="$(arg length)"/>
</robot>
"""
XACRO_YAML = "mass: 1.5\nbound: 2.0\neffort: 40.0\n"


def xacro_package(folder: Path) -> Path:
    """``folder/tiny_arm/{urdf/tiny.urdf.xacro, urdf/segment.xacro, config/limits.yaml}``."""
    pkg = folder / "tiny_arm"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "config").mkdir()
    (pkg / "urdf" / "segment.xacro").write_text(XACRO_MACRO)
    (pkg / "config" / "limits.yaml").write_text(XACRO_YAML)
    top = pkg / "urdf" / "tiny.urdf.xacro"
    top.write_text(XACRO_TOP)
    return top


def xacro_expected_urdf(prefix: str, length: float) -> str:
    """The URDF the tiny xacro stands for, written out by hand."""

    def segment(name: str, parent: str) -> str:
        return (
            f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/><mass value="1.5"/>'
            '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial></link>'
            f'<joint name="{name}_joint" type="revolute"><origin xyz="0 0 {length}"/>'
            f'<parent link="{parent}"/><child link="{name}"/><axis xyz="0 1 0"/>'
            '<limit lower="-2" upper="2" effort="40" velocity="3"/></joint>'
        )

    return (
        '<robot name="tiny"><link name="base"/>'
        + segment(f"{prefix}upper", "base")
        + segment(f"{prefix}lower", f"{prefix}upper")
        + "</robot>"
    )


MJCF = """<mujoco model="menagerie_like">
  <compiler angle="radian"/>
  <default>
    <default class="arm">
      <joint damping="0.5" armature="0.1" axis="0 0 1" frictionloss="0.2"/>
      <position kp="100" forcerange="-40 40"/>
      <default class="big"><joint range="-2 2" damping="1.5"/></default>
      <default class="wrist"><joint armature="0.02"/><position forcerange="-5 6"/></default>
    </default>
  </default>
  <worldbody>
    <body name="base">
      <body name="l1" pos="0 0 0.1">
        <inertial pos="0 0 0.1" mass="2" diaginertia="0.01 0.01 0.005"/>
        <joint name="j1" class="big"/>
        <body name="l2" pos="0 0 0.2">
          <inertial pos="0.1 0 0" mass="1" diaginertia="0.005 0.005 0.002"/>
          <joint name="j2" class="arm" axis="0 1 0" range="-1.5 1.5"/>
          <body name="l3" pos="0.2 0 0">
            <inertial pos="0.05 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
            <joint name="j3" class="wrist" axis="1 0 0" range="-3 3"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="a1" joint="j1" class="big"/>
    <motor name="a2" joint="j2" ctrlrange="-20 20" ctrllimited="true" gear="2"/>
    <position name="a3" joint="j3" class="wrist"/>
  </actuator>
</mujoco>
"""
