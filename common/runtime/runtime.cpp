#include "formation/runtime/runtime.h"

#include "formation/netem/netem.h"

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <random>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <iostream>
#include <stdexcept>
#include <thread>

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <pthread.h>
#include <sched.h>

namespace formation::runtime {
namespace {
std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop.store(true); }
}  // namespace

namespace {
std::int64_t kernel_realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// Set before any clock is read (run_service, await_discovery), then only read.
ClockError g_clock_error;
ClockMap g_clock_correction;
}  // namespace

void set_host_clock_error(const ClockError& e) {
  g_clock_error = e;
  if (g_clock_error.reference_ns == 0) g_clock_error.reference_ns = kernel_realtime_ns();
}

ClockError host_clock_error() { return g_clock_error; }

std::int64_t host_clock_ns() { return g_clock_error.apply(kernel_realtime_ns()); }

void set_clock_correction(const ClockMap& correction) { g_clock_correction = correction; }

ClockMap clock_correction() { return g_clock_correction; }

std::int64_t SimClock::wall_ns() { return g_clock_correction.invert(host_clock_ns()); }

std::int64_t SimClock::true_ns(std::int64_t wall) { return g_clock_error.invert(g_clock_correction.apply(wall)); }

double SimClock::now() const {
  if (lockstep_.load()) return lockstep_now_.load();
  return static_cast<double>(wall_ns() - epoch_ns_) * 1e-9 * scale_;
}

std::chrono::system_clock::time_point SimClock::wall_time(double t) const {
  const std::int64_t ns = true_ns(epoch_ns_ + static_cast<std::int64_t>(t / scale_ * 1e9));
  return std::chrono::system_clock::time_point(
      std::chrono::duration_cast<std::chrono::system_clock::duration>(std::chrono::nanoseconds(ns)));
}

