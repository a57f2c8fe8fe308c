<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>autocal</name>
  <version>0.1.0</version>
  <description>The autocal command line and the whole-graph runner.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>autocal_core</exec_depend>
  <exec_depend>autocal_store</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>calib_interfaces</exec_depend>
  <exec_depend>imu_bridge</exec_depend>
  <exec_depend>rotary_table</exec_depend>
  <exec_depend>calib_sequencer</exec_depend>
  <exec_depend>calib_solver</exec_depend>
  <exec_depend>rig_sim</exec_depend>
  <exec_depend>operator_console</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>imu_noise</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-setproctitle</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
