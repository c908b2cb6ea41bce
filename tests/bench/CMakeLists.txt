# Benchmarks (label: bench). They print figures; they never fail on speed.
add_executable(core_bench core_bench.cpp)
target_link_libraries(core_bench PRIVATE formation::sim formation::loop formation::core benchmark::benchmark)
target_compile_definitions(core_bench PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME bench.core COMMAND core_bench --benchmark_min_time=0.2)
set_tests_properties(bench.core PROPERTIES LABELS bench)
# formation sim's speed: one follower-step against the EKF, the whole command against its loop.
add_test(NAME bench.sim_speed COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/sim_speed.py ${PROJECT_SOURCE_DIR}
  ${CMAKE_BINARY_DIR})
set_tests_properties(bench.sim_speed PROPERTIES LABELS bench RUN_SERIAL TRUE)
# Detector against the straightforward OpenCV pipeline, side by side, two sizes.
add_test(NAME bench.vision_320x240 COMMAND formation vision-eval --frames 2000 --width 320 --height 240
  --out ${CMAKE_BINARY_DIR}/bench/vision_320x240)
add_test(NAME bench.vision_640x480 COMMAND formation vision-eval --frames 1000 --width 640 --height 480
  --out ${CMAKE_BINARY_DIR}/bench/vision_640x480)
set_tests_properties(bench.vision_320x240 bench.vision_640x480 PROPERTIES LABELS bench)
# The machine's own stalls next to a run (scale_sweep.py --probe): per-CPU SCHED_FIFO samples.
add_executable(formation_machine_probe machine_probe.cpp)
target_link_libraries(formation_machine_probe PRIVATE CLI11::CLI11 Threads::Threads)
# What one sample's wake-up costs on this machine: a futex hand-off between two CPUs and on one.
add_test(NAME bench.machine_handoff COMMAND formation_machine_probe --handoff --duration 10
  --out ${CMAKE_CURRENT_BINARY_DIR}/machine_handoff.csv)
set_tests_properties(bench.machine_handoff PROPERTIES LABELS bench RUN_SERIAL TRUE)
# Scaling sweep of the distributed system (q = 1 .. 32 followers as separate processes).
add_test(NAME bench.scale COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scale_sweep.py ${CMAKE_BINARY_DIR}/bin
  ${CMAKE_BINARY_DIR}/bench/scale)
set_tests_properties(bench.scale PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 1800)
if(FORMATION_BUILD_DDS)
  # The live view's CPU at q = 8, 100 Hz, with a browser and a Foxglove client, beside the estimator's.
  add_test(NAME bench.view_cpu COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/view_cpu.py ${CMAKE_BINARY_DIR}/bin
    ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bench/view_cpu ${CMAKE_BINARY_DIR}/test-out/view-npm)
  set_tests_properties(bench.view_cpu PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 900 FIXTURES_REQUIRED view_npm)
  # The DDS floor (a ping-pong over the project's transport) next to the project's hops.
  add_executable(formation_pingpong pingpong.cpp)
  target_link_libraries(formation_pingpong PRIVATE formation::transport formation::runtime CLI11::CLI11)
  add_test(NAME bench.dds_floor COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/pingpong.sh ${CMAKE_BINARY_DIR}/bin
    ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bench/dds_floor)
  set_tests_properties(bench.dds_floor PROPERTIES LABELS bench RUN_SERIAL TRUE)
  # Resident memory per DDS entity: a stream writer, a stream reader, a remote participant matched.
  add_executable(formation_entity_memory entity_memory.cpp)
  target_link_libraries(formation_entity_memory PRIVATE formation::transport formation::runtime CLI11::CLI11 spdlog::spdlog)
  add_test(NAME bench.entity_memory COMMAND /bin/sh -c
    "${CMAKE_BINARY_DIR}/bin/formation_entity_memory --domain 97 --count 16 && ${CMAKE_BINARY_DIR}/bin/formation_entity_memory --domain 97 --count 16 --udp-only")
  set_tests_properties(bench.entity_memory PROPERTIES LABELS bench RUN_SERIAL TRUE)
  # Centralized against decentralized: each host's CPU and memory against q (docs/decentralized.md, study 2).
  add_test(NAME bench.decentralized_scale COMMAND /bin/sh -c
    "/usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/decentralized_scale.py ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/bench/decentralized_scale --q 1,2,4 && /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/decentralized_scale.py ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/bench/decentralized_scale --q 8,16 --time-scale 0.25")
  set_tests_properties(bench.decentralized_scale PROPERTIES LABELS bench TIMEOUT 1800 RUN_SERIAL TRUE)
endif()
# Active sensing (docs/active-sensing.md): formation sim Monte Carlo of the
# leader as planned, weaving and choosing by a receding horizon.
add_test(NAME bench.active_sensing COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/active_sensing_study.py
  ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bench/active_sensing 15 1)
set_tests_properties(bench.active_sensing PROPERTIES LABELS bench TIMEOUT 900)
# Centralized against decentralized under link delay and loss (docs/decentralized.md).
add_test(NAME bench.decentralized COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/decentralized_study.py
  ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bench/decentralized 15 1)
set_tests_properties(bench.decentralized PROPERTIES LABELS bench TIMEOUT 900)
