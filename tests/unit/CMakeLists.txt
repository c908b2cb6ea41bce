# Unit tests (label: unit): core, scenario, simulator, vision, runtime, and the
# transport in one process.
add_executable(unit_tests
  model_test.cpp
  observability_test.cpp
  ekf_test.cpp
  controller_test.cpp
  nees_test.cpp
  scenario_test.cpp
  sim_test.cpp
  vision_test.cpp
  runtime_test.cpp
  delay_test.cpp
  watchdog_test.cpp
  standing_test.cpp
  loop_test.cpp
  command_gate_test.cpp
  reproduce_test.cpp
  view_test.cpp
  mcap_test.cpp
  active_sensing_test.cpp
  clock_sync_test.cpp
  launcher_test.cpp
  rtps_guard_test.cpp
  # The launcher's processes and start handshake (part of the formation tool).
  ${PROJECT_SOURCE_DIR}/services/formation/launcher.cpp
  # The paper's claims (pure: rows in, claims out), part of the formation tool.
  ${PROJECT_SOURCE_DIR}/services/formation/reproduce.cpp
  # The launchers' choice of run and clock check (pure; their DDS link is not built here).
  ${PROJECT_SOURCE_DIR}/services/formation/launch_sync.cpp
  # A run's record read back and its verdict (pure: facts in, reasons out).
  verdict_test.cpp
  ${PROJECT_SOURCE_DIR}/services/formation/record_analysis.cpp)
target_include_directories(unit_tests PRIVATE ${PROJECT_SOURCE_DIR}/services/formation)
target_link_libraries(unit_tests PRIVATE formation::sim formation::loop formation::vision formation::video formation::scenario formation::runtime
  formation::netem formation::view formation::mcap formation::rtps formation::core formation::proto nlohmann_json::nlohmann_json
  GTest::gtest_main)