void SimClock::sleep_until(double t) const {
  if (lockstep_.load()) {
    if (t > lockstep_now_.load()) lockstep_now_.store(t);  // one loop thread moves it
    return;
  }
  const std::int64_t target = true_ns(epoch_ns_ + static_cast<std::int64_t>(t / scale_ * 1e9));
  timespec ts{static_cast<time_t>(target / 1000000000LL), static_cast<long>(target % 1000000000LL)};
  while (clock_nanosleep(CLOCK_REALTIME, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    if (g_stop.load()) return;
  }
}

bool SimClock::poll_until(double t, const std::function<bool()>& ready) const {
  while (!ready()) {
    if (now() >= t || g_stop.load()) return ready();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

std::optional<RunEpoch> read_epoch(const std::string& dir) {
  std::ifstream f(dir + "/epoch");
  RunEpoch e;
  if (!(f >> e.epoch_ns)) return std::nullopt;
  // A host whose clock the launchers measured: "clock OFFSET_NS DRIFT_PPM REFERENCE_NS".
  std::string word;
  if (f >> word && word == "clock" &&
      !(f >> e.correction.offset_ns >> e.correction.drift_ppm >> e.correction.reference_ns))
    return std::nullopt;  // half written cannot be (a rename): a stranger's file
  return e;
}

namespace {

/// await_discovery without the switch to SCHED_FIFO.
void discover(const std::string& node, SimClock& clock, const std::string& start_dir, const Unmatched& unmatched,
              const std::function<void()>& once_ready) {
  std::optional<std::string> missing = std::string("nothing checked yet");
  auto ready = [&] {
    missing = unmatched();
    return !missing.has_value();
  };
  const std::int64_t start = SimClock::wall_ns();
  auto waited = [&] { return (SimClock::wall_ns() - start) * 1e-9; };
  bool done = false;
  auto finish = [&] {
    if (done) return;
    done = true;
    if (once_ready) once_ready();
  };
  if (!start_dir.empty()) {
    std::optional<RunEpoch> epoch = read_epoch(start_dir);
    const std::string ready_file = start_dir + "/" + node + ".ready";
    bool announced = false;  // ready_file is there
    double hold = 0.0;       // [s] no announcement before (a restart's: hold_file)
    {
      const std::string held = hold_file(start_dir, node);
      std::ifstream(held) >> hold;
      std::error_code ec;
      std::filesystem::remove(held, ec);
      if (hold > 0.0)
        spdlog::info(
            "{}: restarted before the run's start: announcing itself no earlier than {:.1f} s from now "
            "(its predecessor's lease at its peers)",
            node, hold);
    }
    double recheck_at = 0.0;
    // Checking is not free (a node with hundreds of endpoints asks each for its
    // matches): poll fast at first, then back off to 0.1 s, so that hundreds of
    // waiting nodes leave the CPU to discovery itself.
    double poll_s = 0.005;
    while (!epoch && !stop_requested()) {
      if (!announced && waited() >= hold && ready()) {
        const bool again = done;
        finish();
        std::ofstream(ready_file) << waited() << "\n";
        announced = true;
        recheck_at = waited() + 0.1;
        spdlog::info("{}: discovery complete{} in {} s; waiting for the run's start", node, again ? " again" : "",
                     waited());
      } else if (announced && waited() >= recheck_at) {
        // A peer restarted before the start (its handshake stalled) stays
        // matched as its dead self until its lease ends: the match is to be
        // made again with the new one, and the launcher is to see that it
        // is not (it restarts whoever stays unmatched).
        recheck_at = waited() + 0.1;
        if (!ready()) {
          std::error_code ec;
          std::filesystem::remove(ready_file, ec);
          announced = false;
          spdlog::warn("{}: lost a match before the run's start ({}); waiting for it again", node,
                       missing.value_or("-"));
        }
      }
      std::this_thread::sleep_for(std::chrono::duration<double>(announced ? 0.005 : poll_s));
      poll_s = std::min(0.1, poll_s * 1.25);
      epoch = read_epoch(start_dir);
    }
    if (!epoch) return;  // stopped
    // The correction first: the epoch is on the run's clock.
    if (!epoch->correction.none()) {
      set_clock_correction(epoch->correction);
      spdlog::info("{}: this host's clock is {:.3f} ms off the run's ({:.1f} ppm), as measured; corrected", node,
                   epoch->correction.offset_ns * 1e-6, epoch->correction.drift_ppm);
    }
    clock.set_epoch(epoch->epoch_ns);
    if (announced) return;
    // Not ready when the launcher started the run (a slow or restarted process, or a match lost): as below.
  }
  // Before the run: until its start. A restart mid-run: up to 3 s of wall time.
  const double until = std::max(0.0, clock.now() + 3.0 * clock.scale());
  const bool ok = clock.poll_until(clock.now() < 0.0 ? 0.0 : until, ready);
  if (ok)
    spdlog::info("{}: discovery complete in {} s", node, waited());
  else
    spdlog::warn("{}: discovery incomplete at the run's start (waited {} s; unmatched: {})", node, waited(),
                 missing.value_or("-"));
  finish();
}

}  // namespace

void await_discovery(const std::string& node, SimClock& clock, const std::string& start_dir,
                     const Unmatched& unmatched, const std::function<void()>& once_ready, int realtime) {
  discover(node, clock, start_dir, unmatched, once_ready);
  if (realtime > 0 && !stop_requested()) enter_realtime(node, realtime);
}

std::vector<int> threads_of(int pid) {
  std::vector<int> tids;
  std::error_code ec;
  const std::string dir = pid > 0 ? "/proc/" + std::to_string(pid) + "/task" : "/proc/self/task";
  for (const auto& t : std::filesystem::directory_iterator(dir, ec))
    if (const int tid = std::atoi(t.path().filename().c_str()); tid > 0) tids.push_back(tid);
  return tids;
}

void enter_realtime(const std::string& node, int priority) {
  const std::vector<int> tids = threads_of(0);
  if (tids.empty()) throw std::runtime_error(node + ": --realtime: no threads listed in /proc/self/task");
  for (const int tid : tids) {
    if (::sched_getscheduler(tid) == SCHED_FIFO) continue;
    sched_param sp{};
    sp.sched_priority = priority;
    // A thread that ended since the listing is not a failure.
    if (::sched_setscheduler(tid, SCHED_FIFO, &sp) != 0 && errno != ESRCH)
      throw std::runtime_error(node + ": --realtime " + std::to_string(priority) + ": SCHED_FIFO refused for thread " +
                               std::to_string(tid) + " (" + std::strerror(errno) + ")");
  }
  spdlog::info("{}: SCHED_FIFO at priority {} from here on", node, priority);
}

std::optional<std::string> check_realtime_priority(int priority) {
  const int lo = ::sched_get_priority_min(SCHED_FIFO), hi = ::sched_get_priority_max(SCHED_FIFO);
  if (priority >= lo && priority <= hi) return std::nullopt;
  return "--realtime must be a SCHED_FIFO priority in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
         std::to_string(priority) + ")";
}

std::optional<std::string> realtime_refused(int priority) {
  if (auto e = check_realtime_priority(priority)) return e;
  int rc = 0;
  std::thread probe([&] {
    sched_param sp{};
    sp.sched_priority = priority;
    rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp);
  });
  probe.join();
  if (rc != 0)
    return "--realtime " + std::to_string(priority) + ": SCHED_FIFO refused (" + std::strerror(rc) +
           "): it needs root or CAP_SYS_NICE (a container: --cap-add SYS_NICE), or an RLIMIT_RTPRIO of at least " +
           std::to_string(priority) + " (ulimit -r)";
  return std::nullopt;
}

std::vector<std::string> ready_nodes(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const std::string suffix = ".ready";
    if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0)
      out.push_back(name.substr(0, name.size() - suffix.size()));
  }
  return out;
}

