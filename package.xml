<?xml version="1.0"?>
<package format="3">
  <name>drillstring_twin</name>
  <version>0.1.0</version>
  <description>
    Digital twin of drill-string torsional stick-slip (lumped multi-disk model after
    Liu et al. 2019, Applied Mathematical Modelling 76): simulator, regime analysis,
    scenario, advisor and recorder nodes.
  </description>
  <maintainer email="dev@drillstring-twin.invalid">drillstring_twin developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pil</exec_depend>

  <!--
    Bag writing and reading use pure-Python libraries that rosdep does not cover;
    install them with pip (the pins are in requirements/ros-jazzy.txt):
      rosbags==0.11.9            writes rosbag2 directories with MCAP storage
      mcap==1.6.0                reads MCAP files
      mcap-ros2-support==0.6.0   decodes ros2msg-encoded MCAP messages
    The live view's Foxglove WebSocket server, likewise (pin in requirements/python.txt):
      foxglove-sdk==0.30.3
  -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-protobuf</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
