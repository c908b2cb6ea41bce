# Service runtime: run clock, signals, common options, the logger (no DDS).
add_library(formation_runtime STATIC runtime.cpp clock_sync.cpp)
target_include_directories(formation_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(formation::runtime ALIAS formation_runtime)
target_link_libraries(formation_runtime PUBLIC CLI11::CLI11 Threads::Threads spdlog::spdlog PRIVATE formation::netem)
