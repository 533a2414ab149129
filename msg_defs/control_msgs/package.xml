<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>Stand-in for ROS 2 Jazzy's control_msgs in a venv of the registry's ROS wheels, built by
    tray_transport's scripts/setup.sh: FollowJointTrajectory with JointTolerance and JointComponentTolerance,
    field for field as in control_msgs 5.8.0 (same type hashes). Only these three interfaces; a native install
    uses the real package.</description>
  <maintainer email="tray-transport@example.com">tray_transport developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
    <tray_transport_stand_in/>
  </export>
</package>
