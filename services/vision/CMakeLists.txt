# The vision service (executable formation_vision): main + node. The node is a
# library of its own (formation::vision_node): formation_group links it too.
add_library(formation_vision_node STATIC vision_node.cpp)
add_library(formation::vision_node ALIAS formation_vision_node)
target_include_directories(formation_vision_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(formation_vision_node PUBLIC formation::transport formation::runtime formation::scenario
                                                   formation::core formation::vision formation::video)
add_executable(vision_service main.cpp)
set_target_properties(vision_service PROPERTIES OUTPUT_NAME formation_vision)
target_link_libraries(vision_service PRIVATE formation::vision_node)
# `formation run` finds the services beside itself (OUT/bin).
install(TARGETS vision_service RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
