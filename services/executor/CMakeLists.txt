# The executor service (executable formation_executor): main + node. The node is
# a library of its own (formation::executor_node): formation_group links it too.
add_library(formation_executor_node STATIC executor_node.cpp)
add_library(formation::executor_node ALIAS formation_executor_node)
target_include_directories(formation_executor_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(formation_executor_node PUBLIC formation::transport formation::runtime formation::scenario
                                                     formation::core)
add_executable(executor_service main.cpp)
set_target_properties(executor_service PROPERTIES OUTPUT_NAME formation_executor)
target_link_libraries(executor_service PRIVATE formation::executor_node)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS executor_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
