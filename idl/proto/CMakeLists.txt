# Protobuf messages: scenario schema and run record.
protobuf_generate_cpp(FORMATION_PROTO_SRCS FORMATION_PROTO_HDRS
  scenario.proto
  record.proto)
add_library(formation_proto STATIC ${FORMATION_PROTO_SRCS} ${FORMATION_PROTO_HDRS})
target_include_directories(formation_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(formation_proto PUBLIC protobuf::libprotobuf)
set_target_properties(formation_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Generated code is not ours to warn about.
target_compile_options(formation_proto PRIVATE -w)
