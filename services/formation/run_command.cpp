// formation run SCENARIO --out DIR [--time-scale X]: the paper's system as
// separate processes (recorder, estimator/controller, one vision service and one
// executor per robot), then the same outputs as `formation sim`, built from the
// run record.

#include <fcntl.h>
#include <sched.h>
#include <cerrno>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <iterator>
#include <sstream>
#include <thread>

#include "commands.h"
#include "formation/core/model.h"
#include "formation/netem/netem.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"
#ifdef FORMATION_HAS_TRANSPORT
#include "formation/transport/transport.h"
#endif
#include "record.pb.h"

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

struct Process {
  std::string name;
  std::vector<std::string> argv;
  pid_t pid = -1;
  rusage usage{};  ///< the OS's accounting of the finished process (CPU, peak RSS)
  int status = 0;
  bool exited = false;
  bool killed_by_plan = false;  ///< a --kill of the fault plan: its exit is expected
  int starts = 0;
  std::optional<double> rss_start, rss_end;  ///< [MiB] sampled once the run has settled, and last
  std::optional<double> cpu_at_epoch;        ///< [s] CPU time used before the run (start-up, discovery)
  bool handshake = true;  ///< takes part in the start handshake (the services do; extras may not)
  bool daemon = false;    ///< runs until stopped (the discovery server): the run ends without it
  bool reported = false;  ///< its abnormal exit has been reported
  std::size_t robot = 0;  ///< the robot (host) it runs on: 0 the leader
  /// The nodes it hosts, by handshake name, when not just itself (formation_group).
  std::vector<std::string> nodes;
  /// > 0: runs SCHED_FIFO at this priority once its discovery is done
  /// (--realtime: the control path; the process switches itself).
  int rt_priority = 0;
  std::int64_t spawned_ns = 0;  ///< wall clock of its last start
  bool rt_warned = false;       ///< it was not SCHED_FIFO in the run (said once)
  bool rt_done = false;         ///< seen SCHED_FIFO in the run
};

/// --kill NAME@T[+R]: SIGKILL process NAME at simulated time T; restart it R s later.
struct Kill {
  std::string name;
  double at = 0.0;
  std::optional<double> restart_after;
  bool killed = false, restarted = false;
};

Kill parse_kill(const std::string& spec) {
  Kill k;
  const auto at = spec.find('@');
  if (at == std::string::npos || at == 0)
    throw std::invalid_argument("--kill must be NAME@T[+R] (got " + spec + ")");
  k.name = spec.substr(0, at);
  std::string rest = spec.substr(at + 1);
  try {
    const auto plus = rest.find('+');
    k.at = std::stod(rest.substr(0, plus));
    if (plus != std::string::npos) k.restart_after = std::stod(rest.substr(plus + 1));
  } catch (const std::exception&) {
    throw std::invalid_argument("--kill " + spec + ": T and R must be simulated seconds");
  }
  if (!(k.at >= 0.0) || (k.restart_after && !(*k.restart_after > 0.0)))
    throw std::invalid_argument("--kill " + spec + ": T must be >= 0 and R > 0");
  return k;
}

std::int64_t wall_ns() { return runtime::SimClock::wall_ns(); }

void spawn(Process& p, const std::string& log_dir) {
  const std::string log = log_dir + "/" + p.name + (p.starts > 0 ? ".restart" + std::to_string(p.starts) : "") + ".log";
  ++p.starts;
  p.exited = false;
  p.spawned_ns = wall_ns();
  p.pid = ::fork();
  if (p.pid < 0) throw std::runtime_error("fork failed for " + p.name);
  if (p.pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    std::vector<char*> args;
    for (auto& a : p.argv) args.push_back(a.data());
    args.push_back(nullptr);
    ::execvp(args[0], args.data());  // a launch prefix (ip netns exec ...) is found on PATH
    std::perror("execvp");
    ::_exit(127);
  }
}

bool poll(Process& p) {
  if (p.exited) return false;
  if (::wait4(p.pid, &p.status, WNOHANG, &p.usage) == p.pid) p.exited = true;
  return !p.exited;
}

