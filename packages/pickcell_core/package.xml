<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pickcell_core</name>
  <version>0.1.0</version>
  <description>The simulated parcel-picking cell (PyBullet world, camera, pick primitives, scripted expert, Gymnasium env) as pure Python, without rclpy.</description>
  <maintainer email="maintainers@pickcell.dev">pickcell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
