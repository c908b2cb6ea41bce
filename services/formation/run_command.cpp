// formation run SCENARIO --out DIR [--time-scale X]: the paper's system as
// separate processes (recorder, estimator/controller, one vision service and one
// executor per robot), then the same outputs as `formation sim`, built from the
// run record.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sched.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "commands.h"
#include "formation/netem/netem.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"
#ifdef FORMATION_HAS_TRANSPORT
#include "formation/transport/transport.h"
#endif
#include "launch_sync.h"
#include "launcher.h"
#include "live_health.h"
#include "record_analysis.h"

namespace formation::cli {

namespace {

/// How long [s, wall] the launcher's teardown may take once its outputs are written.
constexpr double kTeardownSeconds = 3.0;

/// `formation run`'s options, as the command line gives them (defaults here).
struct RunArgs {
  std::string scenario, out = "out/run", vision = "geometric", profiles, actuation = "ideal";
  double time_scale = 1.0, startup = 0.0, stagger = -1.0;
  int domain = 0;
  bool udp_only = false;
  std::vector<std::string> interfaces;  ///< --interface: every process's DDS, and the launcher's own
  std::vector<std::string> extra, inject, kill;
  bool delay_aware = false;
  bool applied_inputs = true;
  std::string launch_prefix;
  std::string discovery_server;
  std::string security;
  std::uint64_t seed = 1;  ///< the cameras' noise and (unless --inject-seed) the link faults' draws
  std::optional<std::uint64_t> inject_seed;
  std::uint32_t trial = 0;  ///< the Monte Carlo trial of every noise key (formation sim's trial index)
  bool lockstep = false;
  std::uint32_t socket_buffer = 4u << 20;
  double announce_period = 0.0;  ///< every process's discovery announcement period [s]; 0: auto
  int host = -1;  ///< -1: every host's processes; j: only robot j's (one launcher per host)
  int group = 0;  ///< > 0: followers' cameras and executors in processes of this many robots
  bool group_leader = false;  ///< the leader's camera, executor and estimator/controller in one process (group0)
  int realtime = 0;  ///< > 0: the control path's processes run SCHED_FIFO at this priority
  std::string record = "reliable";  ///< the recorder's control-stream readers: reliable | best-effort
  std::string architecture;  ///< --architecture (every process is given it); empty: the scenario's
  std::string start_dir;
  std::string run_id;  ///< 8 hex digits; empty: a fresh one (the leader's host), or the leader's (other hosts)
  /// --view [PORT]: the live view (formation_view) on the leader's host, on this port ("" : not asked for;
  /// "default": 8765). It is no part of the run: nothing waits for it, and it stops with the run.
  std::string view;
  std::optional<int> view_port() const;
  /// --host-clock N:OFFSET_S[:DRIFT_PPM]: robot N's host's processes run as if
  /// its clock were that far off the true one (an unsynchronised host, for tests).
  std::vector<std::string> host_clock;
  /// --clock-tolerance S: how closely [s] a host's clock offset must be
  /// measured (the exchanges' spread) for the run to start (--host without
  /// --start-dir); 0: a quarter of Tc.
  double clock_tolerance = 0.0;
  /// --clock-max-offset S: the largest offset [s] of a host's clock from the
  /// leader's that the run corrects; further off, it refuses to start.
  double clock_max_offset = 0.1;
  /// The true time [ns] an injected drift counts from, one for every process
  /// of a host (the launcher's start; not an option).
  std::int64_t clock_since_ns = 0;

