<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vsa_control</name>
  <version>0.1.0</version>
  <description>
    Variable structure adaptive (VSA) motion and force control of robot manipulators
    (Yao, Chan and Wang, Automatica 30(9), 1994): a controller node, a PyBullet plant node
    with a compliant moving surface, a launcher, recorder and report tools.
  </description>
  <maintainer email="maintainers@vsa-control.invalid">vsa_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- PyBullet: rosdep has only a pip key for it (python3-pybullet-pip); pip installs it (requirements.txt) -->
  <!-- numba (compiled control step): rosdep's python3-numba resolves on Debian and on Ubuntu
       bionic/focal only, not on Jazzy's Ubuntu 24.04: pip installs it (requirements.txt) -->
  <!-- rosbags (MCAP bags), dask and distributed (Monte Carlo study): pip installs them (requirements.txt) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- ruff (test/test_lint.py) has no rosdep key we could verify: pip installs it (requirements.txt) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
