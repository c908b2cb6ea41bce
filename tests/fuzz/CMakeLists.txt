# libFuzzer targets (FORMATION_FUZZ=ON, clang): the scenario parser, the
# observation-to-estimator path, the blob detector, the live view's Foxglove
# client messages, the RTPS guard, and Fast DDS's own receive path (the
# library, not the project: fuzz_fastdds_receive.cpp). Every target of the build
# is compiled with ASan and UBSan (top-level CMakeLists.txt); run them with
# tests/fuzz/run_fuzzers.sh.
function(formation_fuzzer name)
  add_executable(${name} ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

formation_fuzzer(fuzz_scenario fuzz_scenario.cpp)
target_link_libraries(fuzz_scenario PRIVATE formation::scenario formation::core)

formation_fuzzer(fuzz_observations fuzz_observations.cpp)
target_link_libraries(fuzz_observations PRIVATE formation::estimator_node formation::dds_types fastcdr)

formation_fuzzer(fuzz_detector fuzz_detector.cpp)
target_link_libraries(fuzz_detector PRIVATE formation::vision formation::scenario)

formation_fuzzer(fuzz_foxglove fuzz_foxglove.cpp)
target_link_libraries(fuzz_foxglove PRIVATE formation::view nlohmann_json::nlohmann_json)

formation_fuzzer(fuzz_rtps_guard fuzz_rtps_guard.cpp)
target_link_libraries(fuzz_rtps_guard PRIVATE formation::rtps)

foreach(variant fuzz_fastdds_receive fuzz_fastdds_receive_raw)
  formation_fuzzer(${variant} fuzz_fastdds_receive.cpp)
  target_link_libraries(${variant} PRIVATE formation::rtps fastrtps)
endforeach()
target_compile_definitions(fuzz_fastdds_receive_raw PRIVATE FORMATION_FUZZ_RAW)

# Seed inputs (a plain program, not a fuzzer).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_compile_definitions(fuzz_make_seeds PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(fuzz_make_seeds PRIVATE formation::rtps formation::dds_types formation::vision formation::scenario formation::core fastcdr)
