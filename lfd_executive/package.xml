<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lfd_executive</name>
  <version>0.1.0</version>
  <description>DMP planner, learning pipeline, FSA executive and the lfd command line (Niekum 2013 Algorithms 4 and 5).</description>
  <maintainer email="maintainers@lfd.dev">lfd maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>lfd_segmentation</exec_depend>
  <exec_depend>lfd_sim_bridge</exec_depend>
  <exec_depend>lfd_frames</exec_depend>
  <exec_depend>lfd_fsa</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <exec_depend>launch</exec_depend>       <!-- launch/*.launch.py (ros2 launch) -->
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
