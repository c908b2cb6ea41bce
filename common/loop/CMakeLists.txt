# The leader's loop and the robots' rules, shared by `formation sim` and the
# services: the per-follower tracker and its bank (LeaderLoop), the leader's
# active sensing (ActiveSensing), the pairing of
# a measurement's halves, a robot's command rule (CommandHold), the geometric
# camera and the liveness rule. Eigen, formation_core and formation_netem (link
# models) only: no DDS, no clock, no printing.
add_library(formation_loop STATIC
  leader_loop.cpp
  active_sensing.cpp
  pairing.cpp
  command_hold.cpp
  command_gate.cpp
  plant.cpp
  camera.cpp
  liveness.cpp)
add_library(formation::loop ALIAS formation_loop)
target_include_directories(formation_loop PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_loop PUBLIC formation::core formation::netem Eigen3::Eigen)
formation_optimize_across_files(formation_loop)
