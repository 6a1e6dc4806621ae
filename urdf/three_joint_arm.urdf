<?xml version="1.0"?>
<!--
  A spatial three-joint arm (base yaw, shoulder pitch, elbow pitch) for tasks with
  x = (x, y, z), e.g. m = 2 surfaces meeting in an edge. Gravity (0, 0, -9.81).
  Nominal values: upper arm 0.35 m / 2.0 kg, forearm 0.30 m / 1.2 kg, tool 0.2 kg.
-->
<robot name="vsa_three_joint_arm">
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
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>

  <joint name="yaw" type="revolute">
    <parent link="base_link"/>
    <child link="turret"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="60.0" velocity="5.0"/>
  </joint>
  <link name="turret">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/>
    </inertial>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="80.0" velocity="5.0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0010" ixy="0" ixz="0" iyy="0.020417" iyz="0" izz="0.020417"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.35"/></geometry>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="50.0" velocity="5.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.009" iyz="0" izz="0.009"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.018" length="0.30"/></geometry>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.00003" iyz="0" izz="0.00003"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.005"/></geometry>
    </collision>
  </link>
</robot>
