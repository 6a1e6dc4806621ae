<?xml version="1.0"?>
<!--
  The two-joint arm of the paper's Section 4 (Yao, Chan, Wang 1994). The paper takes its
  robot from an earlier paper whose parameters we do not have; these are our choice,
  documented in the README ("The paper's arm"):
    - the arm moves in the world x-y plane, joints turn about +z; the x-y plane is vertical
      with y up, so gravity is (0, -9.81, 0) in both the plant and the controller model;
    - base (joint 1 axis) at (-0.35, 0.05, 0) so that the whole task sector of Section 4
      (r_p in [0, 0.28] m along the line through the surface's rotation axis, the world z
      axis, at phi in [pi/4, pi/2]) lies between 0.35 m and 0.57 m from the base, well
      inside the annulus 0.1 m .. 0.7 m the links reach;
    - link 1: 0.40 m, 2.0 kg, uniform rod; link 2: 0.30 m, 1.5 kg, uniform rod;
    - tool: a 0.25 kg probe with a wrist force/torque frame at the tip of link 2; its
      origin is the contact point x(q).
  These are the nominal ("catalogue") values: the plant simulates them (optionally scaled)
  and the controller's model uses configured estimates of them.
-->
<robot name="vsa_two_link_arm">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="-0.35 0.05 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="60.0" velocity="10.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0010" ixy="0" ixz="0" iyy="0.026667" iyz="0" izz="0.026667"/>
    </inertial>
    <visual>
      <origin xyz="0.20 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.40"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="40.0" velocity="10.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.01125" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.018" length="0.30"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.00004" ixy="0" ixz="0" iyy="0.00004" iyz="0" izz="0.00004"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.012"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
  </link>
</robot>
