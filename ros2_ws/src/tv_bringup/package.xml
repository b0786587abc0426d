<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tv_bringup</name>
  <version>0.1.0</version>
  <description>The tv command and its subcommands (run, launch, train, ga, eval, bag, bench) and the graph launcher with its monitor.</description>
  <maintainer email="tv-dev@example.com">tv developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tv_common</exec_depend>
  <exec_depend>tv_sim</exec_depend>
  <exec_depend>tv_controller</exec_depend>
  <exec_depend>tv_bag</exec_depend>
  <exec_depend>tv_rl_tuner</exec_depend>
  <exec_depend>tv_foxglove</exec_depend>
  <exec_depend>tv_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
