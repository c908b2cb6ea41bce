# Scenario loading and validation (Protobuf text format -> plain structs).
add_library(formation_scenario STATIC scenario.cpp)
add_library(formation::scenario ALIAS formation_scenario)
target_include_directories(formation_scenario PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_scenario PUBLIC formation::core formation::loop PRIVATE formation::proto formation::netem)
