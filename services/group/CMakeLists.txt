# Grouped mode (executable formation_group): several followers' camera and
# executor nodes (and, decentralized, their estimators) in one process, linked
# from the vision, executor and estimator services' node libraries.
add_executable(group_service main.cpp group_node.cpp)
set_target_properties(group_service PROPERTIES OUTPUT_NAME formation_group)
target_link_libraries(group_service PRIVATE formation::vision_node formation::executor_node formation::estimator_node)
install(TARGETS group_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
