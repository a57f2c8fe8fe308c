<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>imu_bridge</name>
  <version>0.1.0</version>
  <description>The sensor unit's UART frames as standard ROS 2 IMU data.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>autocal_core</exec_depend>
  <exec_depend>autocal_store</exec_depend>
  <!-- noise_file: imu_noise's reader of noise.yaml (a ROS-free module) -->
  <exec_depend>imu_noise</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>calib_interfaces</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
