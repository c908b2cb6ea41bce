# Scenario loading and validation (Protobuf text format -> plain structs).
add_library(formation_scenario STATIC scenario.cpp)
target_include_directories(formation_scenario PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_scenario PUBLIC formation_core formation_loop PRIVATE formation_proto formation_netem)
