<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ciscvx_ros</name>
  <version>0.1.0</version>
  <description>
    Contact-implicit trajectory planning for planar legged robots with CI-SCvx
    (continuous-time successive convexification), served as ROS 2 nodes: a planner and a
    MuJoCo tracker.
  </description>
  <maintainer email="dev@ciscvx.invalid">ciscvx developers</maintainer>
  <license>Apache-2.0</license>

  <depend>ciscvx_interfaces</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- jax, clarabel, mujoco, gymnasium and rosbags have no rosdep keys:
       `pip install -r requirements-core.txt`; rviz2 (launch argument rviz:=true) is optional -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
