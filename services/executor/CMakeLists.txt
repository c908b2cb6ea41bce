# The executor service (executable formation_executor): main + node.
add_executable(executor_service main.cpp executor_node.cpp)
set_target_properties(executor_service PROPERTIES OUTPUT_NAME formation_executor)
target_link_libraries(executor_service PRIVATE formation_transport formation_runtime formation_scenario formation_core)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS executor_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
