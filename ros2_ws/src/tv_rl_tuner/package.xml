<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tv_rl_tuner</name>
  <version>0.1.0</version>
  <description>DDPG tuner of the control weights W_df (learner, environment, training), the GA baseline, the paper's evaluation and the tuner node.</description>
  <maintainer email="tv-dev@example.com">tv developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tv_common</exec_depend>
  <exec_depend>tv_bag</exec_depend>
  <exec_depend>tv_controller</exec_depend>
  <exec_depend>tv_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tv_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
