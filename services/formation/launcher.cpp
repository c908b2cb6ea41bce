#include "launcher.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "formation/runtime/runtime.h"

namespace formation::cli {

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
  const pid_t launcher = ::getpid();
  p.pid = ::fork();
  if (p.pid < 0) throw std::runtime_error("fork failed for " + p.name);
  if (p.pid == 0) {
    // A launcher killed outright (SIGKILL, the OOM killer) takes its processes
    // with it: each is sent SIGTERM and stops in order. Through a launch prefix
    // (ip netns exec) too: the setting survives exec. It is tied to the forking
    // thread, the launcher's main one, which lives as long as the launcher.
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != launcher) ::_exit(1);  // it died before the line above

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

std::optional<double> resident_mib(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // "VmRSS:   1234 kB"
  return std::nullopt;
}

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

std::vector<std::string> handshake_names(const Process& p) {
  if (!p.handshake) return {};
  return p.nodes.empty() ? std::vector<std::string>{p.name} : p.nodes;
}

namespace {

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

}  // namespace

void StallRestarts::check(std::vector<Process>& ps, const std::vector<std::string>& missing, double elapsed) {
  if (every_ <= 0 || rounds_ >= kMaxRounds || elapsed <= (rounds_ + 1) * every_ || missing.empty()) return;
  std::vector<Process*> stalled;
  for (auto& p : ps) {
    const auto names = handshake_names(p);
    const bool is_missing = std::any_of(names.begin(), names.end(), [&](const std::string& n) {
      return std::find(missing.begin(), missing.end(), n) != missing.end();
    });
    const auto held = not_before_.find(p.name);
    if (is_missing && (held == not_before_.end() || elapsed >= held->second)) stalled.push_back(&p);
  }
  if (stalled.empty()) return;  // only processes still in their hold are missing: not a round
  ++rounds_;
  for (Process* p : stalled) {
    std::printf("discovery: %s has not matched its peers after %.1f s; restarting it (round %d of %d)\n",
                p->name.c_str(), elapsed, rounds_, kMaxRounds);
    ::kill(p->pid, SIGKILL);
    while (poll(*p)) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    const double hold = std::max(0.0, hold_);
    if (hold > 0.0 && !dir_.empty())
      for (const auto& n : handshake_names(*p)) std::ofstream(runtime::hold_file(dir_, n)) << hold << "\n";
    spawn(*p, logs_);
    not_before_[p->name] = elapsed + hold + every_;
    holds_end_ = std::max(holds_end_, elapsed + hold);
  }
}

namespace {

/// The handshake names of `expected` that are not in `ready`.
std::vector<std::string> not_ready(const std::vector<std::string>& expected, const std::vector<std::string>& ready) {
  std::vector<std::string> missing;
  for (const auto& n : expected)
    if (std::find(ready.begin(), ready.end(), n) == ready.end()) missing.push_back(n);
  return missing;
}

}  // namespace

RunStart start_run(std::vector<Process>& ps, const std::vector<std::string>& remote, const std::string& dir,
                   double limit, double restart_after, double hold, const std::string& logs, bool& failed,
                   const RemoteReady& remote_ready) {
  std::vector<std::string> expected = remote;
  for (const auto& p : ps) {
    const auto names = handshake_names(p);
    expected.insert(expected.end(), names.begin(), names.end());
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  std::vector<std::string> missing = expected;
  StallRestarts restarts(restart_after, logs, dir, hold);
  // A restarted process announces itself after its hold: the start waits for it.
  auto until = [&] { return std::max(limit, restarts.holds_end() + restart_after); };
  while (!missing.empty() && elapsed() < until() && !runtime::stop_requested()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    auto ready = runtime::ready_nodes(dir);
    if (remote_ready) {
      const auto more = remote_ready();
      ready.insert(ready.end(), more.begin(), more.end());
    }
    missing = not_ready(expected, ready);
    // Only this host's processes are restarted: another host's launcher restarts its own.
    restarts.check(ps, missing, elapsed());
    if (exited_before_run(ps, logs, failed)) break;
  }
  if (runtime::stop_requested()) {
    std::printf("discovery: interrupted after %.1f s (%zu of %zu processes matched their peers)\n", elapsed(),
                expected.size() - missing.size(), expected.size());
  } else if (missing.empty()) {
    std::printf("discovery: all %zu processes matched their peers in %.2f s\n", expected.size(), elapsed());
  } else {
    std::string names;
    for (const auto& n : missing) names += " " + n;
    std::printf("discovery: starting after %.1f s without%s (they join late)\n", elapsed(), names.c_str());
  }
  return RunStart{wall_ns() + 300000000LL, elapsed(), missing};
}

std::optional<runtime::RunEpoch> await_leader_start(std::vector<Process>& ps, const EpochSource& source,
                                                    const std::function<bool()>& leader_here, double run_wall,
                                                    double limit, const std::string& dir, double restart_after,
                                                    double hold, const std::string& logs, bool& failed) {
  std::vector<std::string> expected;
  for (const auto& p : ps) {
    const auto names = handshake_names(p);
    expected.insert(expected.end(), names.begin(), names.end());
  }
  StallRestarts restarts(restart_after, logs, dir, hold);
  std::optional<double> leader_since;
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  // A restarted process announces itself after its hold (counted, as the restarts, from leader_since).
  auto until = [&] { return std::max(limit, leader_since.value_or(0.0) + restarts.holds_end() + restart_after); };
  while (elapsed() < until() && !runtime::stop_requested()) {
    if (auto e = source(); e && wall_ns() < e->epoch_ns + static_cast<std::int64_t>(run_wall * 1e9)) return e;
    if (exited_before_run(ps, logs, failed)) return std::nullopt;
    // Before the leader's host is there nobody can match: the restarts count from when it is.
    if (!leader_since && leader_here()) leader_since = elapsed();
    if (leader_since) restarts.check(ps, not_ready(expected, runtime::ready_nodes(dir)), elapsed() - *leader_since);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return std::nullopt;
}

}  // namespace formation::cli
