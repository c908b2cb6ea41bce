# Link emulation (delay, jitter, loss, reordering) for transport and simulator; no DDS.
add_library(formation_netem STATIC netem.cpp)
target_include_directories(formation_netem PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
add_library(formation::netem ALIAS formation_netem)
target_link_libraries(formation_netem PUBLIC formation::core)
formation_optimize_across_files(formation_netem)
