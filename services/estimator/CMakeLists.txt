# The estimator/controller service (executable formation_estimator): main +
# node. The node and its intake checks are a library of their own
# (formation::estimator_node): formation_group and fuzz_observations link it.
add_library(formation_estimator_node STATIC estimator_node.cpp intake.cpp)
add_library(formation::estimator_node ALIAS formation_estimator_node)
target_include_directories(formation_estimator_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(formation_estimator_node PUBLIC formation::transport formation::runtime formation::scenario
                                                      formation::core)
add_executable(estimator_service main.cpp)
set_target_properties(estimator_service PROPERTIES OUTPUT_NAME formation_estimator)
target_link_libraries(estimator_service PRIVATE formation::estimator_node)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS estimator_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
