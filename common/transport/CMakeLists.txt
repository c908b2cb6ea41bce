# Transport: the only library that includes Fast DDS headers.
add_library(formation_transport STATIC transport.cpp raw_floor.cpp guarded_transport.h)
add_library(formation::transport ALIAS formation_transport)
target_include_directories(formation_transport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_transport PUBLIC formation::dds_types formation::netem formation::runtime formation::rtps PRIVATE fastrtps fastcdr)
