# Record conversions: DDS samples (idl/formation.idl) to and from the run
# record's Protobuf messages (idl/proto/record.proto). The recorder writes with
# them, formation play reads back with them, the live view serves them.
add_library(formation_record STATIC convert.cpp)
add_library(formation::record ALIAS formation_record)
target_include_directories(formation_record PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_record PUBLIC formation::dds_types formation::proto)
