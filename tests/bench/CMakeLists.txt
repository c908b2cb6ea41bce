# Benchmarks (label: bench). They print figures; they never fail on speed.
add_executable(core_bench core_bench.cpp)
target_link_libraries(core_bench PRIVATE formation_sim formation_core benchmark::benchmark)
target_compile_definitions(core_bench PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME bench.core COMMAND core_bench --benchmark_min_time=0.2)
set_tests_properties(bench.core PROPERTIES LABELS bench)
