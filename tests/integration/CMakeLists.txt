# Multi-process tests (labels integration and fault), each with its own DDS domain id.
function(formation_distributed_test label name domain scenario time_scale)
  add_test(NAME ${label}.${name}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/distributed_run.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${domain}
            ${CMAKE_BINARY_DIR}/test-out/${label}_${name} ${scenario} ${time_scale} ${ARGN})
  set_tests_properties(${label}.${name} PROPERTIES LABELS ${label} TIMEOUT 180 RUN_SERIAL TRUE)
  if(label STREQUAL netns)
    set_tests_properties(${label}.${name} PROPERTIES ENVIRONMENT TESTBED=netns)
  elseif(label STREQUAL container)
    # Makes the base image (cached) and builds the image first: minutes on a fresh machine.
    set_tests_properties(${label}.${name} PROPERTIES ENVIRONMENT TESTBED=container TIMEOUT 2400)
  elseif(label STREQUAL security)
    set_tests_properties(${label}.${name} PROPERTIES ENVIRONMENT SECURITY=1)
  endif()
endfunction()

# A test run by a script of this folder: SCRIPT BIN_DIR SOURCE_DIR DOMAIN OUT_DIR.
function(formation_script_test label name script domain timeout)
  add_test(NAME ${label}.${name}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${domain}
            ${CMAKE_BINARY_DIR}/test-out/${name} ${ARGN})
  set_tests_properties(${label}.${name} PROPERTIES LABELS ${label} TIMEOUT ${timeout} RUN_SERIAL TRUE)
endfunction()

# The paper reproduced claim by claim (formation reproduce, formation sim; no DDS).
formation_script_test(integration reproduce reproduce_run.sh 0 300)
# The paper's own process model (formation reproduce --paper-state-noise; no DDS).
formation_script_test(integration reproduce_paper_model reproduce_paper_model_run.sh 0 300)
formation_script_test(integration reproduce_lockstep reproduce_lockstep_run.sh 68 600)
# The same report from real-time runs (one trial: 40 s + 70 s on the wall clock).
formation_script_test(integration reproduce_realtime reproduce_realtime_run.sh 88 600)
# Section V-B through rendered frames and the detector (lockstep, one trial).
formation_script_test(integration reproduce_render reproduce_render_run.sh 89 600)
# Active sensing's acceptance figures against the paper's leader (formation sim, seeds 1-3; no DDS).
formation_script_test(integration active_sensing_acceptance active_sensing_acceptance_run.sh 0 120)
# formation record info / export on a run's record, a truncated one and a file that is none.
formation_script_test(integration record_tools record_tools_run.sh 69 300)
# formation topic echo / hz beside a real-time run, by its run id.
formation_script_test(integration topic_tools topic_tools_run.sh 70 300)
# SIGTERM to the launcher alone: the run's processes stopped, exit 130, the part run summarised.
formation_script_test(integration interrupted interrupt_run.sh 58 120 launcher)
# formation reproduce --runtime lockstep told to stop: its trial's run too (heavy, as reproduce_lockstep).
formation_script_test(integration reproduce_interrupted interrupt_run.sh 26 120 reproduce)
set_tests_properties(integration.reproduce_interrupted PROPERTIES LABELS "integration;heavy")
# The leader's launcher of a run over DDS (--host 0) stopped before the start: the other hosts' stop too.
formation_script_test(integration hosts_interrupted interrupt_run.sh 27 120 hosts)
set_tests_properties(integration.hosts_interrupted PROPERTIES LABELS "integration;heavy")
# The live view (label view, run from .ci/run: its clients come from the npm
# registry): the page in headless Chromium and Foxglove's client during a real
# run, hostile clients; formation play of a record into the view.
add_test(NAME view.npm_clients COMMAND ${PROJECT_SOURCE_DIR}/tests/view/setup.sh ${CMAKE_BINARY_DIR}/test-out/view-npm)
set_tests_properties(view.npm_clients PROPERTIES LABELS view FIXTURES_SETUP view_npm TIMEOUT 600)
formation_script_test(view live view_live_run.sh 71 300 ${CMAKE_BINARY_DIR}/test-out/view-npm)
set_tests_properties(view.live PROPERTIES FIXTURES_REQUIRED view_npm)
formation_script_test(view play view_play_run.sh 72 300)
# The live view of a decentralized run: both followers' estimates from their own hosts, each host's health.
formation_script_test(view decentralized view_decentralized_run.sh 84 300)
# The live view of a leader flying active sensing: the excitation and planned path as the record has them.
formation_script_test(view active_sensing view_active_sensing_run.sh 86 300 ${CMAKE_BINARY_DIR}/test-out/view-npm)
set_tests_properties(view.active_sensing PROPERTIES FIXTURES_REQUIRED view_npm)
# formation export --mcap read back by Foxglove's MCAP reader (@mcap/core).
formation_script_test(view mcap mcap_export_run.sh 73 300 ${CMAKE_BINARY_DIR}/test-out/view-npm)
set_tests_properties(view.mcap PROPERTIES FIXTURES_REQUIRED view_npm)
# Whole runs beside the README's command time (about 12 min): label heavy, from .ci/run.
set_tests_properties(integration.reproduce_lockstep integration.reproduce_realtime integration.reproduce_render
                     integration.topic_tools
                     PROPERTIES LABELS "integration;heavy")
