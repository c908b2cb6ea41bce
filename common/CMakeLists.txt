add_subdirectory(core)
add_subdirectory(scenario)
add_subdirectory(sim)
add_subdirectory(vision)
