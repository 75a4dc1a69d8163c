<?xml version="1.0"?>
<robot name="two_link">
  <link name="base_link">
    <visual name="base_pivot">
      <geometry>
        <sphere radius="0.05" />
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
      <material name="base">
        <color rgba="0.2 0.2 0.2 1.0" />
      </material>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
      <mass value="10.0" />
      <inertia ixx="1e-12" ixy="0.0" ixz="0.0" iyy="1e-12" iyz="0.0" izz="1e-12" />
    </inertial>
    <visual name="link1_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0" />
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0" />
      <material name="rod">
        <color rgba="0.6 0.6 0.65 1.0" />
      </material>
    </visual>
    <visual name="link1_mass">
      <geometry>
        <sphere radius="0.08" />
      </geometry>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
      <material name="mass">
        <color rgba="0.85 0.3 0.1 1.0" />
      </material>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
      <mass value="1.0" />
      <inertia ixx="1e-12" ixy="0.0" ixz="0.0" iyy="1e-12" iyz="0.0" izz="1e-12" />
    </inertial>
    <visual name="link2_rod">
      <geometry>
        <cylinder radius="0.03" length="1.0" />
      </geometry>
      <origin xyz="0.5 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0" />
      <material name="rod">
        <color rgba="0.6 0.6 0.65 1.0" />
      </material>
    </visual>
    <visual name="link2_mass">
      <geometry>
        <sphere radius="0.08" />
      </geometry>
      <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
      <material name="mass">
        <color rgba="0.85 0.3 0.1 1.0" />
      </material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link" />
    <child link="link1" />
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
    <axis xyz="0.0 -1.0 0.0" />
    <limit effort="1000.0" velocity="50.0" lower="-3.141592653589793" upper="3.141592653589793" />
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="1.0 0.0 0.0" rpy="0.0 -0.0 0.0" />
    <axis xyz="0.0 -1.0 0.0" />
    <limit effort="1000.0" velocity="50.0" lower="-3.141592653589793" upper="3.141592653589793" />
  </joint>
  <material name="rod">
    <color rgba="0.6 0.6 0.65 1.0" />
  </material>
  <material name="mass">
    <color rgba="0.85 0.3 0.1 1.0" />
  </material>
  <material name="base">
    <color rgba="0.2 0.2 0.2 1.0" />
  </material>
</robot>
