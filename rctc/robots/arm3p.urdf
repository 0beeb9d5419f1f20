<?xml version="1.0"?>
<!-- rctc's own 3-DOF spatial arm (continuous yaw - unaligned prismatic - unaligned revolute) for fast tests: non-trivial COMs, full
     inertia tensors (rotated inertial frames), a tilted third joint and a tool frame.
     Written for rctc (issue 12); units SI. -->
<robot name="arm3p">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.01 -0.02 0.12" rpy="0.1 -0.2 0.3"/>
      <mass value="3.2"/>
      <inertia ixx="0.031" ixy="0.002" ixz="-0.001" iyy="0.027" iyz="0.0015" izz="0.012"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.18 0.015 0.02" rpy="0.05 0.1 -0.15"/>
      <mass value="2.4"/>
      <inertia ixx="0.004" ixy="-0.0007" ixz="0.0004" iyy="0.036" iyz="0.0002" izz="0.035"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.14 -0.01 0.005" rpy="-0.2 0.05 0.1"/>
      <mass value="1.3"/>
      <inertia ixx="0.0015" ixy="0.0002" ixz="-0.0001" iyy="0.011" iyz="0.0003" izz="0.0105"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="yaw" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="60" velocity="2.5"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.05 0.25" rpy="0 0 0"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-0.2" upper="0.3" effort="200" velocity="0.5"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.35 0 0.01" rpy="0.05 0 0.1"/>
    <axis xyz="0.48 0.6 0.64"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="3.0"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.3 0 0" rpy="0 0.2 0"/>
  </joint>
</robot>
