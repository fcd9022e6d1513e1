<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pe_hybrid</name>
  <version>0.1.0</version>
  <description>
    Planning (iLQG) and execution of the motion of a pneumatic-electric hybrid actuator:
    the planner, the PAM pressure converter, the motor/LQR stabilizer, the plant bridge
    (simulated arm, I/O board over UDP, board emulator), a rosbag2 recorder and player, and
    pe_launch. Pure Rust (ros2-client over DDS); the build runs cargo.
  </description>
  <maintainer email="pe_hybrid@example.org">pe_hybrid developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <!-- cargo (Rust 1.88 or newer) builds the executables. It is not declared as a rosdep
       key: rosdep's `cargo` installs the distribution's, which is older than 1.88 on
       Ubuntu 24.04 and Debian 12. Install Rust with rustup (docs/ros2-package.md). -->

  <depend>pe_hybrid_msgs</depend>
  <!-- The interfaces the nodes speak besides their own (on the wire only: nothing links
       against them). -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>unique_identifier_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
