# DDS topic types: fastddsgen 2.3.0 generates them into the build tree.
find_program(FASTDDSGEN fastddsgen REQUIRED)
set(DDS_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/dds)
set(DDS_GEN_SRCS ${DDS_GEN_DIR}/formation.cxx ${DDS_GEN_DIR}/formationPubSubTypes.cxx)
set(DDS_GEN_HDRS ${DDS_GEN_DIR}/formation.h ${DDS_GEN_DIR}/formationPubSubTypes.h)
add_custom_command(
  OUTPUT ${DDS_GEN_SRCS} ${DDS_GEN_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${DDS_GEN_DIR}
  COMMAND ${FASTDDSGEN} -replace -d ${DDS_GEN_DIR} -I ${CMAKE_CURRENT_SOURCE_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/formation.idl
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/formation.idl
  COMMENT "fastddsgen formation.idl")
add_library(formation_dds_types STATIC ${DDS_GEN_SRCS} ${DDS_GEN_HDRS})
add_library(formation::dds_types ALIAS formation_dds_types)
target_include_directories(formation_dds_types PUBLIC ${DDS_GEN_DIR})
target_link_libraries(formation_dds_types PUBLIC fastcdr fastrtps)
target_compile_options(formation_dds_types PRIVATE -w)
