<?xml version="1.0"?>
<!--
  The two-joint arm of the paper's Section 4 (Yao, Chan, Wang 1994). The paper takes its
  robot from an earlier paper whose parameters we do not have; these are our choice,
  documented in the README ("The paper's arm"):
    - the arm moves in the horizontal world x-y plane, joints turn about +z (the vertical
      axis the surface turns about in Fig. 2), gravity is (0, 0, -9.81) and G(q) = 0 in the
      plane of motion (a vertical-plane variant is a matter of the gravity parameter);
    - base (joint 1 axis) at (-0.35, 0.05, 0) so that the whole task sector of Section 4
      (r_p in [0, 0.28] m along the line through the surface's rotation axis, the world z
      axis, at phi in [pi/4, pi/2]) lies between 0.35 m and 0.57 m from the base, well
      inside the annulus 0.1 m .. 0.7 m the links reach;
    - link 1: 0.40 m, 6.0 kg, uniform rod; link 2: 0.30 m, 4.0 kg, uniform rod (a
      direct-drive research arm: heavy enough that the paper's gains with a 2.5 ms sample
      keep the boundary-layer loop (eps + delta_r) / Delta discrete-time stable);
    - tool: a 0.5 kg probe with a wrist force/torque frame at the tip of link 2; its
      origin is the contact point x(q).
  These are the nominal ("catalogue") values: the plant simulates them (optionally scaled)
  and the controller's model uses configured estimates of them.
-->
<robot name="vsa_two_link_arm">
  <!-- world and base_link are fixed: their inertia never enters the dynamics; it is given
       only so that loaders (PyBullet) need not invent one and warn -->
  <link name="world">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="-0.35 0.05 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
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
    <limit lower="-6.2832" upper="6.2832" effort="100.0" velocity="10.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.08"/>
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
    <limit lower="-3.1416" upper="3.1416" effort="60.0" velocity="10.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/>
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
      <mass value="0.5"/>
      <inertia ixx="0.00008" ixy="0" ixz="0" iyy="0.00008" iyz="0" izz="0.00008"/>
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