void clear_start_dir(const std::string& dir) {
  std::filesystem::create_directories(dir);
  // The entries, not the directory: it may be a mount point (a volume shared by containers).
  for (const auto& e : std::filesystem::directory_iterator(dir)) std::filesystem::remove_all(e.path());
}

namespace {
/// Writes text as dir/name, atomically (a rename).
void publish_file(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string tmp = dir + "/" + name + ".tmp";
  {
    std::ofstream f(tmp);
    f << text << "\n";
    if (!f) throw std::runtime_error("cannot write " + tmp);
  }
  std::filesystem::rename(tmp, dir + "/" + name);
}
}  // namespace

void publish_epoch(const std::string& dir, const RunEpoch& e) {
  std::string text = std::to_string(e.epoch_ns);
  if (!e.correction.none())
    text += "\nclock " + std::to_string(e.correction.offset_ns) + " " + std::to_string(e.correction.drift_ppm) + " " +
            std::to_string(e.correction.reference_ns);
  publish_file(dir, "epoch", text);
}

void publish_run_id(const std::string& dir, std::uint32_t run) { publish_file(dir, "run", run_id_text(run)); }

std::optional<std::uint32_t> read_run_id(const std::string& dir) {
  std::ifstream f(dir + "/run");
  std::string text;
  if (f >> text) return parse_run_id(text);
  return std::nullopt;
}

std::size_t join_step(const SimClock& clock, double tc) {
  const double now = clock.now();
  return now > 20.0 * tc ? static_cast<std::size_t>(std::ceil(now / tc)) : 0;
}

bool heartbeat_due(std::size_t k, double tc, std::size_t phase) {
  const std::size_t every = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.5 / tc)));
  return (k + phase) % every == 0;
}

void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

bool stop_requested() { return g_stop.load(); }
void request_stop() { g_stop.store(true); }

