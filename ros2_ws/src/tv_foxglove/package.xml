<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tv_foxglove</name>
  <version>0.1.0</version>
  <description>Live view of the tv graph in Foxglove: a bridge node that serves every /tv topic, /clock and /diagnostics as raw CDR over the Foxglove WebSocket protocol (foxglove-sdk), and the shipped layout.</description>
  <maintainer email="tv-dev@example.com">tv developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tv_common</exec_depend>
  <exec_depend>tv_bag</exec_depend>
  <exec_depend>tv_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
