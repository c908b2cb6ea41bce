# The recorder service (executable formation_recorder): main + node.
add_executable(recorder_service main.cpp recorder_node.cpp)
set_target_properties(recorder_service PROPERTIES OUTPUT_NAME formation_recorder)
target_link_libraries(recorder_service PRIVATE formation::transport formation::runtime formation::scenario formation::core
                                               formation::proto formation::record)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS recorder_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