void exit_within(double seconds, int code, const std::string& who) {
  std::thread([seconds, code, who] {
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    std::fflush(stdout);
    std::fprintf(stderr, "%s: its teardown took more than %.0f s (Fast DDS threads still busy); exiting with %d\n",
                 who.c_str(), seconds, code);
    std::fflush(stderr);
    std::_Exit(code);
  }).detach();
}

CLI::Option* add_inputs_option(CLI::App& app, bool& applied) {
  return app
      .add_option_function<std::string>(
          "--inputs", [&applied](const std::string& v) { applied = v == inputs_name(true); },
          "The estimator's filter inputs: applied (what the executors report their robots moved with: a late "
          "command's step on the one before, a watchdog stop) | commanded (the commands sent, as the paper)")
      ->check(CLI::IsMember({inputs_name(true), inputs_name(false)}))
      ->default_str(inputs_name(applied));
}

CLI::Option* add_estimator_option(CLI::App& app, bool& delay_aware) {
  return app
      .add_option_function<std::string>(
          "--estimator", [&delay_aware](const std::string& v) { delay_aware = v == estimator_name(true); },
          "naive (the paper's: fuse each frame on arrival) | delay-aware (fuse it at its capture step)")
      ->check(CLI::IsMember({estimator_name(false), estimator_name(true)}))
      ->default_str(estimator_name(delay_aware));
}

std::vector<std::string> interface_addresses(const std::vector<std::string>& interfaces) {
  std::vector<std::pair<std::string, std::string>> host;  // (name, IPv4 address) of every interface
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) throw std::runtime_error(std::string("getifaddrs: ") + std::strerror(errno));
  for (const ifaddrs* i = list; i != nullptr; i = i->ifa_next) {
    if (i->ifa_addr == nullptr || i->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    ::inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(i->ifa_addr)->sin_addr, text, sizeof text);
    host.emplace_back(i->ifa_name, text);
  }
  ::freeifaddrs(list);
  std::vector<std::string> out;
  for (const auto& want : interfaces) {
    bool known = false;
    for (const auto& [name, address] : host) {
      if (want != name && want != address) continue;
      known = true;
      if (std::find(out.begin(), out.end(), address) == out.end()) out.push_back(address);
    }
    if (!known) {
      std::string have;
      for (const auto& [name, address] : host) have += (have.empty() ? "" : ", ") + name + " " + address;
      throw std::invalid_argument("--interface " + want + ": neither an interface nor an IPv4 address of this host (it has " +
                                  (have.empty() ? std::string("none") : have) + ")");
    }
  }
  return out;
}

