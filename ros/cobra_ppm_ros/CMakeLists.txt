cmake_minimum_required(VERSION 3.0.2)
project(cobra_ppm_ros)

find_package(catkin REQUIRED COMPONENTS
  message_generation actionlib_msgs geometry_msgs std_msgs)

catkin_python_setup()

add_message_files(FILES Block.msg Tower.msg Noise.msg Placement.msg Routes.msg
  PositionPrior.msg Sample.msg Support.msg)
add_service_files(FILES Stability.srv Counterfactual.srv)
add_action_files(FILES NextBestAction.action)
generate_messages(DEPENDENCIES actionlib_msgs geometry_msgs std_msgs)

catkin_package(CATKIN_DEPENDS message_runtime actionlib_msgs geometry_msgs std_msgs)

catkin_install_python(PROGRAMS scripts/bridge
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