# The paper's scenario (q = 2) converges like the in-process simulator (label
# heavy: integration.paper_realtime below checks the same with --realtime).
formation_distributed_test(integration paper_distributed 31 paper_simulation.pbtxt 1 --lossless)
set_tests_properties(integration.paper_distributed PROPERTIES LABELS "integration;heavy")
# Decentralized (issue 24): each follower's loop on its own host, in real time;
# the paper's contrast, and the curved-tract range error within 1.5x of the
# centralized simulator's (15 trials).
formation_distributed_test(integration paper_decentralized 78 paper_simulation.pbtxt 1 --lossless --error-ratio 1.5
                           --range-contrast --processes estimator,estimator1,estimator2
                           -- --architecture decentralized)
set_tests_properties(integration.paper_decentralized PROPERTIES LABELS "integration;heavy")
# Centralized with active sensing (issue 25), in real time: the leader's estimator
# plans its excitation from its own filters.
formation_distributed_test(integration active_sensing_distributed 53 paper_active_sensing.pbtxt 1 --lossless
                           --error-ratio 1.5 --active-sensing)
set_tests_properties(integration.active_sensing_distributed PROPERTIES LABELS "integration;heavy")
# Decentralized with active sensing (issue 25), in real time: the leader's host plans its
# excitation from the estimates the followers' hosts publish.
formation_distributed_test(integration active_sensing_decentralized 87 paper_active_sensing.pbtxt 1 --lossless
                           --error-ratio 1.5 --active-sensing --processes estimator,estimator1,estimator2
                           -- --architecture decentralized)
set_tests_properties(integration.active_sensing_decentralized PROPERTIES LABELS "integration;heavy")
# The same with each follower's host one process (--group 1: its camera, executor
# and estimator on one participant, formation_group --estimators).
formation_distributed_test(integration paper_decentralized_grouped 85 paper_simulation.pbtxt 1 --lossless
                           --error-ratio 1.5 --range-contrast --processes estimator,group1-1,group2-2
                           -- --architecture decentralized --group 1)
set_tests_properties(integration.paper_decentralized_grouped PROPERTIES LABELS "integration;heavy")
# Every host one process (--group 1 --group-leader), decentralized: the leader's
# camera, executor and plan in group0, each follower's loop in its own group.
formation_distributed_test(integration paper_decentralized_one_process_per_host 54 paper_simulation.pbtxt 1
                           --lossless --error-ratio 1.5 --range-contrast --processes group0,group1-1,group2-2
                           -- --architecture decentralized --group 1 --group-leader)
set_tests_properties(integration.paper_decentralized_one_process_per_host PROPERTIES LABELS "integration;heavy")
# Eight followers in a wedge (20 processes, at half speed so that a loaded 2-core
# machine keeps up) end in the simulator's formation. Label heavy (47 s): in the
# README's suite fault.lossless_q8 runs the same processes at full speed
# (lossless) and integration.wedge8_grouped checks the same formation.
formation_distributed_test(integration wedge8_distributed 32 wedge8.pbtxt 0.5 --error-ratio 0 --final-window 2 --final-tol 0.01 --lossless)
set_tests_properties(integration.wedge8_distributed PROPERTIES LABELS "integration;heavy")
# Grouped mode: the eight followers' cameras and executors in two processes of
# four robots, each process stepping its robots from one thread (formation_group),
# and the leader's host in one (--group-leader: its camera, executor and the
# estimator/controller): the same formation as the simulator, every sample recorded.
formation_distributed_test(integration wedge8_grouped 45 wedge8.pbtxt 1 --error-ratio 0 --final-window 2
                           --final-tol 0.01 --lossless --processes group0,group1-4,group5-8
                           -- --group 4 --group-leader)
