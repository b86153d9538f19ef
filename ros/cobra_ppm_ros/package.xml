<?xml version="1.0"?>
<package format="2">
  <name>cobra_ppm_ros</name>
  <version>0.1.0</version>
  <description>
    ROS 1 bridge to the COBRA-PPM inference service: scene messages, stability and
    counterfactual services, a next-best-action actionlib action and RViz markers of
    the decision and of the scene's supports.
  </description>
  <maintainer email="cobra-ppm@example.org">COBRA-PPM maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_depend>actionlib_msgs</build_depend>
  <build_depend>geometry_msgs</build_depend>
  <build_depend>std_msgs</build_depend>

  <exec_depend>message_runtime</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <!-- The client library of the service, from a checkout: pip install ./client
       (./client[grpc] for gRPC); it is not on PyPI. -->
  <exec_depend>python3-httpx</exec_depend>
</package>
