# The estimator/controller service (executable formation_estimator): main + node.
add_executable(estimator_service main.cpp estimator_node.cpp intake.cpp)
set_target_properties(estimator_service PROPERTIES OUTPUT_NAME formation_estimator)
target_link_libraries(estimator_service PRIVATE formation_transport formation_runtime formation_scenario formation_core)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS estimator_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