  /// What makes no run of the scenario sc (one line naming the option), or nullopt.
  std::optional<std::string> validate(const scenario::Scenario& sc) const;
};

/// One --host-clock: robot N's host clock error.
struct HostClock {
  std::uint32_t robot = 0;
  double offset = 0.0;  ///< [s]
  double drift_ppm = 0.0;
};

/// "N:OFFSET_S[:DRIFT_PPM]", e.g. "2:0.040:50"; throws std::invalid_argument naming the spec.
HostClock parse_host_clock(const std::string& spec) {
  const std::string what = "--host-clock " + spec + ": ";
  std::vector<std::string> parts;
  std::stringstream in(spec);
  for (std::string p; std::getline(in, p, ':');) parts.push_back(p);
  if (parts.size() < 2 || parts.size() > 3)
    throw std::invalid_argument(what + "give ROBOT:OFFSET_S[:DRIFT_PPM], e.g. 2:0.040:50");
  HostClock h;
  try {
    std::size_t used = 0;
    const long robot = std::stol(parts[0], &used);
    if (used != parts[0].size() || robot < 0) throw std::invalid_argument("robot");
    h.robot = static_cast<std::uint32_t>(robot);
    h.offset = std::stod(parts[1], &used);
    if (used != parts[1].size()) throw std::invalid_argument("offset");
    if (parts.size() == 3) {
      h.drift_ppm = std::stod(parts[2], &used);
      if (used != parts[2].size()) throw std::invalid_argument("drift");
    }
  } catch (const std::exception&) {
    throw std::invalid_argument(what + "ROBOT must be a robot index, OFFSET_S seconds and DRIFT_PPM ppm (e.g. 2:0.040:50)");
  }
  if (!(std::abs(h.offset) <= 10.0)) throw std::invalid_argument(what + "the offset must be within [-10, 10] s");
  if (!(std::abs(h.drift_ppm) <= 1000.0)) throw std::invalid_argument(what + "the drift must be within [-1000, 1000] ppm");
  return h;
}

/// Why 127.0.0.1:port cannot be listened on (e.g. "in use"), or nullopt if it can.
std::optional<std::string> port_taken(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return std::string("no socket: ") + std::strerror(errno);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // as the view binds
  std::optional<std::string> why;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0)
    why = std::string("127.0.0.1:") + std::to_string(port) + " cannot be listened on (" + std::strerror(errno) + ")";
  ::close(fd);
  return why;
}

std::optional<int> RunArgs::view_port() const {
  if (view == "default") return 8765;
  try {
    std::size_t used = 0;
    const int port = std::stoi(view, &used);
    if (used == view.size() && port >= 1 && port <= 65535) return port;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

std::optional<std::string> RunArgs::validate(const scenario::Scenario& sc) const {
  if (!(time_scale > 0.0) || time_scale > 1000.0)
    return "--time-scale must be in (0, 1000] (got " + std::to_string(time_scale) + ")";
  if (vision != "geometric" && vision != "render")
    return "--vision must be geometric or render (got " + vision + ")";
  if (lockstep) {
    if (actuation != "ideal") return "--lockstep needs --actuation ideal (on-arrival has no step to wait for)";
    if (!kill.empty()) return "--lockstep runs have no wall-clock time to --kill at; run the fault plan in real time";
    if (group > 0 || group_leader)
      return "--lockstep does not drive grouped processes (--group, --group-leader); run the robots' processes "
             "separately";
    if (host >= 0) return "--lockstep runs every process from one launcher (no --host)";
  }
  if (announce_period != 0.0)
    if (auto e = runtime::check_announce_period(announce_period)) return *e;
  for (const auto& spec : inject) {
    try {
      const netem::LinkFault f = netem::parse_link_fault(spec);
      if (f.link == "executor" && !lockstep)
        return "--inject " + spec + ": an executor fault is for --lockstep; in real time use --kill executor" +
               std::to_string(f.robot.value_or(1)) + "@T+D";
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
  }
#ifdef FORMATION_HAS_TRANSPORT
  if (!discovery_server.empty())
    if (auto e = transport::check_discovery_server(discovery_server)) return *e;
  if (!profiles.empty())
    if (auto e = transport::check_profiles_file(profiles)) return "--profiles: " + *e;
  if (realtime != 0)
    if (auto e = runtime::realtime_refused(realtime)) return *e;
  if (!security.empty())
    if (auto e = transport::check_security_dir(security, static_cast<std::uint32_t>(sc.follower_count()), host))
      return *e;
#endif
  const std::size_t q = sc.follower_count();
  if (host > static_cast<int>(q))
    return "--host " + std::to_string(host) + ": the scenario has robots 0.." + std::to_string(q);
  if (group > 1 && host >= 0)
    return "--group " + std::to_string(group) +
           " puts several robots, each its own host, in one process; --host runs one robot's (--group 1: its "
           "processes as one)";
  if (group > 0 && !security.empty())
    return std::string("--group: DDS Security identities are per process; run secured robots ungrouped");
  if (group_leader && !security.empty())
    return std::string("--group-leader: DDS Security identities are per process; run a secured leader ungrouped");
  if (!run_id.empty() && !runtime::parse_run_id(run_id))
    return "--run-id must be 8 hex digits, not all zero (got \"" + run_id + "\")";
  if (!(clock_tolerance >= 0.0) || clock_tolerance > 1.0)
    return "--clock-tolerance must be in [0, 1] s (0: a quarter of the control period; got " +
           std::to_string(clock_tolerance) + ")";
  if (!(clock_max_offset > 0.0) || clock_max_offset > 10.0)
    return "--clock-max-offset must be in (0, 10] s (got " + std::to_string(clock_max_offset) + ")";
  for (const auto& spec : host_clock) {
    try {
      if (parse_host_clock(spec).robot > q)
        return "--host-clock " + spec + ": the scenario has robots 0.." + std::to_string(q);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
  }
  if (!view.empty() && !view_port())
    return "--view takes a port number in [1, 65535] (got \"" + view +
           "\"); give the scenario first (formation run SCENARIO --view) or the port (--view 8765)";
  return std::nullopt;
}

/// The run's processes, every host's, in start order, and their start handshake.
struct RunPlan {
  std::vector<Process> ps;
  std::string start_dir;  ///< of the start handshake (runtime::await_discovery)
  double startup = 0.0;   ///< most wall seconds for discovery before the run starts anyway
};

/// Lays out the run: the Discovery Server (if asked for), the estimator, each
/// robot's camera and executor (or a group's process), the extras, and the
/// recorder last (it keeps the others' command lines in the record). Fills in
/// a.announce_period when it is left to the run; throws std::invalid_argument
/// naming a bad --extra. Touches no file.
RunPlan plan_run(RunArgs& a, const scenario::Scenario& sc) {
  const std::size_t q = sc.follower_count();
  RunPlan plan;
  const std::string bin = executable_dir();
  // Secured, room for restart rounds (start_run): a stalled handshake was seen to stall again once.
  plan.startup = a.startup > 0 ? a.startup : (10.0 + 0.5 * q) * (a.security.empty() ? 1.0 : 2.0);
  // Start handshake: each process announces it has matched its peers; the
  // epoch is set once all have (or at the startup limit), so a loaded machine
  // that starts its processes slowly still starts the run with everyone.
  plan.start_dir = a.start_dir.empty() ? a.out + "/start" : a.start_dir;
  std::vector<std::string> common = {"--scenario", a.scenario, "--domain", std::to_string(a.domain), "--run", a.run_id,
                                     "--start-dir", plan.start_dir, "--time-scale",
                                     std::to_string(a.time_scale), "--recorder"};
  if (a.udp_only) common.push_back("--udp-only");
  if (!a.interfaces.empty()) {
    std::string list;
    for (const auto& i : a.interfaces) list += (list.empty() ? "" : ",") + i;
    common.insert(common.end(), {"--interface", list});
  }
  if (a.lockstep) common.push_back("--lockstep");
  common.insert(common.end(), {"--trial", std::to_string(a.trial)});
  common.insert(common.end(), {"--socket-buffer", std::to_string(a.socket_buffer)});
  if (a.announce_period == 0.0) {
    // Every process of the run, whichever host: the estimator, the recorder,
    // the extras, and each robot's camera and executor (or a group's one).
    const std::size_t g = static_cast<std::size_t>(std::max(0, a.group));
    const std::size_t followers = g > 0 ? (q + g - 1) / g : 2 * q;
    const std::size_t leader = a.group_leader ? 1 : 3;  // its camera, executor and estimator
    a.announce_period = runtime::auto_announce_period(1 + leader + a.extra.size() + followers);
  }
  common.insert(common.end(), {"--announce-period", std::to_string(a.announce_period)});
  if (!a.profiles.empty()) common.insert(common.end(), {"--profiles", a.profiles});
  if (!a.security.empty()) common.insert(common.end(), {"--security", a.security});
  if (!a.architecture.empty()) common.insert(common.end(), {"--architecture", a.architecture});
  std::vector<std::string> faults;
  for (const auto& spec : a.inject) faults.insert(faults.end(), {"--inject", spec});
  // The link faults' draws are keyed by this seed, as `formation sim --seed` keys them.
  faults.insert(faults.end(), {"--inject-seed", std::to_string(a.inject_seed.value_or(a.seed))});
  std::vector<Process>& ps = plan.ps;
  if (!a.discovery_server.empty()) {
    // The server first, on the leader's host; every process is its client.
    const std::string first = a.discovery_server.substr(0, a.discovery_server.find(';'));
    const auto colon = first.rfind(':');
    if (colon == std::string::npos) throw std::invalid_argument("--discovery-server must be IP:PORT (got " + first + ")");
    Process server;
    server.name = "discovery";
    server.argv = launch_prefix(a.launch_prefix, 0);
    server.argv.insert(server.argv.end(), {"fast-discovery-server", "-i", "0", "-l", first.substr(0, colon), "-p",
                                           first.substr(colon + 1)});
    server.handshake = false;
    server.daemon = true;
    server.robot = 0;
    ps.push_back(server);
    common.insert(common.end(), {"--discovery-server", a.discovery_server});
  }
  // The robot a process runs on (its host): robot 0, the leader, hosts the
  // estimator/controller, the recorder and any extra process.
  auto add = [&](const std::string& name, const std::string& exe, std::vector<std::string> extra,
                 std::size_t robot = 0) {
    Process p;
    p.name = name;
    p.robot = robot;
    p.argv = launch_prefix(a.launch_prefix, robot);
    p.argv.push_back(bin + "/" + exe);
    p.argv.insert(p.argv.end(), common.begin(), common.end());
    p.argv.insert(p.argv.end(), extra.begin(), extra.end());
    p.rt_priority = a.realtime;
    ps.push_back(p);
  };
  auto with_faults = [&](std::vector<std::string> v) {
    v.insert(v.end(), faults.begin(), faults.end());
    return v;
  };
  const std::vector<std::string> estimator_args = {"--estimator", runtime::estimator_name(a.delay_aware), "--inputs",
                                                   runtime::inputs_name(a.applied_inputs)};
  auto robot_args = [&](const std::string& robots) {
    return std::vector<std::string>{"--robots",          robots,           "--source", a.vision,
                                    "--actuation",       a.actuation,      "--seed",   std::to_string(a.seed),
                                    "--robot-state-dir", a.out + "/robots"};
  };
  if (a.group_leader) {
    // The leader's host as one process: its camera, executor and the estimator/controller.
    std::vector<std::string> v = robot_args("0");
    v.insert(v.end(), estimator_args.begin(), estimator_args.end());
    add("group0", "formation_group", with_faults(v));
    ps.back().nodes = {"estimator", "vision0", "executor0"};
  } else {
    add("estimator", "formation_estimator", with_faults(estimator_args));
  }
  // Decentralized: follower j's loop on its own host (docs/model.md, "Architectures"); grouped, in its group's process.
  const bool decentralized = sc.architecture == loop::Architecture::kDecentralized;
  if (decentralized && a.group == 0)
    for (std::size_t j = 1; j <= q; ++j) {
      std::vector<std::string> v = estimator_args;
      v.insert(v.end(), {"--follower", std::to_string(j)});
      add("estimator" + std::to_string(j), "formation_estimator", with_faults(v), j);
    }
  for (std::size_t j = a.group_leader ? 1 : 0; j <= q; ++j) {
    if (a.group > 0 && j > 0) {
      if ((j - 1) % static_cast<std::size_t>(a.group) != 0) continue;
      const std::size_t last = std::min(q, j + static_cast<std::size_t>(a.group) - 1);
      const std::string range = std::to_string(j) + "-" + std::to_string(last);
      std::vector<std::string> v = robot_args(range);
      if (decentralized) {
        v.push_back("--estimators");
        v.insert(v.end(), estimator_args.begin(), estimator_args.end());
      }
      add("group" + range, "formation_group", with_faults(v), j);
      for (std::size_t i = j; i <= last; ++i) {
        ps.back().nodes.insert(ps.back().nodes.end(), {"vision" + std::to_string(i), "executor" + std::to_string(i)});
        if (decentralized) ps.back().nodes.push_back("estimator" + std::to_string(i));
      }
      continue;
    }
    add("vision" + std::to_string(j), "formation_vision",
        with_faults({"--robot", std::to_string(j), "--source", a.vision, "--seed", std::to_string(a.seed)}), j);
    add("executor" + std::to_string(j), "formation_executor",
        with_faults({"--robot", std::to_string(j), "--actuation", a.actuation, "--seed", std::to_string(a.seed),
                     "--robot-state", a.out + "/robots/robot" + std::to_string(j) + ".state"}),
        j);
  }
  for (std::size_t i = 0; i < a.extra.size(); ++i) {
    std::istringstream words(a.extra[i]);
    std::vector<std::string> argv{std::istream_iterator<std::string>(words), std::istream_iterator<std::string>()};
    if (argv.empty()) throw std::invalid_argument("--extra must name an executable (got an empty string)");
    if (argv[0].find('/') != std::string::npos || !std::filesystem::exists(bin + "/" + argv[0]))
      throw std::invalid_argument("--extra: no executable " + argv[0] + " in " + bin);
    const std::string exe = argv[0];
    argv.erase(argv.begin());
    add("extra" + std::to_string(i) + "-" + exe, exe, argv);
    ps.back().handshake = false;  // a tool of the user's: not waited for
    ps.back().rt_priority = 0;
  }
  if (auto port = a.view_port(); port && a.host <= 0) {
    add("view", "formation_view", {"--port", std::to_string(*port), "--followers", std::to_string(q)});
    ps.back().handshake = false;  // it joins passively: the run neither waits for it nor ends with it
    ps.back().daemon = true;
    ps.back().optional = true;
    ps.back().rt_priority = 0;
  }
  for (auto& p : ps)
    if (p.rt_priority > 0) p.argv.insert(p.argv.end(), {"--realtime", std::to_string(p.rt_priority)});
  for (const auto& spec : a.host_clock) {
    const HostClock h = parse_host_clock(spec);
    for (auto& p : ps)
      if (p.robot == h.robot && p.name != "discovery")  // the Discovery Server is Fast DDS's, not ours
        p.argv.insert(p.argv.end(), {"--clock-offset", std::to_string(h.offset), "--clock-drift",
                                     std::to_string(h.drift_ppm), "--clock-since", std::to_string(a.clock_since_ns)});
  }
  std::vector<std::string> recorder_args = {"--out", a.out + "/record.pb"};
  if (a.record == "best-effort") recorder_args.push_back("--best-effort");
  for (const auto& p : ps) {
    std::string line;
    for (const auto& s : p.argv) line += (line.empty() ? "" : " ") + s;
    recorder_args.insert(recorder_args.end(), {"--process", line});
  }
  add("recorder", "formation_recorder", recorder_args);
  ps.back().rt_priority = 0;  // keeps up between the bursts; its readers keep every sample
  return plan;
}

/// How the run's processes ended.
struct RunEnd {
  bool failed = false;                      ///< one failed before the run's end (reported on stderr)
  std::vector<std::string> died_after_end;  ///< crashed in their teardown (Fast DDS 2.9), "NAME (how)"
  std::vector<std::string> hung_after_end;  ///< stuck in their teardown, stopped
  std::int64_t last_exit_ns = 0;            ///< wall clock of the latest exit seen
  /// Simulated time [s] at which the launcher was told to stop (SIGINT, SIGTERM).
  std::optional<double> interrupted_at;
};

/// Watches the run from its epoch to its end, every 10 ms: carries out the
/// fault plan (--kill), prints progress every 2 s with the live rates from the
/// processes' heartbeats (live), reports a process that fails (and ends the run), and
/// notes each process's CPU at the epoch, its resident memory and whether it
/// went SCHED_FIFO. Ends when every process the run waits for has exited, when
/// those left are stuck in their teardown, 15 s past the run's end, or when the
/// launcher is told to stop (SIGINT, SIGTERM: end.interrupted_at).
RunEnd supervise(std::vector<Process>& ps, std::vector<Kill>& plan, const RunArgs& a, const scenario::Scenario& sc,
                 std::int64_t epoch, bool failed_at_start, const LiveHealth& live) {
  const double end_sim = sc.duration + 5 * sc.tc;
  RunEnd end;
  bool& failed = end.failed;
  failed = failed_at_start;
  auto& died_after_end = end.died_after_end;
  auto& hung_after_end = end.hung_after_end;
  std::int64_t& last_exit_ns = end.last_exit_ns;
  // Lockstep: as fast as the CPUs allow; a run that does not end in 30 min is stuck.
  const std::int64_t give_up_ns =
      epoch + static_cast<std::int64_t>((a.lockstep ? 1800.0 : end_sim / a.time_scale + 15.0) * 1e9);
  auto last_progress = std::chrono::steady_clock::now() - std::chrono::seconds(10);
  const std::int64_t end_ns = epoch + (a.lockstep ? 0 : static_cast<std::int64_t>(sc.duration / a.time_scale * 1e9));
  int last_alive = static_cast<int>(ps.size());
  bool recorder_told = false;
  HealthSnapshots last_health;
  std::map<std::string, std::chrono::steady_clock::time_point> exit_seen;  ///< when a failed exit was first seen
  for (;;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    double sim_t = (wall_ns() - epoch) * 1e-9 * a.time_scale;
    if (runtime::stop_requested()) {
      if (a.lockstep) {
        // No wall clock to tell: as far as the processes' heartbeats say the loop got.
        sim_t = 0.0;
        for (const auto& [name, h] : live.snapshots()) sim_t = std::max(sim_t, h.sim_time);
      }
      end.interrupted_at = std::clamp(sim_t, 0.0, sc.duration);
      std::printf("  t = %6.2f s: interrupted (SIGINT or SIGTERM); stopping the processes\n", *end.interrupted_at);
      std::fflush(stdout);
      break;
    }
    if (a.lockstep) {
      // No wall-clock time: the run is over once the estimator has done its last cycle.
      const auto est = std::find_if(ps.begin(), ps.end(), [](const Process& p) { return p.name == "estimator"; });
      const bool done = est != ps.end() && est->exited && WIFEXITED(est->status) && WEXITSTATUS(est->status) == 0;
      sim_t = done ? sc.duration : std::min(sim_t, 0.0);
      // The recorder has every sample once the loop's writers are gone (each waits for its acknowledgements).
      const bool loop_gone = std::all_of(ps.begin(), ps.end(), [](const Process& p) {
        return p.exited || p.daemon || p.name == "recorder" || !p.handshake;
      });
      if (loop_gone && !recorder_told)
        for (auto& p : ps)
          if (p.name == "recorder" && !p.exited) {
            ::kill(p.pid, SIGINT);
            recorder_told = true;
          }
    }
    for (auto& k : plan) {
      auto p = std::find_if(ps.begin(), ps.end(), [&](const Process& x) { return x.name == k.name; });
      if (!k.killed && sim_t >= k.at) {
        k.killed = true;
        if (poll(*p)) {
          p->killed_by_plan = true;
          ::kill(p->pid, SIGKILL);
          std::printf("  t = %6.2f s: killed %s (SIGKILL)\n", sim_t, p->name.c_str());
        }
      }
      if (k.killed && !k.restarted && k.restart_after && sim_t >= k.at + *k.restart_after) {
        k.restarted = true;
        while (poll(*p)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
        p->killed_by_plan = false;
        spawn(*p, a.out + "/logs");
        std::printf("  t = %6.2f s: restarted %s\n", sim_t, p->name.c_str());
      }
    }
    int alive = 0, running = 0;  // processes; of them, those the run waits for (not daemons)
    for (auto& p : ps) {
      const bool up = poll(p);
      alive += up;
      running += up && !p.daemon;
      if (p.exited && !p.killed_by_plan && !p.reported && (!WIFEXITED(p.status) || WEXITSTATUS(p.status) != 0)) {
        // Its part is done when the run is past its end, or (lockstep: no wall
        // clock to tell) when its own last heartbeat says it reached the end;
        // that heartbeat may still be on its way when its exit is seen: wait a second for it.
        const auto h = live.snapshots();
        const auto mine = h.find(p.name);
        const bool part_done =
            sim_t >= sc.duration || (mine != h.end() && mine->second.sim_time >= sc.duration - sc.tc - 1e-9);
        const auto seen = exit_seen.emplace(p.name, std::chrono::steady_clock::now()).first->second;
        if (!part_done && a.lockstep && std::chrono::steady_clock::now() - seen < std::chrono::seconds(1)) continue;
        p.reported = true;
        const std::string how = WIFSIGNALED(p.status) ? std::string("signal ") + strsignal(WTERMSIG(p.status))
                                                      : "exit code " + std::to_string(WEXITSTATUS(p.status));
        const std::string log = a.out + "/logs/" + p.name +
                                (p.starts > 1 ? ".restart" + std::to_string(p.starts - 1) : "") + ".log";
        if (p.optional) {
          std::cerr << "formation run: warning: " << p.name << " failed (" << how << "; see " << log
                    << "); the run goes on without it\n";
        } else if (part_done) {
          // Its part is done: a crash in the teardown (Fast DDS 2.9 can abort in
          // its participant lease check while many participants leave at once,
          // PDP.cpp:1140) does not void the run; the record shows what it lacks.
          std::cerr << "formation run: warning: " << p.name << " died after the run's end (" << how << "; see "
                    << log << ")\n";
          died_after_end.push_back(p.name + " (" + how + ")");
        } else if (!failed) {
          std::cerr << "formation run: " << p.name << " failed (" << how << "; see " << log << ")\n";
          failed = true;
        }
      }
    }
    // CPU used before the epoch: the run's own share is the rest.
    if (sim_t >= 0.0)
      for (auto& p : ps)
        if (!p.cpu_at_epoch && !p.exited) p.cpu_at_epoch = cpu_seconds(p.pid).value_or(0.0);
    const bool tick = std::chrono::steady_clock::now() - last_progress > std::chrono::seconds(2);
    // --realtime: each control process switches itself to SCHED_FIFO at the
    // end of its own discovery (runtime::await_discovery); here it is only
    // seen to (not through a launch prefix: its pid is not the service's).
    if (sim_t >= 0.0 && tick && a.launch_prefix.empty())
      for (auto& p : ps) {
        if (p.rt_priority <= 0 || p.exited) continue;
        const std::vector<int> tids = runtime::threads_of(p.pid);
        p.rt_done = !tids.empty() && std::all_of(tids.begin(), tids.end(), [](int t) {
          const int policy = ::sched_getscheduler(t);
          return policy == SCHED_FIFO || (policy < 0 && errno == ESRCH);  // or ended since
        });
        if (!p.rt_done && !p.rt_warned && wall_ns() - p.spawned_ns > 5'000'000'000LL) {
          std::cerr << "formation run: warning: " << p.name << " is not SCHED_FIFO (see its log)\n";
          p.rt_warned = true;
        }
      }
    if (tick) {
      last_progress = std::chrono::steady_clock::now();
      // Memory over the run (soak tests: it must stay flat), from a settled start.
      for (auto& p : ps)
        if (!p.exited && sim_t >= std::min(10.0, 0.25 * sc.duration))
          if (auto m = resident_mib(p.pid)) {
            if (!p.rss_start) p.rss_start = m;
            p.rss_end = m;
          }
      const HealthSnapshots health = live.snapshots();
      const std::string rates =
          live.not_read().empty() ? to_string(live_rates(last_health, health, sc.tc)) : live.not_read();
      last_health = health;
      std::printf("  t = %6.2f s of %.0f s, processes alive %d/%zu; %s\n", std::max(0.0, sim_t), sc.duration, alive,
                  ps.size(), rates.c_str());
    }
    std::fflush(stdout);
    const bool restarts_due = std::any_of(plan.begin(), plan.end(), [](const Kill& k) {
      return k.restart_after && !k.restarted;
    });
    if (alive < last_alive) last_exit_ns = wall_ns();
    last_alive = alive;
    if ((running == 0 && !restarts_due) || failed) break;
    // Winding down, and nobody has exited for 5 s: those left are stuck in
    // their teardown (Fast DDS 2.9 can deadlock there: its event thread's
    // participant lease check waits for the discovery lock, held by a thread
    // removing a leaving participant that waits for the event thread). Their
    // part is done (the recorder flushes as it goes); they are stopped.
    if (!restarts_due && sim_t >= sc.duration && last_exit_ns > end_ns && wall_ns() - last_exit_ns > 5'000'000'000LL) {
      for (auto& p : ps)
        if (!p.exited && !p.daemon) hung_after_end.push_back(p.name);
      std::string names;
      for (const auto& n : hung_after_end) names += (names.empty() ? "" : ", ") + n;
      std::cerr << "formation run: warning: " << names
                << " still running 5 s after the others ended (stuck in teardown); stopping them\n";
      break;
    }
    if (wall_ns() > give_up_ns) {
      std::cerr << "formation run: processes still running past the run's end; stopping them\n";
      break;
    }
  }
  return end;
}

/// The record's latencies and control-loop hops, on stdout.
void print_timing(const RecordAnalysis& r) {
  std::cout << "latency, source stamp to recorder (ms):\n";
  for (auto& [topic, v] : r.latency.items())
    std::printf("  %-14s p50 %7.3f  p99 %7.3f  (%llu samples)\n", topic.c_str(), v["p50_ms"].get<double>(),
                v["p99_ms"].get<double>(), static_cast<unsigned long long>(v["samples"].get<std::size_t>()));
  std::cout << "control-loop hops, between source stamps of one step (ms):\n";
  for (auto& [name, v] : r.hops.items())
    std::printf("  %-17s p50 %7.3f  p99 %7.3f  (%llu samples)\n", name.c_str(), v["p50_ms"].get<double>(),
                v["p99_ms"].get<double>(), static_cast<unsigned long long>(v["samples"].get<std::size_t>()));
}

/// summary.json's "clock" (a run started over DDS): per other host, its clock
/// against the leader's as measured before the start (what its processes were
/// corrected with) and over the run (exchanges go on at 1 Hz): the drift
/// fitted then, and how far the offset at the end is from the correction's
/// prediction (the residual the processes ran with).
nlohmann::json clock_report(const LaunchLink& link, const std::vector<runtime::ClockEstimate>& at_start) {
  nlohmann::json out = nlohmann::json::object();
  for (std::size_t j = 1; j < at_start.size(); ++j) {
    const auto& s = at_start[j];
    if (s.exchanges == 0) continue;
    nlohmann::json h = {{"offset_ms", s.map.offset_ns * 1e-6},
                        {"drift_ppm", s.map.drift_ppm},
                        {"drift_fitted", s.drift_fitted},
                        {"drift_se_ppm", s.drift_se_ppm},
                        {"corrected_drift_ppm", s.correction().drift_ppm},
                        {"spread_ms", s.spread_ns * 1e-6},
                        {"min_round_trip_ms", s.min_delay_ns * 1e-6},
                        {"exchanges", s.exchanges}};
    // The run's exchanges alone (after the start's), for the drift over it and the offset at its end.
    auto all = link.exchanges(j);
    if (auto r = runtime::estimate_clock(all, 10.0)) {
      const double predicted = static_cast<double>(s.correction().apply(r->map.reference_ns) - r->map.reference_ns);
      h["over_run"] = {{"offset_end_ms", r->map.offset_ns * 1e-6},
                       {"drift_ppm", r->map.drift_ppm},
                       {"drift_fitted", r->drift_fitted},
                       {"exchanges", r->exchanges},
                       {"residual_end_ms", (r->map.offset_ns - predicted) * 1e-6}};
    }
    out["host" + std::to_string(j)] = h;
  }
  return out;
}

/// Exit code of a run that ended but is degraded (summary.json: verdict).
constexpr int kDegradedExit = 3;

/// The leader's host's outputs, from the record: summary.json (the figures of
/// `formation sim`, then the run's: hops, latencies, resources, heartbeats, the
/// record's completeness, the verdict), states.csv and poses.csv; and the
/// report on stdout. An interrupted run (end.interrupted_at) is summarised as
/// far as it went, its verdict "interrupted". Returns the launcher's exit code:
/// 0 (ok), kDegradedExit or kInterruptedExit.
int write_outputs(const RunArgs& a, const scenario::Scenario& sc, const std::vector<Process>& ps,
                  std::size_t processes_in_run, const RunStart& run_start, const RunEnd& end, double run_wall,
                  std::optional<std::uint64_t> udp_drops, std::chrono::steady_clock::time_point started,
                  const nlohmann::json& clocks) {
  const std::size_t q = sc.follower_count();
  const double ran = end.interrupted_at.value_or(sc.duration);  // simulated seconds of the run
  const double sim_wall = ran / a.time_scale;
  // The control steps due in that time.
  const std::size_t steps_run = std::min(sc.steps(), static_cast<std::size_t>(std::floor(ran / sc.tc + 1e-9)));
  const RecordAnalysis r = analyse_record(a.out + "/record.pb", sc, a.time_scale);
  if (r.rows.empty() && end.interrupted_at) {
    std::cout << "formation run: interrupted at t = " << *end.interrupted_at
              << " s, before any complete control step was recorded (no summary; " << a.out
              << "/record.pb holds what was)\n";
    return kInterruptedExit;
  }
  if (r.rows.empty())
    throw std::runtime_error(a.out + "/record.pb: no complete control steps recorded" +
                             (a.record == "best-effort"
                                  ? std::string(" (the best-effort recorder lost too much: --record reliable "
                                                "records every sample)")
                                  : std::string()));
  sim::Summary s = sim::summarize(r.rows, 1, q);
  s.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  nlohmann::json extra;
  extra["mode"] = a.lockstep ? "run-lockstep" : "run";
  extra["run_id"] = a.run_id;
  extra["lockstep"] = a.lockstep;
  extra["seed"] = a.seed;
  extra["trial"] = a.trial;
  extra["time_scale"] = a.time_scale;
  extra["processes"] = processes_in_run;
  extra["run_wall_seconds"] = run_wall;
  if (a.host >= 0) extra["host"] = a.host;
  extra["actuation"] = a.actuation;
  extra["estimator"] = runtime::estimator_name(a.delay_aware);
  extra["host_clock"] = a.host_clock;
  if (!clocks.is_null()) extra["clock"] = clocks;
  extra["kill"] = a.kill;
  extra["inject"] = a.inject;
  extra["discovery"] = a.discovery_server.empty() ? "multicast" : "server " + a.discovery_server;
  extra["discovery_seconds"] = run_start.discovery_seconds;
  extra["started_without"] = run_start.missing;
  // Lockstep: a stamp is a simulated step's, ahead of the wall clock: no latency to measure.
  extra["latency_to_recorder"] = a.lockstep ? nlohmann::json() : r.latency;
  extra["hops"] = a.lockstep ? nlohmann::json() : r.hops;
  extra["samples"] = r.counts;
  extra["steps_expected"] = steps_run * q;
  extra["resources"] = resources_of(ps, sim_wall);  // this host's processes
  if (udp_drops) {
    // Host-wide: datagrams the kernel dropped for full receive buffers during the run.
    extra["udp_receive_buffer_errors"] = *udp_drops;
    std::printf("UDP datagrams dropped by the kernel for full receive buffers (host-wide): %llu\n",
                static_cast<unsigned long long>(*udp_drops));
  }
  extra["socket_buffer"] = a.socket_buffer;
  extra["announce_period"] = a.announce_period;
  extra["realtime_priority"] = a.realtime;
  extra["record_reliability"] = a.record;
  std::vector<std::string> realtime;
  for (const auto& p : ps)
    if (p.rt_done) realtime.push_back(p.name);
  extra["realtime_processes"] = realtime;
  extra["died_after_end"] = end.died_after_end;
  // Interrupted: every figure covers [0, interrupted_at] only.
  extra["interrupted_at"] = end.interrupted_at ? nlohmann::json(*end.interrupted_at) : nlohmann::json();
  extra["hung_after_end"] = end.hung_after_end;
  nlohmann::json health = nlohmann::json::object();
  for (const auto& [name, h] : r.health)
    health[name] = {{"published", h.published()}, {"received", h.received()}, {"rejected", h.rejected()},
                    {"missed_deadlines", h.missed_deadlines()}, {"safety_events", h.safety_events()},
                    {"foreign", h.foreign()}, {"security_events", h.security_events()},
                    {"wire_refused", h.wire_refused()},
                    // How far into the run these counts go: the heartbeat's simulated time [s].
                    {"sim_time", h.stamp().sim_time()}};
  extra["health"] = health;
  nlohmann::json quarters = nlohmann::json::object();
  for (const auto& [name, series] : r.missed) quarters[name] = missed_by_quarter(series, sc.duration);
  extra["missed_deadlines_by_quarter"] = quarters;
  // Lossless recording: what each process says it published (its last
  // heartbeat, sent at exit) against what the record holds from it.
  nlohmann::json lossless = nlohmann::json::object();
  auto recorded = [&](const char* topic, std::uint32_t source) -> std::uint64_t {
    auto t = r.by_source.find(topic);
    if (t == r.by_source.end()) return 0;
    auto s = t->second.find(source);
    return s == t->second.end() ? 0 : s->second;
  };
  // What the record holds from a node (role * 1000 + robot, Role), by the
  // topics it writes; nullopt: a role that publishes none of the streams.
  auto recorded_from = [&](std::uint32_t role, std::uint32_t robot) -> std::optional<std::uint64_t> {
    if (role == 1) return recorded("pose", robot);
    if (role == 2) return recorded("observations", robot);
    if (role == 3)  // the leader's estimator, or decentralized follower j's (source j)
      return recorded("command", robot) + (robot == 0 ? recorded("leader_input", 0) : 0) + recorded("estimate", robot);
    return std::nullopt;
  };
  bool complete = true;
  // Every camera and executor, and the estimator, says what it published in
  // its heartbeats: one never heard from leaves the record unaccounted for.
  for (std::uint32_t j = 0; j <= sc.follower_count(); ++j)
    for (std::uint32_t role : {1u, 2u})
      if (const std::string name = runtime::node_name(role * 1000 + j); !r.health.count(name))
        lossless[name] = {{"published", nullptr}, {"recorded", *recorded_from(role, j)}};
  const std::uint32_t estimators = sc.architecture == loop::Architecture::kDecentralized ? q : 0;
  for (std::uint32_t j = 0; j <= estimators; ++j)
    if (const std::string name = runtime::node_name(3000 + j); !r.health.count(name))
      lossless[name] = {{"published", nullptr}, {"recorded", *recorded_from(3, j)}};
  complete &= lossless.empty();
  for (const auto& [name, h] : r.health) {
    const std::uint32_t role = h.node() / 1000, robot = h.node() % 1000;
    const std::optional<std::uint64_t> held = recorded_from(role, robot);
    if (!held) continue;
    const std::uint64_t rec = *held;
    lossless[name] = {{"published", h.published()}, {"recorded", rec}};
    std::uint64_t forged = 0;  // samples with its source id that no process of the run wrote
    for (const char* topic : {"pose", "observations", "command", "leader_input", "estimate"})
      if (auto t = r.extra.find(topic); t != r.extra.end())
        for (const auto& [source, n] : t->second)
          if (owner_of(topic, source) == name) forged += n;
    if (forged > 0) lossless[name]["extra"] = forged;
    if (role == 2 && rec != h.published()) {
      // Which of its samples the record lacks (seq counts from 1 per writer).
      std::vector<std::uint64_t> v;  // none at all from it: every seq is missing
      if (auto t = r.seqs.find("observations"); t != r.seqs.end())
        if (auto from = t->second.find(robot); from != t->second.end()) v = from->second;
      std::sort(v.begin(), v.end());
      nlohmann::json gaps = nlohmann::json::array();
      std::uint64_t expect = 1;
      for (auto s : v) {
        for (; expect < s && gaps.size() < 20; ++expect) gaps.push_back(expect);
        expect = s + 1;
      }
      for (; expect <= h.published() && gaps.size() < 20; ++expect) gaps.push_back(expect);
      lossless[name]["missing_seq"] = gaps;
    }
    complete &= rec == h.published();
  }
  extra["lossless"] = lossless;
  extra["record_complete"] = complete;
  if (r.recorder_foreign > 0) extra["recorder_foreign"] = r.recorder_foreign;
  VerdictFacts facts;
  facts.steps = steps_run;
  facts.followers = q;
  facts.lockstep = a.lockstep;
  facts.record_complete = complete;
  facts.record = &r;
  facts.faults_injected = !a.inject.empty() || !a.kill.empty();
  facts.stopped_in_teardown = end.hung_after_end;
  // Hosts' clocks measured and corrected (a start over DDS): a hop between
  // hosts is as uncertain as that, on either side of zero.
  if (clocks.is_object())
    for (const auto& c : clocks) {
      double u = c["spread_ms"].get<double>() + 0.5 * c["min_round_trip_ms"].get<double>();
      if (c.contains("over_run")) u += std::abs(c["over_run"]["residual_end_ms"].get<double>());
      facts.clock_uncertainty_ms = std::max(facts.clock_uncertainty_ms, u);
    }
  Verdict verdict = judge_run(facts);
  if (end.interrupted_at) {
    std::ostringstream why;
    why << "interrupted at t = " << std::fixed << std::setprecision(2) << *end.interrupted_at << " s of " << sc.duration
        << " s (SIGINT or SIGTERM): the figures cover the part that ran";
    verdict.reasons.insert(verdict.reasons.begin(), {ReasonKind::kInterrupted, why.str()});
  }
  const char* verdict_name = end.interrupted_at ? "interrupted" : verdict.ok() ? "ok" : "degraded";
  if (clocks.is_object()) extra["clock_uncertainty_ms"] = facts.clock_uncertainty_ms;
  extra["unmeasured_follower_steps"] = r.unmeasured;
  extra["verdict"] = verdict_name;
  extra["verdict_reasons"] = verdict.texts();
  // The same reasons by kind, for tools: whether a run was degraded only by the
  // machine's timing is verdict_timing_only, not a reading of the lines' wording.
  nlohmann::json causes = nlohmann::json::array();
  for (const auto& why : verdict.reasons)
    causes.push_back({{"kind", to_string(why.kind)}, {"timing", why.timing}, {"text", why.text}});
  extra["verdict_causes"] = causes;
  extra["verdict_timing_only"] = verdict.timing_only();
  sim::print_summary(s, false);
  if (a.lockstep)
    std::cout << "latency and hops: not measured in lockstep (stamps are simulated steps, not wall time); "
              << static_cast<long>(s.follower_steps / std::max(run_wall, 1e-9)) << " follower-steps/s\n";
  else
    print_timing(r);
  std::cout << "record: " << (complete ? "every sample the processes published is in it"
                                       : "SAMPLES MISSING (see summary.json: lossless)") << "\n";
  std::cout << "processes (last heartbeat): published / received / rejected / missed deadlines / safety events / "
               "foreign / security events\n";
  for (const auto& [name, h] : r.health)
    std::printf("  %-12s %8llu %8llu %6llu %6llu %6llu %6llu %6llu\n", name.c_str(),
                static_cast<unsigned long long>(h.published()), static_cast<unsigned long long>(h.received()),
                static_cast<unsigned long long>(h.rejected()), static_cast<unsigned long long>(h.missed_deadlines()),
                static_cast<unsigned long long>(h.safety_events()), static_cast<unsigned long long>(h.foreign()),
                static_cast<unsigned long long>(h.security_events()));
  sim::write_states_csv(a.out + "/states.csv", r.rows);
  sim::write_leader_csv(a.out + "/leader.csv", r.rows);
  write_poses_csv(a.out + "/poses.csv", r.poses, sc.tc);
  sim::write_summary_json(a.out + "/summary.json", s, sc.name, sc.tc, extra.dump());
  std::cout << "wrote " << a.out << "/summary.json, states.csv, leader.csv, poses.csv, record.pb\n";
  if (verdict.ok()) {
    std::cout << "verdict: ok\n";
    return 0;
  }
  const int code = end.interrupted_at ? kInterruptedExit : kDegradedExit;
  std::cout << "verdict: " << (end.interrupted_at ? "INTERRUPTED" : "DEGRADED") << " (exit code " << code << ")\n";
  for (const auto& why : verdict.reasons) std::cout << "  - " << why.text << "\n";
  return code;
}

}  // namespace

Command add_run_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run a scenario as separate processes over Fast DDS");
  auto a = std::make_shared<RunArgs>();
  cmd->add_option("scenario", a->scenario, "Scenario file (.pbtxt)")->required();
  cmd->add_option("--out", a->out, "Output directory")->capture_default_str();
  cmd->add_option("--time-scale", a->time_scale, "Simulated seconds per wall second")->capture_default_str();
  cmd->add_option("--domain", a->domain, "DDS domain id")->check(CLI::Range(0, 232))->capture_default_str();
  cmd->add_option("--vision", a->vision, "Camera source: geometric | render")->capture_default_str();
  cmd->add_option("--startup", a->startup,
                  "Most wall seconds to wait for every process to discover its peers before the run; 0: 10 + 0.5 q "
                  "(twice that with --security)");
  cmd->add_option("--actuation", a->actuation, "Executors: ideal (command k over [t_k, t_k+Tc)) | on-arrival")
      ->check(CLI::IsMember({"ideal", "on-arrival"}))
      ->capture_default_str();
  cmd->add_flag("--udp-only", a->udp_only, "UDPv4 only, no shared memory (models separate hosts)");
  cmd->add_option("--interface", a->interfaces,
                  "IF[,IF]: the interfaces (names or IPv4 addresses) every process's DDS binds and announces on; "
                  "default all")
      ->delimiter(',');
  cmd->add_option("--profiles", a->profiles, "Fast DDS XML profiles file");
  cmd->add_option("--socket-buffer", a->socket_buffer,
                  "Every process's UDP socket send/receive buffer [bytes]; 0: the OS default")
      ->capture_default_str();
  cmd->add_option("--host-clock", a->host_clock,
                  "ROBOT:OFFSET_S[:DRIFT_PPM]: run robot ROBOT's host's processes as if its clock were OFFSET_S "
                  "seconds ahead (negative: behind) and drifting DRIFT_PPM (an unsynchronised host, for tests); "
                  "repeatable");
  cmd->add_option("--announce-period", a->announce_period,
                  "Every process's discovery announcement period after its start-up burst [s, wall]: N "
                  "participants on a host exchange N (N - 1) / period announcements a second; 0 (default): "
                  "N (N - 1) / 1600 for the run's N participants, at least 0.5 s (up to 28), at most 10 s")
      ->capture_default_str();
  cmd->add_option("--inject", a->inject,
                  "Link fault on the robots' links, LINK[:robot=N|follower=N][:delay=T][:jitter=T][:dist=D][:drop=P]"
                  "[:reorder], applied where the link is received (the recorder sees the links as they are)");
  cmd->add_option("--seed", a->seed,
                  "Seed of the cameras' noise and of the link faults' draws (keyed: the same as formation sim --seed "
                  "with --trials 1)")
      ->capture_default_str();
  cmd->add_option("--inject-seed", a->inject_seed, "Seed of the link faults (default: --seed)");
  cmd->add_option("--trial", a->trial,
                  "Monte Carlo trial of every noise key: with --lockstep, the run equals formation sim's trial I "
                  "(0-based) of the same --seed")
      ->capture_default_str();
  cmd->add_flag("--lockstep", a->lockstep,
                "Advance every process step by step on its inputs instead of the wall clock: reproducible on a "
                "loaded machine, as fast as the CPUs allow; reliable streams, link faults in whole steps; its "
                "states.csv equals formation sim's with --trials 1 and the same --seed");
  runtime::add_estimator_option(*cmd, a->delay_aware);
  runtime::add_inputs_option(*cmd, a->applied_inputs);
  cmd->add_option("--kill", a->kill,
                  "Fault plan: SIGKILL process NAME (estimator, vision2, executor1, ...) at simulated time T, and "
                  "restart it R s later: NAME@T[+R]");
  cmd->add_option("--discovery-server", a->discovery_server,
                  "Discovery through a Fast DDS Discovery Server at IP:PORT instead of multicast: the run starts "
                  "fast-discovery-server there (on the leader's host) and makes every process its client");
  cmd->add_option("--security", a->security,
                  "DDS Security with the material in DIR (deploy/security/make_security.sh DIR q): each process "
                  "authenticates as its robot, with its least-privilege permissions, traffic encrypted");
  cmd->add_option("--launch-prefix", a->launch_prefix,
                  "Command words put before each process, {robot} replaced by the robot it runs on (0: the leader, "
                  "which also hosts the estimator and the recorder), e.g. \"ip netns exec fm-robot{robot}\" "
                  "(deploy/testbed/netns_run.sh)");
  cmd->add_option("--host", a->host,
                  "Run only robot N's processes (one launcher per host, e.g. one container per robot: "
                  "docker/compose.yaml). Host 0, the leader, also runs the estimator/controller and the recorder, "
                  "starts the run when every host's processes have matched and writes the outputs. The launchers "
                  "find each other over DDS on the domain, the leader's measures every host's clock and the others "
                  "correct their processes' by it (docs/deploy.md); or every host gives the same --start-dir")
      ->check(CLI::NonNegativeNumber);
  add_architecture_option(*cmd, a->architecture);
  cmd->add_option("--group", a->group,
                  "Grouped mode: the followers' cameras and executors (decentralized, their estimators too) in "
                  "processes of N robots each (formation_group: one participant per group, each robot its own "
                  "writers and readers), for large q on few cores; --group 1: one process per follower's host "
                  "(with --host too)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--group-leader", a->group_leader,
                "The leader's host as one process (formation_group --robots 0, one participant): its camera, its "
                "executor and the estimator/controller (decentralized, the plan), in both architectures; with "
                "--host, on host 0");
  cmd->add_option("--realtime", a->realtime,
                  "Run the control path (cameras, executors, groups, the estimator/controller) SCHED_FIFO at "
                  "priority P, each process from the end of its own discovery (it is given --realtime P), the "
                  "recorder and extra processes at normal priority: the loop's period-start burst is served "
                  "before the recording (needs root or CAP_SYS_NICE; 0: off)")
      ->capture_default_str();
  cmd->add_option("--record", a->record,
                  "The recorder's readers of the control streams: reliable (every sample; a recorder that falls "
                  "behind holds the writers back) | best-effort (never holds them back; what it misses is "
                  "counted by seq in the summary's lossless section): for scaling runs")
      ->check(CLI::IsMember({"reliable", "best-effort"}))
      ->capture_default_str();
  cmd->add_option("--stagger", a->stagger,
                  "Wall seconds between starting one process and the next; default 0, or 0.3 with --security");
  cmd->add_option("--start-dir", a->start_dir,
                  "Directory of the start handshake (default OUT/start); with --host, one shared by every host "
                  "(a volume) instead of the start over DDS (the launchers find each other on the domain)");
  cmd->add_option("--clock-tolerance", a->clock_tolerance,
                  "With --host and no --start-dir: how closely [s] the leader's launcher must measure each host's "
                  "clock offset (its exchanges' spread) for the run to start; 0 (default): a quarter of Tc")
      ->capture_default_str();
  cmd->add_option("--clock-max-offset", a->clock_max_offset,
                  "With --host and no --start-dir: the largest offset [s] of a host's clock from the leader's that "
                  "the run measures and corrects; a host further off is refused (it runs no clock synchronisation)")
      ->capture_default_str();
  cmd->add_option("--run-id", a->run_id,
                  "The run's id, 8 hex digits (its DDS partition formation.<id>, in every stamp): default a fresh "
                  "random one, printed at the start; with --host the other hosts take the leader's (its announcement "
                  "of the scenario over DDS, or --start-dir)");
  cmd->add_option("--view", a->view,
                  "Start the live view with the run: a web page and Foxglove (ws://127.0.0.1:PORT) on PORT "
                  "(default 8765); it only listens on 127.0.0.1")
      ->expected(0, 1)
      ->type_name("[PORT]")
      ->default_str("default");
  cmd->add_option("--extra", a->extra,
                  "A further process of the run, \"EXE [ARGS...]\" (EXE from the bin directory; it gets the run's "
                  "--scenario, --domain, --start-dir, --time-scale), e.g. \"formation_badactor --rate 200\"");
  return {cmd, [a]() {
    const scenario::Scenario sc = scenario::load_scenario(a->scenario, a->architecture);
    if (auto e = a->validate(sc)) throw std::invalid_argument(*e);
    // SIGINT/SIGTERM end the run in order (its processes stopped, what was
    // recorded summarised) instead of killing the launcher and orphaning them.
    runtime::install_signal_handlers();
    a->inject.insert(a->inject.begin(), sc.inject.begin(), sc.inject.end());  // the scenario's first
    const std::size_t q = sc.follower_count();
    const bool leader_host = a->host <= 0;
    std::vector<Kill> plan;
    for (const auto& spec : a->kill) plan.push_back(parse_kill(spec));
    a->clock_since_ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
            .count();
    for (const auto& spec : a->host_clock)
      if (const HostClock h = parse_host_clock(spec); a->host >= 0 && h.robot == static_cast<std::uint32_t>(a->host))
        // This launcher is on that host: it reads (and answers clock probes with) that host's clock.
        runtime::set_host_clock_error(
            {static_cast<std::int64_t>(std::llround(h.offset * 1e9)), h.drift_ppm, a->clock_since_ns});
    // --host without --start-dir: the launchers find each other over DDS.
    const bool dds_start = a->host >= 0 && a->start_dir.empty();
    const std::uint64_t digest = file_digest(a->scenario);
    // The launcher's own participants bind where its processes do (--interface).
    const std::vector<std::string> interfaces = runtime::interface_addresses(a->interfaces);
    std::unique_ptr<LaunchLink> link;
    if (dds_start)
      link = std::make_unique<LaunchLink>(LaunchLink::Options{a->domain, a->udp_only, a->discovery_server,
                                                              static_cast<std::size_t>(a->host), q + 1, a->security,
                                                              interfaces});
    if (a->run_id.empty() && leader_host) a->run_id = runtime::run_id_text(runtime::new_run_id());
    if (a->run_id.empty() && dds_start) {
      a->run_id = runtime::run_id_text(await_announcement(*link, sc.name, digest, a->domain));
    } else if (a->run_id.empty()) {
      // Another host: the run is the leader's, which its launcher writes into the shared start directory.
      std::optional<std::uint32_t> id;
      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (!(id = runtime::read_run_id(a->start_dir)) && std::chrono::steady_clock::now() < give_up &&
             !runtime::stop_requested())
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      if (!id) throw std::runtime_error("no run id from the leader's host in " + a->start_dir + "/run within 60 s");
      a->run_id = runtime::run_id_text(*id);
    }
    if (auto port = a->view_port(); port && leader_host)
      if (auto e = port_taken(*port))
        throw std::invalid_argument("--view " + std::to_string(*port) + ": " + *e +
                                    " (another view or server?); give another port: --view PORT");
    RunPlan run = plan_run(*a, sc);
    std::vector<Process>& ps = run.ps;
    std::cout << "formation run: " << sc.name << ", " << q << " follower(s), " << ps.size()
              << " processes, time scale " << a->time_scale << ", run " << a->run_id << " (DDS partition "
              << runtime::run_partition(*runtime::parse_run_id(a->run_id)) << ", domain " << a->domain << ")\n";
    for (const auto& k : plan) {
      auto p = std::find_if(ps.begin(), ps.end(), [&](const Process& x) { return x.name == k.name; });
      if (p == ps.end()) {
        // A node of a grouped process (--group, --group-leader) dies with its group.
        const auto host = std::find_if(ps.begin(), ps.end(), [&](const Process& x) {
          return std::find(x.nodes.begin(), x.nodes.end(), k.name) != x.nodes.end();
        });
        if (host != ps.end())
          throw std::invalid_argument("--kill: " + k.name + " runs inside " + host->name + " (grouped); kill " +
                                      host->name + " or run it ungrouped");
        throw std::invalid_argument("--kill: no process " + k.name + " in this run");
      }
      if (a->host >= 0 && p->robot != static_cast<std::size_t>(a->host))
        throw std::invalid_argument("--kill: " + k.name + " runs on host " + std::to_string(p->robot) +
                                    ", not on this one (--host " + std::to_string(a->host) + ")");
    }
    // Every option checked: from here on the output directory is this run's.
    std::filesystem::create_directories(a->out + "/logs");
    // The simulated robots' state (their pose outlives an executor restart): fresh for each run.
    std::filesystem::remove_all(a->out + "/robots");
    std::filesystem::create_directories(a->out + "/robots");
    // The leader's launcher empties the start directory for this run; another
    // host's processes cannot announce themselves before it does (they need
    // the leader's peers).
    const std::uint32_t run_id = *runtime::parse_run_id(a->run_id);
    if (leader_host) {
      runtime::clear_start_dir(run.start_dir);
      runtime::publish_run_id(run.start_dir, run_id);
      if (link) link->announce(run_id, sc.name, digest);
    } else if (dds_start) {
      runtime::clear_start_dir(run.start_dir);  // this host's own
    } else {
      std::filesystem::create_directories(run.start_dir);
    }
    const std::size_t processes_in_run = ps.size();
    // With --host, this launcher runs its host's share; the others' take part
    // in the handshake from their hosts.
    std::vector<std::string> remote;
    if (a->host >= 0) {
      std::vector<Process> local;
      for (auto& p : ps) {
        if (p.robot == static_cast<std::size_t>(a->host)) {
          local.push_back(p);
        } else {
          const auto names = handshake_names(p);
          remote.insert(remote.end(), names.begin(), names.end());
        }
      }
      ps = std::move(local);
      std::cout << "host " << a->host << ": " << ps.size() << " of the run's " << processes_in_run
                << " processes\n";
    }
    const double end_sim = sc.duration + 5 * sc.tc;
    const auto started = std::chrono::steady_clock::now();
    const auto udp_drops_before = udp_receive_buffer_errors();
    // Secured: one process at a time. Participants that start together
    // authenticate each other concurrently, and in Fast DDS 2.9 a pair of them
    // then sometimes never completes its PKI-DH handshake (nothing logged, no
    // datagram dropped; the two never match for the whole run).
    const double stagger = a->stagger >= 0 ? a->stagger : (a->security.empty() ? 0.0 : 0.3);
    // Secured: a process whose handshake stalled gets further chances with a
    // fresh participant, every quarter of the startup limit (StallRestarts),
    // each host's launcher for its own processes.
    const double restart_after = a->security.empty() ? 0.0 : 0.25 * run.startup;
    // Held, once restarted, for its predecessor's lease and a second (the peers'
    // lease checks): by then every peer has dropped the dead self (StallRestarts).
    // The recorder too, though its lease is runtime::kRecorderLease: it is most
    // often restarted only for waiting on another (a 31 s hold each time), and a
    // writer that still counts its dead self shows in the verdict's record check.
    const double hold = runtime::service_lease(a->announce_period) + 1.0;
    // The processes' heartbeats, for the live rates of the progress lines: a
    // participant of the launcher's, in the run, before the processes start
    // (its discovery, and secured its handshakes, go with theirs).
    LiveHealth::Options live_options;
    live_options.domain = a->domain;
    live_options.run = *runtime::parse_run_id(a->run_id);
    live_options.followers = q;
    live_options.udp_only = a->udp_only;
    live_options.interfaces = interfaces;
    live_options.discovery_server = a->discovery_server;
    // Secured, the tool identity is the leader host's: another host's launcher
    // cannot read the heartbeats (its progress lines say so).
    live_options.security = a->security;
    if (a->host > 0 && !a->security.empty()) live_options.not_read = "heartbeats secured: read on the leader's host";
    const LiveHealth live(live_options);
    for (std::size_t i = 0; i < ps.size(); ++i) {
      if (i > 0 && stagger > 0) std::this_thread::sleep_for(std::chrono::duration<double>(stagger));
      spawn(ps[i], a->out + "/logs");
    }
    bool failed = false;
    RunStart run_start;
    std::vector<runtime::ClockEstimate> clocks_at_start(q + 1);
    if (leader_host) {
      // Other hosts' processes: from the shared directory, or what their launchers say.
      RemoteReady remote_ready;
      if (link) remote_ready = [&] { return link->remote_ready(run_id); };
      run_start = start_run(ps, remote, run.start_dir, run.startup, restart_after, hold, a->out + "/logs", failed,
                            remote_ready);
      if (link && !failed && !runtime::stop_requested()) {
        // Exchanges over at least 3 s, so that each host's drift is fitted
        // (runtime::estimate_clock's 2 s) and corrected with its offset: 50
        // ppm left uncorrected is 3 ms (30 % of a 10 ms period) a minute.
        const auto wait_until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
        auto spanned = [&] {
          for (std::size_t j = 1; j <= q; ++j) {
            const auto x = link->exchanges(j);
            if (!x.empty() && x.back().t1 - x.front().t1 < 3'000'000'000LL) return false;
          }
          return true;
        };
        while (!spanned() && std::chrono::steady_clock::now() < wait_until && !runtime::stop_requested())
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        run_start.epoch_ns = wall_ns() + 300000000LL;
      }
      runtime::RunEpoch epoch{run_start.epoch_ns, {}};
      if (link && !failed && !runtime::stop_requested()) {
        const double tolerance = a->clock_tolerance > 0 ? a->clock_tolerance : 0.25 * sc.tc;
        std::vector<runtime::ClockMap> corrections(q + 1);
        for (std::size_t j = 1; j <= q; ++j) {
          const auto e = runtime::estimate_clock(link->exchanges(j));
          if (!e) {
            std::printf("clock: host %zu answered no clock probe; its clock is taken as the leader's\n", j);
            continue;
          }
          std::printf(
              "clock: host %zu is %+.3f ms off the leader (%+.1f ppm; spread %.3f ms, %zu exchanges, "
              "shortest round trip %.3f ms)\n",
              j, e->map.offset_ns * 1e-6, e->map.drift_ppm, e->spread_ns * 1e-6, e->exchanges, e->min_delay_ns * 1e-6);
          if (auto refused = check_clock_offset(j, *e, tolerance, a->clock_max_offset)) {
            link->refuse(run_id, sc.name, digest, *refused);
            std::this_thread::sleep_for(std::chrono::seconds(1));  // for the other launchers to hear it
            stop_all(ps, 2.0);
            throw std::runtime_error(*refused);
          }
          clocks_at_start[j] = *e;
          corrections[j] = e->correction();
        }
        link->start(run_id, sc.name, digest, run_start.epoch_ns, corrections);
      }
      if (!runtime::stop_requested()) {
        runtime::publish_epoch(run.start_dir, epoch);
      } else if (link) {
        // Interrupted before the start: the other hosts' launchers stop theirs now, not at their start-up limit.
        link->refuse(run_id, sc.name, digest, "its launcher was interrupted (SIGINT or SIGTERM) before the start");
        std::this_thread::sleep_for(std::chrono::seconds(1));  // for the other launchers to hear it
      }
    } else {
      // From the shared directory, or the leader's announcement (then this
      // host's processes get its clock's correction with the epoch).
      std::vector<std::string> announced;
      auto next_announce = std::chrono::steady_clock::now();
      EpochSource leader_epoch = [&]() -> std::optional<runtime::RunEpoch> {
        if (!link) return runtime::read_epoch(run.start_dir);
        // Its processes' readiness, when it changes and every second.
        auto ready = runtime::ready_nodes(run.start_dir);
        std::sort(ready.begin(), ready.end());
        if (ready != announced || std::chrono::steady_clock::now() > next_announce) {
          link->announce(run_id, sc.name, digest, ready);
          announced = ready;
          next_announce = std::chrono::steady_clock::now() + std::chrono::seconds(1);
        }
        const auto anns = link->announcements();
        const auto it = anns.find(run_id);
        if (it == anns.end()) return std::nullopt;
        if (!it->second.refused.empty())
          throw std::runtime_error("the leader's host refused the run: " + it->second.refused);
        if (it->second.epoch_ns == 0) return std::nullopt;
        runtime::RunEpoch e{it->second.epoch_ns, {}};
        if (static_cast<std::size_t>(a->host) < it->second.clocks.size()) e.correction = it->second.clocks[a->host];
        return e;
      };
      std::optional<runtime::RunEpoch> e;
      try {
        const std::function<bool()> leader_here = [&] {
          if (link) return link->announcements().count(run_id) > 0;
          const auto id = runtime::read_run_id(run.start_dir);
          return id && *id == run_id;
        };
        e = await_leader_start(ps, leader_epoch, leader_here, end_sim / a->time_scale + 15.0, run.startup + 30.0,
                               run.start_dir, restart_after, hold, a->out + "/logs", failed);
      } catch (const std::runtime_error&) {
        stop_all(ps, 2.0);
        throw;
      }
      if (e) {
        run_start.epoch_ns = e->epoch_ns;
        if (link) {
          // This launcher times the run (kills, its end) on the run's clock too.
          runtime::set_clock_correction(e->correction);
          runtime::publish_epoch(run.start_dir, *e);
        }
        std::cout << "host " << a->host << ": the leader started the run\n";
      } else if (!failed && !runtime::stop_requested()) {
        stop_all(ps, 2.0);
        throw std::runtime_error("no run start from the leader's host " +
                                 (link ? std::string("over DDS (domain ") + std::to_string(a->domain) + ")"
                                       : "in " + run.start_dir + "/epoch") +
                                 " within " + std::to_string(static_cast<int>(run.startup + 30.0)) + " s");
      }
    }
    if (runtime::stop_requested()) {
      stop_all(ps, 2.0);
      if (leader_host) std::filesystem::remove(run.start_dir + "/run");
      std::cout << "formation run: interrupted (SIGINT or SIGTERM) before the run's start; its processes are "
                   "stopped (logs in "
                << a->out << "/logs)\n";
      return kInterruptedExit;
    }
    const std::int64_t epoch = run_start.epoch_ns;

    const RunEnd end = supervise(ps, plan, *a, sc, epoch, failed, live);
    stop_all(ps, 2.0);
    // Over: another host's launcher must not take this run's id for its next run.
    if (leader_host) std::filesystem::remove(run.start_dir + "/run");
    // From the epoch to the last process's end: longer than the scenario's
    // duration when the processes could not keep up (CPU per run-second is over
    // this); processes stopped stuck in their teardown end it at the last exit.
    const double run_wall = ((end.hung_after_end.empty() ? wall_ns() : end.last_exit_ns) - epoch) * 1e-9;
    const auto udp_drops_after = udp_receive_buffer_errors();
    if (end.failed && !end.interrupted_at)
      throw std::runtime_error("a process failed; the run is incomplete (logs in " + a->out + "/logs)");
    if (!leader_host) {
      // The record and the run's outputs are the leader's host's; this host's
      // own processes' costs stay here (host.json).
      nlohmann::json host;
      host["host"] = a->host;
      host["run_id"] = a->run_id;
      host["resources"] = resources_of(ps, end.interrupted_at.value_or(sc.duration) / a->time_scale);
      host["interrupted_at"] = end.interrupted_at ? nlohmann::json(*end.interrupted_at) : nlohmann::json();
      std::ofstream file(a->out + "/host.json");
      file << host.dump(1) << "\n";
      if (!file) std::cerr << "host " << a->host << ": could not write " << a->out << "/host.json\n";
      std::cout << "host " << a->host << ": its processes " << (end.interrupted_at ? "stopped" : "finished")
                << " (their resources: " << a->out << "/host.json)\n";
      runtime::exit_within(kTeardownSeconds, end.interrupted_at ? kInterruptedExit : 0, "formation run");
      return end.interrupted_at ? kInterruptedExit : 0;
    }
    std::optional<std::uint64_t> udp_drops;
    if (udp_drops_before && udp_drops_after) udp_drops = *udp_drops_after - *udp_drops_before;
    const nlohmann::json clocks = link ? clock_report(*link, clocks_at_start) : nlohmann::json();
    const int code = write_outputs(*a, sc, ps, processes_in_run, run_start, end, run_wall, udp_drops, started, clocks);
    // The outputs are written: the launcher's own participants must not keep it
    // from exiting (docs/security.md, the teardown deadline).
    runtime::exit_within(kTeardownSeconds, code, "formation run");
    return code;
  }};
}

}  // namespace formation::cli
