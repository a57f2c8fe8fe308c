<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>autocal_core</name>
  <version>0.1.0</version>
  <description>What every autocal package shares, free of ROS: the kinematic convention, the frame layout, the calibration value object, the checks of the YAML inputs, the reader of run recordings.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>ament_index_python</exec_depend>
  <!-- Only autocal_core.params.declare (called by nodes) imports these; every other module is ROS-free. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the run recording's reader; pip packages mcap and mcap-ros2-support (requirements.txt) -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
