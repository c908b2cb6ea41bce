# Core library: kinematic model, EKF, observability monitor, controller, NEES,
# delay-aware fusion, a follower's standing (lost, back, settling).
# Eigen (and Boost.Math's chi-square quantile) only: no DDS, no OpenCV, no clock.
add_library(formation_core STATIC
  model.cpp
  ekf.cpp
  observability.cpp
  controller.cpp
  nees.cpp
  delayed_fusion.cpp
  standing.cpp)
add_library(formation::core ALIAS formation_core)
target_include_directories(formation_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Boost is in its public headers (delayed_fusion.h: boost::circular_buffer).
target_link_libraries(formation_core PUBLIC Eigen3::Eigen Boost::headers)
formation_optimize_across_files(formation_core)