# The control path SCHED_FIFO from the run's start (--realtime), the recorder not:
# the paper's formation, every sample recorded.
formation_distributed_test(integration paper_realtime 46 paper_simulation.pbtxt 2 --lossless --expect-realtime
                           -- --realtime 10)
# The recorder best-effort (--record best-effort: it never holds the control
# loop's writers back): the paper's formation, and what it recorded is nearly
# all (no load to lose samples to here).
formation_distributed_test(integration paper_record_best_effort 47 paper_simulation.pbtxt 2 --record-at-least 0.99
                           -- --record best-effort)
# A priority outside SCHED_FIFO's range is refused before anything starts, by name.
add_test(NAME integration.realtime_priority_checked
  COMMAND ${CMAKE_BINARY_DIR}/bin/formation run ${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt
          --realtime 500 --out ${CMAKE_BINARY_DIR}/test-out/realtime_priority_checked)
set_tests_properties(integration.realtime_priority_checked PROPERTIES LABELS integration
  PASS_REGULAR_EXPRESSION "--realtime must be a SCHED_FIFO priority in \\[1, 99\\] \\(got 500\\)")
# formation run's options are checked with the scenario before anything
# starts, the error naming the option.
add_test(NAME integration.run_host_beyond_the_scenario_refused
  COMMAND ${CMAKE_BINARY_DIR}/bin/formation run ${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt
          --host 3 --start-dir ${CMAKE_BINARY_DIR}/test-out/run_host_refused/start
          --out ${CMAKE_BINARY_DIR}/test-out/run_host_refused)
set_tests_properties(integration.run_host_beyond_the_scenario_refused PROPERTIES LABELS integration
  PASS_REGULAR_EXPRESSION "--host 3: the scenario has robots 0..2")
add_test(NAME integration.run_kill_of_an_unknown_process_refused
  COMMAND ${CMAKE_BINARY_DIR}/bin/formation run ${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt
          --kill vision7@1 --out ${CMAKE_BINARY_DIR}/test-out/run_kill_refused)
set_tests_properties(integration.run_kill_of_an_unknown_process_refused PROPERTIES LABELS integration
  PASS_REGULAR_EXPRESSION "--kill: no process vision7 in this run")
add_test(NAME integration.run_executor_fault_in_real_time_refused
  COMMAND ${CMAKE_BINARY_DIR}/bin/formation run ${PROJECT_SOURCE_DIR}/deploy/scenarios/paper_simulation.pbtxt
          --inject executor:follower=2:drop=1:from=6.5s:until=7.5s --out ${CMAKE_BINARY_DIR}/test-out/run_executor_fault_refused)
set_tests_properties(integration.run_executor_fault_in_real_time_refused PROPERTIES LABELS integration
  PASS_REGULAR_EXPRESSION "an executor fault is for --lockstep; in real time use --kill executor2@T\\+D")
# A participant publishing NaN, +-inf, 1e300, angles beyond pi, wrong robot ids
# and stale or far-off stamps on every topic: no process fails, every kind of
# process refuses and counts them, the formation converges as without it.
formation_distributed_test(integration bad_input 33 paper_simulation.pbtxt 2 --expect-rejections
                           -- --extra "formation_badactor --rate 100")
# Discovery through a Fast DDS Discovery Server (no multicast discovery): four followers converge.
formation_distributed_test(integration discovery_server 42 wedge4.pbtxt 1 --error-ratio 0 --final-window 2
                           --final-tol 0.01 --lossless -- --discovery-server 127.0.0.1:11842)
# Half the commands lost (seeded): an executor runs a step on its last command,
# or its watchdog stops the robot. The estimator's filters take what the
# executors report their robots moved with (--inputs applied): four followers
# end in the simulator's formation (measured 3.8 mm worst; with --inputs
# commanded, the paper's, the filters predict moves not made: 40 mm).
formation_distributed_test(integration cmd_loss_applied_inputs 48 wedge4.pbtxt 1 --error-ratio 0 --final-window 2
                           --final-tol 0.01 -- --inject cmd:drop=0.5)
# Lossless recording at full rate with q = 8 (19 processes on 2 cores, some
# cycles late): every sample each process published is in the record.
formation_distributed_test(fault lossless_q8 37 wedge8.pbtxt 1 --error-ratio 0 --lossless)
# 100 ms on every eta link: fuse-on-arrival against delay-aware estimation.
formation_script_test(integration inject_eta_delay inject_run.sh 34 180)
# Two 40 s real-time runs: with the heavy suites (.ci/run), out of the README command.
set_tests_properties(integration.inject_eta_delay PROPERTIES LABELS "integration;heavy")
# One implementation, two runtimes: formation run --lockstep writes the states.csv
# of formation sim --trials 1 with the same seed and faults (paper, wedge8, eta
# delay, command delay and loss, the delay-aware estimator).
formation_script_test(integration lockstep_equals_sim lockstep_run.sh 60 600)
# Lockstep fault tests: a camera blacked out for a second; the estimator's logged
# lost / back / settled events equal the simulator's, step for step.
formation_script_test(fault lockstep_faults lockstep_fault_run.sh 62 300)
# 50 ms on every command link: real time within 1.5x of formation sim.
formation_script_test(integration cmd_delay_realtime_vs_sim cmd_delay_run.sh 61 180)
# A video source that runs out (six frames) fails the run with the camera's
# error naming it (exit code 1, not an abort).
formation_script_test(integration video_source_ends video_end_run.sh 52 120)
# Faults (label fault): SIGKILL and restart of a follower's processes, of its
# executor alone, and of the estimator.
set(fault_domain_follower 35)
set(fault_domain_estimator 36)
set(fault_domain_executor 38)
foreach(kind follower executor estimator)
  set(domain ${fault_domain_${kind}})
  add_test(NAME fault.kill_${kind}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fault_run.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${domain}
            ${CMAKE_BINARY_DIR}/test-out/fault_${kind} ${kind})
  set_tests_properties(fault.kill_${kind} PROPERTIES LABELS fault TIMEOUT 180 RUN_SERIAL TRUE)
endforeach()
# Decentralized faults (label fault): the leader's input silent (its host's
# estimator killed and restarted), the leader's camera killed and restarted,
# the leader's host killed and restarted, a follower's host killed and restarted.
set(decentralized_fault_domain_leader_input 79)
set(decentralized_fault_domain_leader_camera 12)
set(decentralized_fault_domain_follower_host 80)
set(decentralized_fault_domain_leader_host 83)
foreach(kind leader_input leader_camera leader_host follower_host)
  add_test(NAME fault.decentralized_${kind}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/decentralized_fault_run.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR}
            ${decentralized_fault_domain_${kind}} ${CMAKE_BINARY_DIR}/test-out/decentralized_fault_${kind} ${kind})
  # heavy too: in .ci/run, out of the README command (its 12 minutes)
  set_tests_properties(fault.decentralized_${kind} PROPERTIES LABELS "fault;heavy" TIMEOUT 180 RUN_SERIAL TRUE)
endforeach()
# Across network namespaces, one per robot (label netns, needs root;
# deploy/testbed/netns_run.sh): the paper scenario and four followers converge.
formation_distributed_test(netns paper 40 paper_simulation.pbtxt 1 --lossless)
# ... each namespace running its own launcher (formation run --host j), as
# separate machines: they find each other over DDS, no directory shared.
set_tests_properties(netns.paper PROPERTIES ENVIRONMENT "TESTBED=netns;TESTBED_LAUNCHERS=per-host")
# Nothing lost under load (label load, root; run from .ci/run): three real-time
# runs beside tests/bench/steal.py and two busy loops, one with the recorder
# stopped for 5 s; every record holds every sample published.
formation_script_test(load recorder_under_load load_run.sh 75 600)
# ... and secured (DDS Security, each launcher its own identity launcher<j>).
formation_distributed_test(netns paper_secured_hosts 77 paper_simulation.pbtxt 1 --lossless)
set_tests_properties(netns.paper_secured_hosts PROPERTIES
  ENVIRONMENT "TESTBED=netns;TESTBED_LAUNCHERS=per-host;SECURITY=1")
# Hosts whose clocks disagree (+40 ms, -25 ms drifting 50 ppm): measured,
# corrected, reported; 200 ms refused before the start.
formation_script_test(netns clock_hosts clock_hosts_run.sh 74 400)
# A robot on two networks: --interface and deploy/firewall/formation.nft each
# keep a host of the other network from reaching the run (issue 49).
formation_script_test(netns firewall firewall_run.sh 92 180)
# SIGTERM to the testbed: its launcher's processes and its namespaces go, the part run summarised.
formation_script_test(netns testbed_interrupted interrupt_run.sh 59 120 testbed)
# ... and every host one process, decentralized (--group 1 --group-leader with
# --host j on each launcher): the paper's contrast, every sample recorded.
formation_distributed_test(netns paper_one_process_per_host 57 paper_simulation.pbtxt 1 --lossless --error-ratio 1.5
                           --range-contrast --processes group0,group1-1,group2-2
                           -- --architecture decentralized --group 1 --group-leader)
set_tests_properties(netns.paper_one_process_per_host PROPERTIES
  ENVIRONMENT "TESTBED=netns;TESTBED_LAUNCHERS=per-host")
formation_distributed_test(netns wedge4 41 wedge4.pbtxt 1 --error-ratio 0 --final-window 2 --final-tol 0.01 --lossless)
# One container per robot (label container, needs root and podman; docker/):
# the image built from these sources, the robots on a podman network, UDPv4.
formation_distributed_test(container paper 44 paper_simulation.pbtxt 1 --lossless)
# DDS Security, the whole system (label security): authenticated,
# access-controlled, encrypted, over UDPv4, the paper scenario converges (at
# twice real time: the checks are not about real time). The
# launcher starts secured processes 0.3 s apart and restarts one whose
# handshake stalled (formation run --stagger; a Fast DDS 2.9 race).
formation_distributed_test(security paper_run 43 paper_simulation.pbtxt 2 --lossless -- --udp-only)
# The same decentralized: each follower's estimator authenticates as estimator<j> from its host's bundle.
formation_distributed_test(security paper_decentralized 81 paper_simulation.pbtxt 1 --lossless --error-ratio 1.5
                           --processes estimator1,estimator2 -- --udp-only --architecture decentralized)
set_tests_properties(security.paper_decentralized PROPERTIES LABELS "security;heavy")
# Soak (label soak, about 11 minutes; not in the README's test command):
# ctest --test-dir build -L soak --output-on-failure
add_test(NAME soak.q4_10min
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/soak_run.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} 39
          ${CMAKE_BINARY_DIR}/test-out/soak_q4)
set_tests_properties(soak.q4_10min PROPERTIES LABELS soak TIMEOUT 900 RUN_SERIAL TRUE)

# Run isolation: two runs of the paper scenario on one domain, 0.5 s apart, each
# in its own partition: both ok, each with its own steps and the lone run's error.
# At half speed (three 80 s runs): two runs at once at full speed on 2 cores
# missed 1.5-2.1 % of the estimator's frame deadlines (6 ms), degraded by the
# verdict's rule. Label heavy: run from .ci/run, not the README's command.
formation_script_test(integration two_runs_one_domain two_runs_run.sh 63 600)
set_tests_properties(integration.two_runs_one_domain PROPERTIES LABELS "integration;heavy")
# An unsecured rogue that knows the run id commands robot 1: every rogue command
# refused and counted, the robot stopped within 3 Tc, the run degraded (exit 3).
formation_script_test(security rogue_command_unsecured rogue_command_run.sh 64 200)
# A degraded run says so: verdict degraded with its reasons, exit code 3.
formation_script_test(integration verdict_degraded verdict_run.sh 65 200)
# Secured, least privilege per process: a follower identity cannot report
# another process's counters, a camera identity cannot create a command writer.
# Label heavy too (a secured start takes 10 processes 0.3 s apart): from .ci/run.
formation_script_test(security forged_health_and_camera_command security_forge_run.sh 66 300)
set_tests_properties(security.forged_health_and_camera_command PROPERTIES LABELS "security;heavy")
# A hostile network (label hostile, from .ci/run): spoofed and malformed RTPS
# from a bounded sender on loopback during a real-time paper run, unsecured and
# secured (docs/security.md).
formation_script_test(hostile network hostile_run.sh 90 400)
