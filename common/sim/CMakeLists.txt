# In-process simulator and the run outputs shared with the distributed run.
add_library(formation_sim STATIC simulator.cpp run_data.cpp)
target_include_directories(formation_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(formation::sim ALIAS formation_sim)
target_link_libraries(formation_sim PUBLIC formation::scenario formation::core formation::loop formation::netem
  PRIVATE nlohmann_json::nlohmann_json)
formation_optimize_across_files(formation_sim)
