# The bad actor (executable formation_badactor): invalid samples for fault tests.
add_executable(badactor_service main.cpp badactor_node.cpp)
set_target_properties(badactor_service PROPERTIES OUTPUT_NAME formation_badactor)
target_link_libraries(badactor_service PRIVATE formation::transport formation::runtime formation::scenario formation::core)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS badactor_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
