<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>humanoid_gait</name>
  <version>0.1.0</version>
  <description>3-D humanoid walker (thesis model): ROS-free physics core and a ROS 2 node suite
    (plant, phase selector, reference generator, OPC controller, computed torque, MCAP recorder).</description>
  <maintainer email="humanoid-gait@example.com">humanoid_gait maintainers</maintainer>
  <license>Apache-2.0</license>

  <build_depend>python3-numba</build_depend>  <!-- the ahead-of-time kernel build (setup.py build_py) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
