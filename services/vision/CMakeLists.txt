# The vision service (executable formation_vision): main + node.
add_executable(vision_service main.cpp vision_node.cpp)
set_target_properties(vision_service PROPERTIES OUTPUT_NAME formation_vision)
target_link_libraries(vision_service PRIVATE formation_transport formation_runtime formation_scenario formation_core
                                             formation_vision formation_video)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS vision_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
