# Protobuf messages: scenario schema, run record, and Foxglove's well-known
# schemas the live view serves (foxglove/, imported as "foxglove/X.proto").
set(formation_foxglove_protos ArrowPrimitive Color CubePrimitive CylinderPrimitive FrameTransform FrameTransforms
  KeyValuePair LinePrimitive ModelPrimitive Point3 Pose Quaternion SceneEntity SceneEntityDeletion SceneUpdate
  SpherePrimitive TextPrimitive TriangleListPrimitive Vector3)
set(formation_protos scenario.proto record.proto)
foreach(p ${formation_foxglove_protos})
  list(APPEND formation_protos foxglove/${p}.proto)
endforeach()
add_library(formation_proto STATIC ${formation_protos})
add_library(formation::proto ALIAS formation_proto)
protobuf_generate(TARGET formation_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(formation_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(formation_proto PUBLIC protobuf::libprotobuf)
set_target_properties(formation_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
# Generated code is not ours to warn about.
target_compile_options(formation_proto PRIVATE -w)
