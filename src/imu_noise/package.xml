<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>imu_noise</name>
  <version>0.1.0</version>
  <description>Free of ROS: the overlapping Allan deviation of a recording's IMU axes streamed from its bag, the IEEE Std 952 noise terms with uncertainties, the noise files (noise.yaml, Kalibr imu.yaml, noise.html), static detection and the table-free calibration from static poses.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>autocal_core</exec_depend>
  <exec_depend>calib_solver</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