/// CPU time (user + system) a running process has used so far [s] (/proc/PID/stat), if readable.
std::optional<double> cpu_seconds(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const auto close = stat.rfind(')');  // the command name may hold spaces
  if (close == std::string::npos) return std::nullopt;
  std::istringstream rest(stat.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {  // fields 14 and 15: utime, stime [clock ticks]
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  if (!rest) return std::nullopt;
  return (utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

/// Resident memory of a running process [MiB] (/proc/PID/status VmRSS), if readable.
std::optional<double> resident_mib(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // "VmRSS:   1234 kB"
  return std::nullopt;
}

/// The kernel's count of UDP datagrams dropped for a full socket receive
/// buffer (/proc/net/snmp, Udp RcvbufErrors; host-wide), if readable.
std::optional<std::uint64_t> udp_receive_buffer_errors() {
  std::ifstream f("/proc/net/snmp");
  std::string names, values;
  while (std::getline(f, names) && std::getline(f, values)) {
    if (names.rfind("Udp:", 0) != 0) continue;
    std::istringstream n(names), v(values);
    std::string name, value;
    while (n >> name && v >> value)
      if (name == "RcvbufErrors") return std::stoull(value);
  }
  return std::nullopt;
}

/// A process's missed deadlines in each quarter of the run, from its heartbeats
/// (cumulative counts; a restarted process's count starts again from 0).
std::vector<std::uint64_t> missed_by_quarter(const std::vector<std::pair<double, std::uint64_t>>& series,
                                             double duration) {
  std::vector<std::uint64_t> out(4, 0);
  std::uint64_t prev = 0;
  for (const auto& [t, n] : series) {
    const auto q = static_cast<std::size_t>(std::clamp(t / duration * 4.0, 0.0, 3.0));
    out[q] += n >= prev ? n - prev : n;
    prev = n;
  }
  return out;
}

void stop_all(std::vector<Process>& ps, double grace_s) {
  for (int sig : {SIGINT, SIGTERM, SIGKILL}) {
    bool any = false;
    for (auto& p : ps)
      if (poll(p)) {
        ::kill(p.pid, sig);
        any = true;
      }
    if (!any) return;
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(grace_s);
    while (std::chrono::steady_clock::now() < until) {
      bool alive = false;
      for (auto& p : ps) alive |= poll(p);
      if (!alive) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  for (auto& p : ps)
    if (!p.exited) ::wait4(p.pid, &p.status, 0, &p.usage);
}

/// CPU and peak memory of each finished process, from the OS (wait4), printed
/// and as summary.json's "resources"; `run_wall` [s] the run's wall duration.
nlohmann::json resources_of(const std::vector<Process>& ps, double run_wall) {
  nlohmann::json resources = nlohmann::json::object();
  std::cout << "processes: CPU [s] (share of one core over the run; start-up included), peak RSS [MiB]\n";
  for (const auto& p : ps) {
    const double cpu = p.usage.ru_utime.tv_sec + p.usage.ru_utime.tv_usec * 1e-6 + p.usage.ru_stime.tv_sec +
                       p.usage.ru_stime.tv_usec * 1e-6;
    const double rss = p.usage.ru_maxrss / 1024.0;
    // Involuntary context switches: the process was runnable but preempted
    // (CPU contention); voluntary ones are its waits (sleeps, DDS reads).
    resources[p.name] = {{"cpu_seconds", cpu},
                         {"peak_rss_mib", rss},
                         {"involuntary_switches", p.usage.ru_nivcsw},
                         {"voluntary_switches", p.usage.ru_nvcsw}};
    if (p.cpu_at_epoch) resources[p.name]["cpu_seconds_in_run"] = cpu - *p.cpu_at_epoch;
    if (p.rss_start) resources[p.name]["rss_start_mib"] = *p.rss_start;
    if (p.rss_end) resources[p.name]["rss_end_mib"] = *p.rss_end;
    std::printf("  %-12s %6.2f s (%4.1f%%)  %6.1f MiB", p.name.c_str(), cpu, 100.0 * cpu / run_wall, rss);
    if (p.rss_start && p.rss_end) std::printf("  (resident %.1f -> %.1f MiB)", *p.rss_start, *p.rss_end);
    std::printf("\n");
  }
  return resources;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, std::floor(q * (v.size() - 1) + 0.5)))];
}

}  // namespace

/// Rebuilds states rows and latency figures from a record file.
struct RecordAnalysis {
  std::vector<sim::StepRow> rows;
  nlohmann::json latency;  ///< per topic: p50/p99 [ms] from source stamp to the recorder
  nlohmann::json hops;     ///< per hop of the control loop: p50/p99 [ms] between the stamps of one step
  std::map<std::string, std::uint64_t> counts;
  std::map<std::string, std::map<std::uint32_t, std::uint64_t>> by_source;  ///< topic -> source -> samples
  std::map<std::string, std::map<std::uint32_t, std::vector<std::uint64_t>>> seqs;  ///< topic -> source -> seq
  std::map<std::string, pb::HealthRec> health;  ///< each process's last heartbeat, by name
  /// Each process's missed deadlines over time: (sim time [s], cumulative count), in arrival order.
  std::map<std::string, std::vector<std::pair<double, std::uint64_t>>> missed;
  std::map<std::pair<uint32_t, long>, core::Pose> poses;  ///< true poses by (robot, step)
};

/// DIR/poses.csv: every robot's true pose at every recorded step (robot 0 the leader).
void write_poses_csv(const std::string& path, const std::map<std::pair<uint32_t, long>, core::Pose>& poses, double tc) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << "robot,t,x,y,theta\n";
  char line[160];
  for (const auto& [key, p] : poses) {
    std::snprintf(line, sizeof line, "%u,%.4f,%.6f,%.6f,%.6f\n", key.first, key.second * tc, p.x, p.y, p.theta);
    out << line;
  }
}

/// "executor2", "vision0", "estimator", ... from a health node id (role * 1000 + robot).
std::string node_name(std::uint32_t node) {
  static const char* roles[] = {"node", "executor", "vision", "estimator", "recorder", "tool"};
  const std::uint32_t role = node / 1000, robot = node % 1000;
  const std::string name = role < 6 ? roles[role] : "node";
  return role == 3 || role == 4 ? name : name + std::to_string(role < 6 ? robot : node);
}

/// time_scale: the run's simulated seconds per wall second (for the nominal capture instants).
RecordAnalysis analyse_record(const std::string& path, const scenario::Scenario& sc, double time_scale) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open record");
  google::protobuf::io::IstreamInputStream stream(&in);
  RecordAnalysis a;
  auto& poses = a.poses;  // (robot, step)
  std::vector<pb::EstimateRec> estimates;
  std::map<std::string, std::vector<double>> lat;
  // Source stamps [ns] per (robot, step): the pose, the camera frame, the command.
  std::map<std::pair<uint32_t, long>, std::int64_t> pose_ns, frame_ns, command_ns;
  // Per (robot, step) of a pose: the command it results from, and that command's arrival [ns].
  std::map<std::pair<uint32_t, long>, std::pair<std::int64_t, std::int64_t>> applied;
  std::int64_t epoch_ns = 0;
  auto step_of = [&](double sim_time) { return std::isfinite(sim_time) ? std::lround(sim_time / sc.tc) : -1L; };
  pb::RecordEntry e;
  bool clean_eof = false;
  // ParseDelimited merges into the message: clear it, or proto3's unwritten zeros
  // (robot 0, the leader) would keep the previous entry's values.
  while ((e.Clear(), google::protobuf::util::ParseDelimitedFromZeroCopyStream(&e, &stream, &clean_eof))) {
    auto note = [&](const char* topic, const pb::Stamp& s) {
      ++a.counts[topic];
      ++a.by_source[topic][s.source()];
      a.seqs[topic][s.source()].push_back(s.seq());
      lat[topic].push_back((e.receive_ns() - static_cast<std::int64_t>(s.stamp_ns())) * 1e-6);
    };
    switch (e.kind_case()) {
      case pb::RecordEntry::kPose:
        note("pose", e.pose().stamp());
        // Only the robot's executor, with a sane pose and time (fault tests put others on the wire).
        if (e.pose().stamp().source() != e.pose().robot() ||
            !core::is_plausible({e.pose().x(), e.pose().y(), e.pose().theta()}) ||
            !(std::abs(e.pose().stamp().sim_time()) <= sc.duration + 1.0))
          break;
        poses[{e.pose().robot(), std::lround(e.pose().stamp().sim_time() / sc.tc)}] =
            core::Pose{e.pose().x(), e.pose().y(), e.pose().theta()};
        pose_ns[{e.pose().robot(), step_of(e.pose().stamp().sim_time())}] = e.pose().stamp().stamp_ns();
        if (e.pose().applied_command_ns() != 0)
          applied[{e.pose().robot(), step_of(e.pose().stamp().sim_time())}] = {
              static_cast<std::int64_t>(e.pose().applied_command_ns()),
              static_cast<std::int64_t>(e.pose().command_arrival_ns())};
        break;
      case pb::RecordEntry::kObservations:
        note("observations", e.observations().stamp());
        if (e.observations().stamp().source() == e.observations().robot())
          frame_ns.emplace(std::make_pair(e.observations().robot(), step_of(e.observations().capture_time())),
                           e.observations().stamp().stamp_ns());
        break;
      case pb::RecordEntry::kCommand:
        note("command", e.command().stamp());
        if (e.command().stamp().source() == 0)
          command_ns.emplace(std::make_pair(e.command().robot(), step_of(e.command().stamp().sim_time())),
                             e.command().stamp().stamp_ns());
        break;
      case pb::RecordEntry::kLeaderInput: note("leader_input", e.leader_input().stamp()); break;
      case pb::RecordEntry::kEstimate:
        note("estimate", e.estimate().stamp());
        if (e.estimate().stamp().source() == 0) estimates.push_back(e.estimate());  // the estimator's
        break;
      case pb::RecordEntry::kSetpoint: note("setpoint", e.setpoint().stamp()); break;
      case pb::RecordEntry::kStart: epoch_ns = e.start().epoch_ns(); break;
      case pb::RecordEntry::kHealth: {
        note("health", e.health().stamp());
        pb::HealthRec& h = a.health[node_name(e.health().node())];
        if (e.health().stamp().stamp_ns() >= h.stamp().stamp_ns()) h = e.health();  // the newest (seq restarts with a process)
        a.missed[node_name(e.health().node())].emplace_back(e.health().stamp().sim_time(),
                                                            e.health().missed_deadlines());
        break;
      }
      default: break;
    }
  }
  if (!clean_eof) std::cerr << "warning: " << path << " ends with a truncated entry (ignored)\n";
  for (const auto& est : estimates) {
    const long step = std::lround(est.stamp().sim_time() / sc.tc);
    auto l = poses.find({0, step}), f = poses.find({est.follower(), step});
    if (l == poses.end() || f == poses.end()) continue;
    sim::StepRow r;
    r.trial = 0;  // one run: the first trial (0-based; trial 1 in states.csv)
    r.step = static_cast<std::size_t>(step);
    r.t = step * sc.tc;
    r.follower = static_cast<int>(est.follower());
    r.leader = l->second;
    r.follower_pose = f->second;
    r.truth = core::relative_state(r.leader, r.follower_pose, sc.d);
    r.estimate = core::State(est.rho(), est.psi(), est.beta());
    r.det_j = est.det_j();
    r.nees = est.nees();
    r.omega_l = est.leader_omega();
    r.desired = core::Setpoint(est.rho_des(), est.psi_des());
    a.rows.push_back(r);
  }
  std::sort(a.rows.begin(), a.rows.end(), [](const sim::StepRow& x, const sim::StepRow& y) {
    return x.step != y.step ? x.step < y.step : x.follower < y.follower;
  });
  for (auto& [topic, v] : lat)
    a.latency[topic] = {{"p50_ms", percentile(v, 0.5)}, {"p99_ms", percentile(v, 0.99)}, {"samples", v.size()}};
  // Hops of step k: robot j's pose -> camera j's frame (the camera waits for
  // every pose it draws); the later of the leader's and follower j's frames ->
  // follower j's command (the estimator's wait, EKF and controller); pose ->
  // command, the loop up to the executor.
  std::map<std::string, std::vector<double>> hop;
  for (const auto& [key, f] : frame_ns) {
    auto p = pose_ns.find(key);
    if (p != pose_ns.end()) hop["pose_to_frame"].push_back((f - p->second) * 1e-6);
  }
  for (const auto& [key, c] : command_ns) {
    if (key.first == 0) continue;  // the leader's command does not wait for frames
    auto fl = frame_ns.find({0, key.second}), ff = frame_ns.find(key);
    if (fl != frame_ns.end() && ff != frame_ns.end())
      hop["frame_to_command"].push_back((c - std::max(fl->second, ff->second)) * 1e-6);
    auto p = pose_ns.find(key);
    if (p != pose_ns.end()) hop["pose_to_command"].push_back((c - p->second) * 1e-6);
  }
  // End to end, frame k to its command applied (ideal actuation: at the end of
  // period k, when pose k+1 is published), split into the parts: the nominal
  // capture instant t_k -> the frames out (camera) -> command (estimator) ->
  // arrival at the executor (transport) -> applied (the hold until the
  // period's end: a sampling delay, not a cost).
  const double ns_per_sim_s = 1e9 / time_scale;
  for (const auto& [key, c] : command_ns) {
    if (key.first == 0 || epoch_ns == 0) continue;
    auto fl = frame_ns.find({0, key.second}), ff = frame_ns.find(key);
    auto ap = applied.find({key.first, key.second + 1});
    auto pp = pose_ns.find({key.first, key.second + 1});
    if (fl == frame_ns.end() || ff == frame_ns.end() || ap == applied.end() || pp == pose_ns.end() ||
        ap->second.first != c)
      continue;  // late, or another command applied
    const double t_k = static_cast<double>(epoch_ns) + key.second * sc.tc * ns_per_sim_s;
    const double frames = static_cast<double>(std::max(fl->second, ff->second));
    hop["e2e_capture_to_frames"].push_back((frames - t_k) * 1e-6);
    hop["e2e_command_to_executor"].push_back((ap->second.second - c) * 1e-6);
    hop["e2e_hold_until_applied"].push_back((pp->second - ap->second.second) * 1e-6);
    hop["e2e_capture_to_applied"].push_back((pp->second - t_k) * 1e-6);
    hop["e2e_frames_to_arrival"].push_back((ap->second.second - frames) * 1e-6);
  }
  for (auto& [name, v] : hop)
    a.hops[name] = {{"p50_ms", percentile(v, 0.5)}, {"p99_ms", percentile(v, 0.99)}, {"samples", v.size()}};
  return a;
}

