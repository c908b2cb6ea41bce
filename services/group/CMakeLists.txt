# Grouped mode (executable formation_group): several followers' camera and
# executor nodes (and, decentralized, their estimators) in one process, built
# from the vision, executor and estimator services' nodes.
add_executable(group_service main.cpp group_node.cpp ../vision/vision_node.cpp ../executor/executor_node.cpp
                             ../estimator/estimator_node.cpp ../estimator/intake.cpp)
set_target_properties(group_service PROPERTIES OUTPUT_NAME formation_group)
target_link_libraries(group_service PRIVATE formation_transport formation_runtime formation_scenario formation_core
                                            formation_vision formation_video)
install(TARGETS group_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