void ServiceOptions::add_to(CLI::App& app) {
  app.add_option("--scenario", scenario, "Scenario file (.pbtxt)")->required();
  app.add_option("--domain", domain, "DDS domain id")->capture_default_str();
  app.add_option("--epoch-ns", epoch_ns, "Run start, CLOCK_REALTIME [ns]; 0: in one second");
  app.add_option("--time-scale", time_scale, "Simulated seconds per wall second")->capture_default_str();
  app.add_flag("--udp-only", udp_only, "UDPv4 transport only, no shared memory nor data-sharing (models separate hosts)");
  app.add_option("--interface", interfaces,
                 "IF[,IF]: the interfaces (names or IPv4 addresses of this host) DDS binds and announces on; default all")
      ->delimiter(',');
  app.add_option("--profiles", profiles, "Fast DDS XML profiles file");
  app.add_option("--socket-buffer", socket_buffer,
                 "UDP socket send/receive buffer [bytes] (Linux caps it at net.core.rmem_max/wmem_max); 0: OS default")
      ->capture_default_str();
  app.add_option("--clock-offset", clock_offset,
                 "Run as if this host's clock were S seconds ahead (negative: behind) of the true one [s]")
      ->capture_default_str();
  app.add_option("--clock-drift", clock_drift_ppm, "Run as if this host's clock drifted this much [ppm]")
      ->capture_default_str();
  app.add_option("--clock-since", clock_since_ns,
                 "The true CLOCK_REALTIME [ns] the --clock-drift counts from (one for every process of a host); "
                 "0: this process's start");
  app.add_option("--announce-period", announce_period,
                 "Period of the participant's discovery announcements after its start-up burst [s, wall]")
      ->capture_default_str();
  app.add_option("--inject", inject,
                 "Link fault on what this process receives: LINK[:robot=N][:delay=T][:jitter=T][:dist=D][:drop=P]"
                 "[:reorder] (links pose, obs, xi, eta, cmd, leader_input, estimate, setpoint, health)");
  app.add_option("--inject-seed", inject_seed, "Seed of the link faults")->capture_default_str();
  app.add_option("--trial", trial, "Monte Carlo trial of the noise keys (formation sim's trial index)")
      ->capture_default_str();
  app.add_flag("--recorder", recorder, "A recorder is in the run: wait for it to match before starting");
  app.add_option("--discovery-server", discovery_server,
                 "Discovery through Fast DDS Discovery Server(s) IP:PORT[;IP:PORT...] instead of multicast");
  app.add_option("--security", security,
                 "DDS Security (authentication, access control, encryption) with the material in DIR "
                 "(deploy/security/make_security.sh)");
  app.add_option("--identity", identity,
                 "With --security: the identity to authenticate as (estimator, recorder, tool, vision<j>, "
                 "executor<j>) instead of this process's own");
  app.add_option("--realtime", realtime,
                 "Once discovery is done, every thread of the process runs SCHED_FIFO at this priority (needs root "
                 "or CAP_SYS_NICE); 0: unchanged")
      ->capture_default_str();
  app.add_flag("--lockstep", lockstep,
               "Advance step by step on the inputs, not the wall clock (formation run --lockstep); reliable streams, "
               "link faults in whole steps");
  app.add_option("--run", run,
                 "Run id (8 hex digits, as formation run prints it): the run's DDS partition and stamp; samples of "
                 "another run are refused");
  app.add_option("--architecture", architecture,
                 "centralized | decentralized: where the trackers and laws run; default: the scenario's");
  app.add_option("--log-level", log_level, "Log level: trace, debug, info, warn, error, off")->capture_default_str();
  app.add_option("--start-dir", start_dir,
                 "Start handshake with the launcher: announce DIR/<node>.ready after discovery, take the epoch "
                 "from DIR/epoch (replaces --epoch-ns)");
}

std::optional<std::string> check_announce_period(double s) {
  if (s >= 0.05 && s <= 10.0) return std::nullopt;
  return "--announce-period must be in [0.05, 10] s (got " + std::to_string(s) + ")";
}

double auto_announce_period(std::size_t participants) {
  const double n = static_cast<double>(participants);
  return std::clamp(n * (n - 1.0) / 1600.0, 0.5, 10.0);
}

double service_lease(double announce_period) { return std::max(5.0, 10.0 * announce_period); }

std::string hold_file(const std::string& start_dir, const std::string& node) {
  return start_dir + "/" + node + ".hold";
}