struct RunStart {
  std::int64_t epoch_ns = 0;
  double discovery_seconds = 0.0;    ///< until every process had matched its peers (or the limit)
  std::vector<std::string> missing;  ///< processes that had not when the run started
};

/// The names under which a process announces itself in the start handshake:
/// its nodes' (formation_group), or its own; none if it takes no part.
std::vector<std::string> handshake_names(const Process& p) {
  if (!p.handshake) return {};
  return p.nodes.empty() ? std::vector<std::string>{p.name} : p.nodes;
}

/// Before the run: sets `failed` (once, with the reason on stderr) when one of
/// ps has exited; returns failed.
bool exited_before_run(std::vector<Process>& ps, const std::string& logs, bool& failed) {
  for (auto& p : ps)
    if (!poll(p) && !failed) {
      std::cerr << "formation run: " << p.name << " exited before the run (see " << logs << "/" << p.name
                << ".log)\n";
      failed = true;
    }
  return failed;
}

/// The leader's launcher's side of the start handshake (runtime::await_discovery):
/// waits until every process, its own (`ps`) and other hosts' (`remote`), has
/// announced it matched its peers (extras do not take part), at most `limit`
/// wall seconds, then sets the epoch 0.3 s ahead. One of its own processes
/// failing meanwhile sets `failed`. With `restart_after` > 0, its own
/// processes not matched by then are restarted (a new participant: new
/// discovery and authentication with every peer), and again every
/// restart_after while some are not, up to kMaxRestartRounds times.
RunStart start_run(std::vector<Process>& ps, const std::vector<std::string>& remote, const std::string& dir,
                   double limit, double restart_after, const std::string& logs, bool& failed) {
  std::vector<std::string> expected = remote;
  for (const auto& p : ps) {
    const auto names = handshake_names(p);
    expected.insert(expected.end(), names.begin(), names.end());
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  std::vector<std::string> missing = expected;
  constexpr int kMaxRestartRounds = 3;
  int rounds = 0;
  while (!missing.empty() && elapsed() < limit && !runtime::stop_requested()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const auto ready = runtime::ready_nodes(dir);
    missing.clear();
    for (const auto& n : expected)
      if (std::find(ready.begin(), ready.end(), n) == ready.end()) missing.push_back(n);
    if (restart_after > 0 && rounds < kMaxRestartRounds && elapsed() > (rounds + 1) * restart_after &&
        !missing.empty()) {
      ++rounds;
      for (auto& p : ps) {
        const auto names = handshake_names(p);
        if (std::none_of(names.begin(), names.end(), [&](const std::string& n) {
              return std::find(missing.begin(), missing.end(), n) != missing.end();
            }))
          continue;
        std::printf("discovery: %s has not matched its peers after %.1f s; restarting it (round %d of %d)\n",
                    p.name.c_str(), elapsed(), rounds, kMaxRestartRounds);
        ::kill(p.pid, SIGKILL);
        while (poll(p)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
        spawn(p, logs);
      }
      continue;
    }
    if (exited_before_run(ps, logs, failed)) break;
  }
  if (missing.empty()) {
    std::printf("discovery: all %zu processes matched their peers in %.2f s\n", expected.size(), elapsed());
  } else {
    std::string names;
    for (const auto& n : missing) names += " " + n;
    std::printf("discovery: starting after %.1f s without%s (they join late)\n", elapsed(), names.c_str());
  }
  RunStart start{wall_ns() + 300000000LL, elapsed(), missing};
  runtime::publish_epoch(dir, start.epoch_ns);
  return start;
}

/// Another host's launcher (--host j > 0): the leader's launcher sets the
/// run's start in the shared start directory; waits for it at most `limit`
/// wall seconds. A start directory left from an earlier, finished run (its
/// epoch over `run_wall` seconds ago) is not this run's: it waits for the
/// leader to clear it. A process of its own failing meanwhile sets `failed`.
std::optional<std::int64_t> await_leader_start(std::vector<Process>& ps, const std::string& dir, double run_wall,
                                               double limit, const std::string& logs, bool& failed) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < limit &&
         !runtime::stop_requested()) {
    if (auto e = runtime::read_epoch(dir); e && wall_ns() < *e + static_cast<std::int64_t>(run_wall * 1e9))
      return e;
    if (exited_before_run(ps, logs, failed)) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return std::nullopt;
}

/// The words of a --launch-prefix template for a process on robot `robot`.
std::vector<std::string> launch_prefix(const std::string& tmpl, std::size_t robot) {
  std::istringstream words(tmpl);
  std::vector<std::string> out;
  for (std::string w; words >> w;) {
    for (auto at = w.find("{robot}"); at != std::string::npos; at = w.find("{robot}"))
      w.replace(at, 7, std::to_string(robot));
    out.push_back(w);
  }
  return out;
}

Command add_run_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run a scenario as separate processes over Fast DDS");
  struct Args {
    std::string scenario, out = "out/run", vision = "geometric", profiles, actuation = "ideal";
    double time_scale = 1.0, startup = 0.0, stagger = -1.0;
    int domain = 0;
    bool udp_only = false;
    std::vector<std::string> extra, inject, kill;
    bool delay_aware = false;
    bool applied_inputs = true;
    std::string launch_prefix;
    std::string discovery_server;
    std::string security;
    std::uint64_t inject_seed = 1;
    std::uint32_t socket_buffer = 4u << 20;
    double announce_period = 0.0;  ///< every process's discovery announcement period [s]; 0: auto
    int host = -1;  ///< -1: every host's processes; j: only robot j's (one launcher per host)
    int group = 0;  ///< > 0: followers' cameras and executors in processes of this many robots
    int realtime = 0;  ///< > 0: the control path's processes run SCHED_FIFO at this priority
    std::string record = "reliable";  ///< the recorder's control-stream readers: reliable | best-effort
    std::string start_dir;
  };
  auto a = std::make_shared<Args>();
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
  cmd->add_option("--profiles", a->profiles, "Fast DDS XML profiles file");
  cmd->add_option("--socket-buffer", a->socket_buffer,
                  "Every process's UDP socket send/receive buffer [bytes]; 0: the OS default")
      ->capture_default_str();
  cmd->add_option("--announce-period", a->announce_period,
                  "Every process's discovery announcement period after its start-up burst [s, wall]: N "
                  "participants on a host exchange N (N - 1) / period announcements a second; 0 (default): "
                  "N (N - 1) / 1600 for the run's N participants, at least 0.25 s (up to 20), at most 10 s")
      ->capture_default_str();
  cmd->add_option("--inject", a->inject,
                  "Link fault on the robots' links, LINK[:robot=N|follower=N][:delay=T][:jitter=T][:dist=D][:drop=P]"
                  "[:reorder], applied where the link is received (the recorder sees the links as they are)");
  cmd->add_option("--inject-seed", a->inject_seed, "Seed of the link faults")->capture_default_str();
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
                  "starts the run when every host's processes have matched and writes the outputs; every host "
                  "needs the same --start-dir")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--group", a->group,
                  "Grouped mode: the followers' cameras and executors in processes of N robots each "
                  "(formation_group: one participant per group, each robot its own writers and readers), "
                  "for large q on few cores")
      ->check(CLI::PositiveNumber);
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
                  "(a volume)");
  cmd->add_option("--extra", a->extra,
                  "A further process of the run, \"EXE [ARGS...]\" (EXE from the bin directory; it gets the run's "
                  "--scenario, --domain, --start-dir, --time-scale), e.g. \"formation_badactor --rate 200\"");
  return {cmd, [a]() {
    if (!(a->time_scale > 0.0) || a->time_scale > 1000.0)
      throw std::invalid_argument("--time-scale must be in (0, 1000] (got " + std::to_string(a->time_scale) + ")");
    if (a->vision != "geometric" && a->vision != "render")
      throw std::invalid_argument("--vision must be geometric or render (got " + a->vision + ")");
    if (a->announce_period != 0.0)
      if (auto e = runtime::check_announce_period(a->announce_period)) throw std::invalid_argument(*e);
    for (const auto& spec : a->inject) netem::parse_link_fault(spec);  // named errors before any process starts
    const scenario::Scenario sc = scenario::load_scenario(a->scenario);
#ifdef FORMATION_HAS_TRANSPORT
    if (!a->discovery_server.empty())
      if (auto e = transport::check_discovery_server(a->discovery_server)) throw std::invalid_argument(*e);
    if (!a->profiles.empty())
      if (auto e = transport::check_profiles_file(a->profiles)) throw std::invalid_argument("--profiles: " + *e);
    if (a->realtime != 0)
      if (auto e = runtime::realtime_refused(a->realtime)) throw std::invalid_argument(*e);
    if (!a->security.empty())
      if (auto e = transport::check_security_dir(a->security, static_cast<std::uint32_t>(sc.follower_count())))
        throw std::invalid_argument(*e);
#endif
    a->inject.insert(a->inject.begin(), sc.inject.begin(), sc.inject.end());  // the scenario's first
    const std::size_t q = sc.follower_count();
    if (a->host > static_cast<int>(q))
      throw std::invalid_argument("--host " + std::to_string(a->host) + ": the scenario has robots 0.." +
                                  std::to_string(q));
    if (a->group > 0 && a->host >= 0)
      throw std::invalid_argument("--group hosts several robots in one process; --host runs one robot's");
    if (a->group > 0 && !a->security.empty())
      throw std::invalid_argument("--group: DDS Security identities are per robot; run secured robots ungrouped");
    if (a->host >= 0 && a->start_dir.empty())
      throw std::invalid_argument("--host needs --start-dir, a directory every host's launcher shares");
    const bool leader_host = a->host <= 0;
    std::vector<Kill> plan;
    for (const auto& spec : a->kill) plan.push_back(parse_kill(spec));
    std::filesystem::create_directories(a->out + "/logs");
    // The simulated robots' state (their pose outlives an executor restart): fresh for each run.
    std::filesystem::remove_all(a->out + "/robots");
    std::filesystem::create_directories(a->out + "/robots");
    const std::string bin = executable_dir();
    // Secured, room for restart rounds (start_run): a stalled handshake was seen to stall again once.
    const double startup = a->startup > 0 ? a->startup : (10.0 + 0.5 * q) * (a->security.empty() ? 1.0 : 2.0);
    // Start handshake: each process announces it has matched its peers; the
    // epoch is set once all have (or at the startup limit), so a loaded machine
    // that starts its processes slowly still starts the run with everyone.
    const std::string start_dir = a->start_dir.empty() ? a->out + "/start" : a->start_dir;
    // The leader's launcher empties it for this run; another host's processes
    // cannot announce themselves before it does (they need the leader's peers).
    if (leader_host) runtime::clear_start_dir(start_dir);
    else std::filesystem::create_directories(start_dir);
    std::vector<std::string> common = {"--scenario", a->scenario, "--domain", std::to_string(a->domain),
                                       "--start-dir", start_dir, "--time-scale",
                                       std::to_string(a->time_scale), "--recorder"};
    if (a->udp_only) common.push_back("--udp-only");
    common.insert(common.end(), {"--socket-buffer", std::to_string(a->socket_buffer)});
    if (a->announce_period == 0.0) {
      // Every process of the run, whichever host: the estimator, the recorder,
      // the extras, and each robot's camera and executor (or a group's one).
      const std::size_t g = static_cast<std::size_t>(std::max(0, a->group));
      const std::size_t robots = g > 0 ? 2 + (q + g - 1) / g : 2 * (q + 1);
      a->announce_period = runtime::auto_announce_period(2 + a->extra.size() + robots);
    }
    common.insert(common.end(), {"--announce-period", std::to_string(a->announce_period)});
    if (!a->profiles.empty()) common.insert(common.end(), {"--profiles", a->profiles});
    if (!a->security.empty()) common.insert(common.end(), {"--security", a->security});
    std::vector<std::string> faults;
    for (const auto& spec : a->inject) faults.insert(faults.end(), {"--inject", spec});
    if (!a->inject.empty()) faults.insert(faults.end(), {"--inject-seed", std::to_string(a->inject_seed)});
    std::vector<Process> ps;
    if (!a->discovery_server.empty()) {
      // The server first, on the leader's host; every process is its client.
      const std::string first = a->discovery_server.substr(0, a->discovery_server.find(';'));
      const auto colon = first.rfind(':');
      if (colon == std::string::npos) throw std::invalid_argument("--discovery-server must be IP:PORT (got " + first + ")");
      Process server;
      server.name = "discovery";
      server.argv = launch_prefix(a->launch_prefix, 0);
      server.argv.insert(server.argv.end(), {"fast-discovery-server", "-i", "0", "-l", first.substr(0, colon), "-p",
                                             first.substr(colon + 1)});
      server.handshake = false;
      server.daemon = true;
      server.robot = 0;
      ps.push_back(server);
      common.insert(common.end(), {"--discovery-server", a->discovery_server});
    }
    // The robot a process runs on (its host): robot 0, the leader, hosts the
    // estimator/controller, the recorder and any extra process.
    auto add = [&](const std::string& name, const std::string& exe, std::vector<std::string> extra,
                   std::size_t robot = 0) {
      Process p;
      p.name = name;
      p.robot = robot;
      p.argv = launch_prefix(a->launch_prefix, robot);
      p.argv.push_back(bin + "/" + exe);
      p.argv.insert(p.argv.end(), common.begin(), common.end());
      p.argv.insert(p.argv.end(), extra.begin(), extra.end());
      p.rt_priority = a->realtime;
      ps.push_back(p);
    };
    auto with_faults = [&](std::vector<std::string> v) {
      v.insert(v.end(), faults.begin(), faults.end());
      return v;
    };
    add("estimator", "formation_estimator", with_faults({"--estimator", runtime::estimator_name(a->delay_aware), "--inputs", runtime::inputs_name(a->applied_inputs)}));
    for (std::size_t j = 0; j <= q; ++j) {
      if (a->group > 0 && j > 0) {
        if ((j - 1) % static_cast<std::size_t>(a->group) != 0) continue;
        const std::size_t last = std::min(q, j + static_cast<std::size_t>(a->group) - 1);
        const std::string range = std::to_string(j) + "-" + std::to_string(last);
        add("group" + range, "formation_group",
            with_faults({"--robots", range, "--source", a->vision, "--actuation", a->actuation,
                         "--robot-state-dir", a->out + "/robots"}),
            j);
        for (std::size_t i = j; i <= last; ++i)
          ps.back().nodes.insert(ps.back().nodes.end(), {"vision" + std::to_string(i), "executor" + std::to_string(i)});
        continue;
      }
      add("vision" + std::to_string(j), "formation_vision",
          with_faults({"--robot", std::to_string(j), "--source", a->vision}), j);
      add("executor" + std::to_string(j), "formation_executor",
          with_faults({"--robot", std::to_string(j), "--actuation", a->actuation, "--robot-state",
                       a->out + "/robots/robot" + std::to_string(j) + ".state"}),
          j);
    }
    for (std::size_t i = 0; i < a->extra.size(); ++i) {
      std::istringstream words(a->extra[i]);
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
    for (auto& p : ps)
      if (p.rt_priority > 0) p.argv.insert(p.argv.end(), {"--realtime", std::to_string(p.rt_priority)});
    std::vector<std::string> recorder_args = {"--out", a->out + "/record.pb"};
    if (a->record == "best-effort") recorder_args.push_back("--best-effort");
    for (const auto& p : ps) {
      std::string line;
      for (const auto& s : p.argv) line += (line.empty() ? "" : " ") + s;
      recorder_args.insert(recorder_args.end(), {"--process", line});
    }
    add("recorder", "formation_recorder", recorder_args);
    ps.back().rt_priority = 0;  // keeps up between the bursts; its readers keep every sample
    std::cout << "formation run: " << sc.name << ", " << q << " follower(s), " << ps.size()
              << " processes, time scale " << a->time_scale << "\n";
    for (const auto& k : plan) {
      auto p = std::find_if(ps.begin(), ps.end(), [&](const Process& x) { return x.name == k.name; });
      if (p == ps.end()) throw std::invalid_argument("--kill: no process " + k.name + " in this run");
      if (a->host >= 0 && p->robot != static_cast<std::size_t>(a->host))
        throw std::invalid_argument("--kill: " + k.name + " runs on host " + std::to_string(p->robot) +
                                    ", not on this one (--host " + std::to_string(a->host) + ")");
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
    for (std::size_t i = 0; i < ps.size(); ++i) {
      if (i > 0 && stagger > 0) std::this_thread::sleep_for(std::chrono::duration<double>(stagger));
      spawn(ps[i], a->out + "/logs");
    }
    bool failed = false;
    RunStart run_start;
    if (leader_host) {
      // Secured: a pair of participants whose handshake stalled gets further
      // chances with a fresh participant, every quarter of the startup limit.
      run_start = start_run(ps, remote, start_dir, startup, a->security.empty() ? 0.0 : 0.25 * startup,
                            a->out + "/logs", failed);
    } else if (auto e = await_leader_start(ps, start_dir, end_sim / a->time_scale + 15.0, startup + 30.0,
                                           a->out + "/logs", failed)) {
      run_start.epoch_ns = *e;
      std::cout << "host " << a->host << ": the leader started the run\n";
    } else if (!failed && !runtime::stop_requested()) {
      stop_all(ps, 2.0);
      throw std::runtime_error("no run start from the leader's host in " + start_dir + "/epoch within " +
                               std::to_string(static_cast<int>(startup + 30.0)) + " s");
    }
    const std::int64_t epoch = run_start.epoch_ns;

    const std::int64_t give_up_ns = epoch + static_cast<std::int64_t>((end_sim / a->time_scale + 15.0) * 1e9);
    auto last_progress = std::chrono::steady_clock::now() - std::chrono::seconds(10);
    std::vector<std::string> died_after_end, hung_after_end;
    const std::int64_t end_ns = epoch + static_cast<std::int64_t>(sc.duration / a->time_scale * 1e9);
    std::int64_t last_exit_ns = 0;  // wall clock of the latest process exit seen
    int last_alive = static_cast<int>(ps.size());
    for (;;) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      const double sim_t = (wall_ns() - epoch) * 1e-9 * a->time_scale;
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
          spawn(*p, a->out + "/logs");
          std::printf("  t = %6.2f s: restarted %s\n", sim_t, p->name.c_str());
        }
      }
      int alive = 0, running = 0;  // processes; of them, those the run waits for (not daemons)
      for (auto& p : ps) {
        const bool up = poll(p);
        alive += up;
        running += up && !p.daemon;
        if (p.exited && !p.killed_by_plan && !p.reported && (!WIFEXITED(p.status) || WEXITSTATUS(p.status) != 0)) {
          p.reported = true;
          const std::string how = WIFSIGNALED(p.status) ? std::string("signal ") + strsignal(WTERMSIG(p.status))
                                                        : "exit code " + std::to_string(WEXITSTATUS(p.status));
          const std::string log = a->out + "/logs/" + p.name +
                                  (p.starts > 1 ? ".restart" + std::to_string(p.starts - 1) : "") + ".log";
          if (sim_t >= sc.duration) {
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
      if (sim_t >= 0.0 && tick && a->launch_prefix.empty())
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
        std::printf("  t = %6.2f s of %.0f s, processes alive %d/%zu\n", std::max(0.0, sim_t), sc.duration, alive,
                    ps.size());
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
    stop_all(ps, 2.0);
    // From the epoch to the last process's end: longer than the scenario's
    // duration when the processes could not keep up (CPU per run-second is over
    // this); processes stopped stuck in their teardown end it at the last exit.
    const double run_wall = ((hung_after_end.empty() ? wall_ns() : last_exit_ns) - epoch) * 1e-9;
    const auto udp_drops_after = udp_receive_buffer_errors();
    if (failed) throw std::runtime_error("a process failed; the run is incomplete (logs in " + a->out + "/logs)");
    const double sim_wall = sc.duration / a->time_scale;
    if (!leader_host) {
      // The record and the run's outputs are the leader's host's.
      resources_of(ps, sim_wall);
      std::cout << "host " << a->host << ": its processes finished\n";
      return 0;
    }

    const RecordAnalysis r = analyse_record(a->out + "/record.pb", sc, a->time_scale);
    if (r.rows.empty())
      throw std::runtime_error(a->out + "/record.pb: no complete control steps recorded" +
                               (a->record == "best-effort"
                                    ? std::string(" (the best-effort recorder lost too much: --record reliable "
                                                  "records every sample)")
                                    : std::string()));
    sim::Summary s = sim::summarize(r.rows, 1, q);
    s.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    nlohmann::json extra;
    extra["mode"] = "run";
    extra["time_scale"] = a->time_scale;
    extra["processes"] = processes_in_run;
    extra["run_wall_seconds"] = run_wall;
    if (a->host >= 0) extra["host"] = a->host;
    extra["actuation"] = a->actuation;
    extra["estimator"] = runtime::estimator_name(a->delay_aware);
    extra["kill"] = a->kill;
    extra["inject"] = a->inject;
    extra["discovery"] = a->discovery_server.empty() ? "multicast" : "server " + a->discovery_server;
    extra["discovery_seconds"] = run_start.discovery_seconds;
    extra["started_without"] = run_start.missing;
    extra["latency_to_recorder"] = r.latency;
    extra["hops"] = r.hops;
    extra["samples"] = r.counts;
    extra["steps_expected"] = sc.steps() * q;
    extra["resources"] = resources_of(ps, sim_wall);  // this host's processes
    if (udp_drops_before && udp_drops_after) {
      // Host-wide: datagrams the kernel dropped for full receive buffers during the run.
      extra["udp_receive_buffer_errors"] = *udp_drops_after - *udp_drops_before;
      std::printf("UDP datagrams dropped by the kernel for full receive buffers (host-wide): %llu\n",
                  static_cast<unsigned long long>(*udp_drops_after - *udp_drops_before));
    }
    extra["socket_buffer"] = a->socket_buffer;
    extra["announce_period"] = a->announce_period;
    extra["realtime_priority"] = a->realtime;
    extra["record_reliability"] = a->record;
    std::vector<std::string> realtime;
    for (const auto& p : ps)
      if (p.rt_done) realtime.push_back(p.name);
    extra["realtime_processes"] = realtime;
    extra["died_after_end"] = died_after_end;
    extra["hung_after_end"] = hung_after_end;
    nlohmann::json health = nlohmann::json::object();
    for (const auto& [name, h] : r.health)
      health[name] = {{"published", h.published()}, {"received", h.received()}, {"rejected", h.rejected()},
                      {"missed_deadlines", h.missed_deadlines()}, {"safety_events", h.safety_events()},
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
      if (role == 3) return recorded("command", 0) + recorded("leader_input", 0) + recorded("estimate", 0);
      return std::nullopt;
    };
    bool complete = true;
    // Every camera and executor, and the estimator, says what it published in
    // its heartbeats: one never heard from leaves the record unaccounted for.
    for (std::uint32_t j = 0; j <= sc.follower_count(); ++j)
      for (std::uint32_t role : {1u, 2u})
        if (const std::string name = node_name(role * 1000 + j); !r.health.count(name))
          lossless[name] = {{"published", nullptr}, {"recorded", *recorded_from(role, j)}};
    if (!r.health.count("estimator"))
      lossless["estimator"] = {{"published", nullptr}, {"recorded", *recorded_from(3, 0)}};
    complete &= lossless.empty();
    for (const auto& [name, h] : r.health) {
      const std::uint32_t role = h.node() / 1000, robot = h.node() % 1000;
      const std::optional<std::uint64_t> held = recorded_from(role, robot);
      if (!held) continue;
      const std::uint64_t rec = *held;
      lossless[name] = {{"published", h.published()}, {"recorded", rec}};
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
    sim::print_summary(s, false);
    std::cout << "latency, source stamp to recorder (ms):\n";
    for (auto& [topic, v] : r.latency.items())
      std::printf("  %-14s p50 %7.3f  p99 %7.3f  (%llu samples)\n", topic.c_str(), v["p50_ms"].get<double>(),
                  v["p99_ms"].get<double>(), static_cast<unsigned long long>(v["samples"].get<std::size_t>()));
    std::cout << "control-loop hops, between source stamps of one step (ms):\n";
    for (auto& [name, v] : r.hops.items())
      std::printf("  %-17s p50 %7.3f  p99 %7.3f  (%llu samples)\n", name.c_str(), v["p50_ms"].get<double>(),
                  v["p99_ms"].get<double>(), static_cast<unsigned long long>(v["samples"].get<std::size_t>()));
    std::cout << "record: " << (complete ? "every sample the processes published is in it"
                                         : "SAMPLES MISSING (see summary.json: lossless)") << "\n";
    std::cout << "processes (last heartbeat): published / received / rejected / missed deadlines / safety events\n";
    for (const auto& [name, h] : r.health)
      std::printf("  %-12s %8llu %8llu %6llu %6llu %6llu\n", name.c_str(),
                  static_cast<unsigned long long>(h.published()), static_cast<unsigned long long>(h.received()),
                  static_cast<unsigned long long>(h.rejected()), static_cast<unsigned long long>(h.missed_deadlines()),
                  static_cast<unsigned long long>(h.safety_events()));
    sim::write_states_csv(a->out + "/states.csv", r.rows);
    write_poses_csv(a->out + "/poses.csv", r.poses, sc.tc);
    sim::write_summary_json(a->out + "/summary.json", s, sc.name, sc.tc, extra.dump());
    std::cout << "wrote " << a->out << "/summary.json, states.csv, poses.csv, record.pb\n";
    return 0;
  }};
}

}  // namespace formation::cli