target_compile_definitions(unit_tests PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
include(GoogleTest)
# The pure unit tests in one process: as 389 processes (each loading OpenCV,
# Protobuf and Fast DDS, about 0.18 s) they took 75 s of the README's suite,
# in one 5 s. gtest's output names any test that fails.
add_test(NAME unit.all COMMAND unit_tests)
set_tests_properties(unit.all PROPERTIES LABELS unit TIMEOUT 300)

if(FORMATION_BUILD_DDS)
  add_executable(transport_tests transport_test.cpp launch_link_test.cpp
    # The launchers' link over DDS (part of the formation tool).
    ${PROJECT_SOURCE_DIR}/services/formation/launch_sync.cpp)
  target_include_directories(transport_tests PRIVATE ${PROJECT_SOURCE_DIR}/services/formation)
  target_compile_definitions(transport_tests PRIVATE FORMATION_HAS_TRANSPORT)
  target_link_libraries(transport_tests PRIVATE formation::transport formation::runtime formation::netem GTest::gtest_main)
  target_compile_definitions(transport_tests PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(transport_tests PROPERTIES LABELS unit RUN_SERIAL TRUE)
  # DDS Security (label security): its material (deploy/security/make_security.sh,
  # our CA and an intruder's) made once per test run by the fixture test
  # security.material, not once per test process.
  set(security_material ${CMAKE_BINARY_DIR}/test-out/security-material)
  add_executable(security_tests security_test.cpp)
  target_compile_definitions(security_tests PRIVATE FORMATION_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FORMATION_SECURITY_MATERIAL="${security_material}")
  target_link_libraries(security_tests PRIVATE formation::transport GTest::gtest_main)
  add_test(NAME security.material COMMAND bash -c
    "rm -rf '${security_material}' && bash '${PROJECT_SOURCE_DIR}/deploy/security/make_security.sh' '${security_material}/formation' 2 >/dev/null && bash '${PROJECT_SOURCE_DIR}/deploy/security/make_security.sh' '${security_material}/intruder' 2 --ca-name intruder >/dev/null")
  set_tests_properties(security.material PROPERTIES LABELS security FIXTURES_SETUP security_material)
  gtest_discover_tests(security_tests DISCOVERY_TIMEOUT 30
    PROPERTIES LABELS security RUN_SERIAL TRUE FIXTURES_REQUIRED security_material)
endif()
# docker/compose.yaml is docker/make_compose.sh's output for the paper scenario's two followers.
add_test(NAME Deploy.ComposeFileIsGeneratorOutput
  COMMAND bash -c "bash '${PROJECT_SOURCE_DIR}/docker/make_compose.sh' 2 | diff -u '${PROJECT_SOURCE_DIR}/docker/compose.yaml' -")
set_tests_properties(Deploy.ComposeFileIsGeneratorOutput PROPERTIES LABELS unit)
# formation delay-sweep writes its table and plot; at 50 ms on eta the
# delay-aware filter keeps the formation closer than fusing on arrival.
add_test(NAME Cli.DelaySweepWritesItsTableAndTheDelayAwareFilterWinsAt50ms
  COMMAND bash -c "set -e; out='${CMAKE_BINARY_DIR}/test-out/delay_sweep'; rm -rf \"$out\"
    '${CMAKE_BINARY_DIR}/bin/formation' delay-sweep '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' \
      --links eta --delays 50ms --trials 5 --out \"$out\"
    test -s \"$out/delay.png\"
    /usr/bin/python3 -c \"import json, sys; rows = {r['estimator']: r['rho_error_mean_abs'] for r in json.load(open(sys.argv[1]))}; print(rows); sys.exit(0 if rows['delay-aware'] < 0.5 * rows['naive'] else 1)\" \"$out/delay.json\"")
set_tests_properties(Cli.DelaySweepWritesItsTableAndTheDelayAwareFilterWinsAt50ms PROPERTIES LABELS unit)
# The first ten minutes (what a new user trips on), each behaviour its own test:
# `formation` alone shows its commands; --version names the commit and Fast DDS.
add_test(NAME Cli.WithoutACommandItPrintsItsHelp
  COMMAND bash -c "set -e; out=$('${CMAKE_BINARY_DIR}/bin/formation'); grep -q 'Subcommands:' <<<\"$out\"; grep -q 'sim' <<<\"$out\"")
add_test(NAME Cli.VersionNamesTheCommitAndFastDds
  COMMAND bash -c "'${CMAKE_BINARY_DIR}/bin/formation' --version | grep -Eq '^formation [0-9]+\\.[0-9]+\\.[0-9]+ \\(git [0-9a-f]{12}.*\\), Fast DDS 2\\.'")
# The flag that turns the measurement noise off says so; the old one is gone.
add_test(NAME Cli.NoNoiseTurnsTheNoiseOff
  COMMAND bash -c "set -e; help=$('${CMAKE_BINARY_DIR}/bin/formation' sim --help); grep -q -- '--no-noise  *Turn the cameras' <<<\"$help\"
    ! grep -q -- '--noise' <<<\"$help\"
    out='${CMAKE_BINARY_DIR}/test-out/no_noise'
    '${CMAKE_BINARY_DIR}/bin/formation' sim '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --no-noise --out \"$out/off\" >/dev/null
    '${CMAKE_BINARY_DIR}/bin/formation' sim '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --out \"$out/on\" >/dev/null
    /usr/bin/python3 -c \"import json, sys; e = [json.load(open(f))['phases']['curved']['rho_estimate_error_mean_abs'] for f in sys.argv[1:]]; print(e); sys.exit(0 if e[0] < 0.75 * e[1] else 1)\" \"$out/off/summary.json\" \"$out/on/summary.json\"")
# A unitless duration is refused with the field and the units, before anything runs.
add_test(NAME Cli.AUnitlessInjectedDelayIsRefused
  COMMAND bash -c "out=$('${CMAKE_BINARY_DIR}/bin/formation' sim '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --inject eta:delay=80 --out '${CMAKE_BINARY_DIR}/test-out/unitless' 2>&1); rc=$?; echo \"$out\"; [ $rc -ne 0 ] && grep -q 'delay=80 has no unit: give s, ms or us' <<<\"$out\"")
# vision-eval prints the figures it measured, not only where it wrote them.
add_test(NAME Cli.VisionEvalPrintsItsFigures
  COMMAND bash -c "set -e; out=$('${CMAKE_BINARY_DIR}/bin/formation' vision-eval --frames 40 --out '${CMAKE_BINARY_DIR}/test-out/veval'); echo \"$out\"
    for w in 'angle error (RMS)' 'detection rate' 'false detections' 'frame rate  *detector [0-9]* fps, plain OpenCV [0-9]* fps: [0-9.]*x'; do grep -q \"$w\" <<<\"$out\"; done")
# The leader's host as one group is robot 0 alone, and not for lockstep: each refusal names what is wrong.
add_test(NAME Cli.TheLeadersGroupIsRobotZeroAlone
  COMMAND bash -c "out=$('${CMAKE_BINARY_DIR}/bin/formation_group' --robots 0-2 --scenario '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' 2>&1); rc=$?; echo \"$out\"; [ $rc -ne 0 ] && grep -q 'or 0 alone for the leader.s host (got 0-2)' <<<\"$out\"")
add_test(NAME Cli.LockstepRefusesTheLeadersGroup
  COMMAND bash -c "out=$('${CMAKE_BINARY_DIR}/bin/formation' run '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --group-leader --lockstep --out '${CMAKE_BINARY_DIR}/test-out/gl_lockstep' 2>&1); rc=$?; echo \"$out\"; [ $rc -ne 0 ] && grep -q 'does not drive grouped processes (--group, --group-leader)' <<<\"$out\"")
add_test(NAME Cli.AGroupOfSeveralHostsIsRefusedWithHost
  COMMAND bash -c "out=$(timeout 20 '${CMAKE_BINARY_DIR}/bin/formation' run '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --host 1 --group 2 --out '${CMAKE_BINARY_DIR}/test-out/group_host' 2>&1); rc=$?; echo \"$out\"; [ $rc -eq 1 ] && grep -q -- '--group 2 puts several robots, each its own host, in one process' <<<\"$out\"")
add_test(NAME Cli.KillingANodeOfAGroupNamesItsProcess
  COMMAND bash -c "out=$(timeout 20 '${CMAKE_BINARY_DIR}/bin/formation' run '${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt' --group-leader --kill estimator@5 --out '${CMAKE_BINARY_DIR}/test-out/group_kill' 2>&1); rc=$?; echo \"$out\"; [ $rc -eq 1 ] && grep -q -- '--kill: estimator runs inside group0 (grouped); kill group0 or run it ungrouped' <<<\"$out\"")
set_tests_properties(Cli.TheLeadersGroupIsRobotZeroAlone Cli.LockstepRefusesTheLeadersGroup
  Cli.AGroupOfSeveralHostsIsRefusedWithHost Cli.KillingANodeOfAGroupNamesItsProcess PROPERTIES LABELS unit)
set_tests_properties(Cli.WithoutACommandItPrintsItsHelp Cli.VersionNamesTheCommitAndFastDds Cli.NoNoiseTurnsTheNoiseOff
  Cli.AUnitlessInjectedDelayIsRefused Cli.VisionEvalPrintsItsFigures PROPERTIES LABELS unit)
