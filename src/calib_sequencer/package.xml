<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>calib_sequencer</name>
  <version>0.1.0</version>
  <description>Calibration procedures run as a ROS 2 action and recorded to MCAP.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>autocal_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>calib_interfaces</exec_depend>
  <exec_depend>calib_solver</exec_depend>
  <!-- offline_recording: the simulator's unit written straight to a bag (rig_sim's ROS-free core) -->
  <exec_depend>rig_sim</exec_depend>
  <exec_depend>rotary_table</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>

  <exec_depend>builtin_interfaces</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
