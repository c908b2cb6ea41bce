cmake_minimum_required(VERSION 3.22)
project(formation VERSION 0.1.0 LANGUAGES CXX)

# Vision-based leader-follower formation control (Mariottini et al., T-RO 2009)
# as a distributed Fast DDS application. See README.md.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Release keeps assertions: the core asserts its invariants (README, "Error policy").
set(CMAKE_CXX_FLAGS_RELEASE "-O3" CACHE STRING "" FORCE)

option(FORMATION_NATIVE "Compile for the build machine's CPU (-march=native)" OFF)
option(FORMATION_BUILD_TESTS "Build the tests and benchmarks" ON)
option(FORMATION_BUILD_DDS "Build the Fast DDS transport and the services" ON)
option(FORMATION_FUZZ "Build the libFuzzer targets (clang), everything with ASan and UBSan" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)
# CI builds with warnings as errors (.ci/run): a warning is fixed, not silenced.
option(FORMATION_WERROR "Treat compiler warnings as errors" OFF)
if(FORMATION_WERROR)
  add_compile_options(-Werror)
endif()
# Nothing here reads errno after libm calls; this lets the compiler merge sin/cos.
add_compile_options(-fno-math-errno)
if(FORMATION_NATIVE)
  add_compile_options(-march=native)
endif()

if(FORMATION_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FORMATION_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -g)
  add_link_options(-fsanitize=address,undefined)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# Link-time optimisation of the loop's pure libraries (core, loop, sim, netem):
# their small functions (the geometry, the keyed noise, the filter's helpers)
# inline across files, about 8 % of a simulator follower-step (sim_speed.py).
include(CheckIPOSupported)
check_ipo_supported(RESULT formation_ipo_supported LANGUAGES CXX)
option(FORMATION_LTO "Link-time optimisation of the loop's libraries" ${formation_ipo_supported})
function(formation_optimize_across_files target)
  if(FORMATION_LTO AND NOT FORMATION_FUZZ AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    set_property(TARGET ${target} PROPERTY INTERPROCEDURAL_OPTIMIZATION ON)
  endif()
endfunction()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Protobuf REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(Boost REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
if(FORMATION_BUILD_DDS)
  find_package(fastcdr REQUIRED)
  find_package(fastrtps REQUIRED)
endif()

include(GNUInstallDirs)
add_subdirectory(idl)
add_subdirectory(common)
add_subdirectory(services)
# `cmake --install`: the binaries (above), and the scenarios, QoS profiles and
# security tooling they run with (docker/Dockerfile's runtime image).
install(DIRECTORY deploy/scenarios deploy/qos DESTINATION ${CMAKE_INSTALL_DATADIR}/formation)
install(PROGRAMS deploy/security/make_security.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/formation/security)

if(FORMATION_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)
endif()
