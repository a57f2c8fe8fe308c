<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>autocal_store</name>
  <version>0.1.0</version>
  <description>The lab's memory, free of ROS: the calibration store (SQLite or PostgreSQL), the import of run directories, history and drift, exports (imucal JSON, Kalibr-style YAML, calConsts), verification against acceptance limits and the certificate.</description>
  <maintainer email="autocal@example.invalid">autocal developers</maintainer>
  <license>MIT</license>

  <exec_depend>autocal_core</exec_depend>
  <exec_depend>calib_solver</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip packages SQLAlchemy and psycopg (requirements.txt); SQLAlchemy loads psycopg for postgresql:// URLs -->
  <exec_depend>python3-sqlalchemy</exec_depend>
  <exec_depend>python3-psycopg</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-imucal-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