std::optional<std::string> ServiceOptions::validate() const {
  if (domain < 0 || domain > 232) return "--domain must be in [0, 232] (got " + std::to_string(domain) + ")";
  if (!(time_scale > 0.0) || time_scale > 1000.0)
    return "--time-scale must be in (0, 1000] (got " + std::to_string(time_scale) + ")";
  if (epoch_ns < 0) return "--epoch-ns must be >= 0";
  if (!run.empty() && !parse_run_id(run))
    return "--run must be 8 hex digits, not all zero, as formation run prints it (got \"" + run + "\")";
  if (!architecture.empty() && architecture != "centralized" && architecture != "decentralized")
    return "--architecture must be centralized or decentralized (got \"" + architecture + "\")";
  if (socket_buffer != 0 && socket_buffer < 65536)
    return "--socket-buffer must be 0 (the OS default) or >= 65536 bytes (got " + std::to_string(socket_buffer) + ")";
  if (auto e = check_announce_period(announce_period)) return e;
  if (!(std::abs(clock_offset) <= 10.0))
    return "--clock-offset must be within [-10, 10] s (got " + std::to_string(clock_offset) + ")";
  if (!(std::abs(clock_drift_ppm) <= 1000.0))
    return "--clock-drift must be within [-1000, 1000] ppm (got " + std::to_string(clock_drift_ppm) + ")";
  if (realtime != 0)
    if (auto e = check_realtime_priority(realtime)) return *e + "; 0: off";
  if (spdlog::level::from_str(log_level) == spdlog::level::off && log_level != "off")
    return "--log-level must be trace, debug, info, warn, error or off (got " + log_level + ")";
  for (const auto& spec : inject) {
    try {
      netem::parse_link_fault(spec);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
  }
  return std::nullopt;
}

std::uint32_t ServiceOptions::run_id() const { return run.empty() ? 0 : parse_run_id(run).value_or(0); }

std::optional<std::uint32_t> parse_run_id(const std::string& text) {
  if (text.size() != 8 || !std::all_of(text.begin(), text.end(), [](char c) { return std::isxdigit(static_cast<unsigned char>(c)); }))
    return std::nullopt;
  const auto id = static_cast<std::uint32_t>(std::stoul(text, nullptr, 16));
  if (id == 0) return std::nullopt;
  return id;
}

std::string run_id_text(std::uint32_t run) {
  char buf[9];
  std::snprintf(buf, sizeof buf, "%08x", run);
  return buf;
}

std::uint32_t new_run_id() {
  std::random_device rd;
  std::uint32_t id = 0;
  while (id == 0) id = static_cast<std::uint32_t>(rd());
  return id;
}

std::string node_name(std::uint32_t node) {
  static const char* roles[] = {"node", "executor", "vision", "estimator", "recorder", "tool"};
  const std::uint32_t role = node / 1000, robot = node % 1000;
  const std::string name = role < 6 ? roles[role] : "node";
  // The estimator on follower j's host (decentralized) is estimator<j>; the leader's, estimator.
  if (role == 3) return robot == 0 ? name : name + std::to_string(robot);
  return role == 4 ? name : name + std::to_string(role < 6 ? robot : node);
}

std::string health_topic(std::uint32_t node) {
  return "formation/health/" + (node / 1000 == 5 ? std::string("tool") : node_name(node));
}

std::string run_partition(std::uint32_t run) { return "formation." + run_id_text(run); }

void init_logging(const std::string& level) {
  const auto l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off")
    throw std::invalid_argument("log level must be trace, debug, info, warn, error or off (got " + level + ")");
  auto logger = std::make_shared<spdlog::logger>("formation", std::make_shared<spdlog::sinks::stdout_sink_mt>());
  logger->set_pattern("[%l] %v");
  logger->set_level(l);
  logger->flush_on(spdlog::level::trace);
  spdlog::set_default_logger(logger);
}

int run_service(const char* program, const ServiceOptions& opt, const std::function<int()>& body) {
  try {
    if (auto err = opt.validate()) throw std::invalid_argument(*err);
    init_logging(opt.log_level);
    if (opt.clock_offset != 0.0 || opt.clock_drift_ppm != 0.0) {
      set_host_clock_error(
          {static_cast<std::int64_t>(std::llround(opt.clock_offset * 1e9)), opt.clock_drift_ppm, opt.clock_since_ns});
      spdlog::warn("{}: this host's clock taken as {} ms off and drifting {} ppm (--clock-offset, --clock-drift)",
                   program, opt.clock_offset * 1e3, opt.clock_drift_ppm);
    }
    install_signal_handlers();
    return body();
  } catch (const std::exception& e) {
    spdlog::error("{}: error: {}", program, e.what());
    return 1;
  }
}

}  // namespace formation::runtime
