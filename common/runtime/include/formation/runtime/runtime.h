#pragma once
// What every service shares: the run's clock (a common epoch and time scale),
// stop-on-signal, and the common command-line options.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "formation/runtime/clock_sync.h"

namespace formation::runtime {

/// SIGINT/SIGTERM only set a flag; loops poll stop_requested().
void install_signal_handlers();
bool stop_requested();
/// Sets the same flag from within (a node of a group that failed stops the others).
void request_stop();
/// Bounds the process's teardown: unless it has exited `seconds` [s, wall]
/// from now, it writes a line naming `who` to stderr and ends with `code`
/// (std::_Exit: no destructor runs, streams flushed). Fast DDS 2.9 can hang a
/// participant's deletion (a receive thread pinned by spoofed RTPS, a
/// discovery deadlock); what the process had to write is written by then.
void exit_within(double seconds, int code, const std::string& who);

/// How far a host's clock is off the true time (a ClockMap of the kernel's
/// CLOCK_REALTIME): to run a process as if on a host whose clock is not
/// synchronised (ServiceOptions --clock-offset, --clock-drift). A
/// reference_ns of 0 is taken as the moment it is set.
using ClockError = ClockMap;
/// This process's host clock error (set once at start-up by run_service,
/// before any clock is read; tests may set it and set it back).
void set_host_clock_error(const ClockError& e);
ClockError host_clock_error();
/// This host's clock [ns]: the kernel's CLOCK_REALTIME with host_clock_error().
std::int64_t host_clock_ns();

/// How this host's clock runs off the run's clock (the leader host's), as the
/// launchers measured it (runtime/clock_sync.h): the run's clock reads
/// correction.invert(host_clock_ns()). Set by await_discovery from the start
/// handshake, before the run's epoch is taken; none: the host's clock is the
/// run's (one host, or synchronised ones).
void set_clock_correction(const ClockMap& correction);
ClockMap clock_correction();

/// Simulated time of a run: sim = (wall - epoch) * scale, wall the run's clock
/// (wall_ns: this host's CLOCK_REALTIME, corrected by the measured offset to
/// the leader's host), so that processes on several hosts agree.
class SimClock {
 public:
  SimClock(std::int64_t epoch_ns, double scale) : epoch_ns_(epoch_ns), scale_(scale) {}
  /// Moves the epoch (the start handshake learns it after discovery); other
  /// threads see the new one at their next call.
  void set_epoch(std::int64_t epoch_ns) { epoch_ns_.store(epoch_ns); }
  /// Now in simulated seconds (negative before the epoch).
  double now() const;
  /// Sleeps until simulated time t (returns at once if past).
  void sleep_until(double t) const;
  /// Lockstep (`formation run --lockstep`): from here on simulated time is the
  /// node loop's own, not the wall clock's: sleep_until(t) moves now() to t at
  /// once, and waits end on their condition alone (a stop request still ends
  /// them). Called once discovery is done: it first sleeps to the run's
  /// epoch, so that no node's loop starts before every node knows the epoch.
  void enter_lockstep() {
    sleep_until(0.0);
    lockstep_.store(true);
  }
  bool lockstep() const { return lockstep_.load(); }
  /// The run's clock [ns]: host_clock_ns() with clock_correction() taken out.
  static std::int64_t wall_ns();
  /// The kernel's true CLOCK_REALTIME [ns] (what its sleeps and waits take)
  /// when the run's clock reads wall.
  static std::int64_t true_ns(std::int64_t wall);
  std::int64_t epoch_ns() const { return epoch_ns_.load(); }
  double scale() const { return scale_; }
  /// The wall time point of simulated time t (system_clock is CLOCK_REALTIME,
  /// the true one: what condition variables wait on).
  std::chrono::system_clock::time_point wall_time(double t) const;

  /// Waits on cv (lock held, as for condition_variable::wait_until) until
  /// ready() holds or simulated time t has come (lockstep: until ready()),
  /// waking at least every 20 ms to see a stop request. Returns ready().
  template <class Pred>
  bool wait_until(std::condition_variable& cv, std::unique_lock<std::mutex>& lock, double t, Pred ready) const;

  /// Polls ready() every 5 ms until it holds, simulated time t comes or a stop
  /// is requested; returns ready(). For conditions nobody signals (DDS matching).
  bool poll_until(double t, const std::function<bool()>& ready) const;

 private:
  std::atomic<std::int64_t> epoch_ns_;
  double scale_;
  std::atomic<bool> lockstep_{false};
  mutable std::atomic<double> lockstep_now_{0.0};  ///< [s], simulated: what the loop has reached
};

template <class Pred>
bool SimClock::wait_until(std::condition_variable& cv, std::unique_lock<std::mutex>& lock, double t,
                          Pred ready) const {
  const auto deadline = wall_time(t);
  while (!ready()) {
    const auto now = std::chrono::system_clock::now();
    if (lockstep()) {
      if (stop_requested()) return ready();
      cv.wait_for(lock, std::chrono::milliseconds(20));
      continue;
    }
    if (now >= deadline || stop_requested()) return ready();
    cv.wait_until(lock, std::min(deadline, now + std::chrono::milliseconds(20)));
  }
  return true;
}

/// The control step a service starts its loop at: 0 for a start at (or just
/// after) the run's epoch, the current step for a process (re)started mid-run
/// (more than 20 periods late), which joins the run where it is.
std::size_t join_step(const SimClock& clock, double tc);

/// Whether control step k (period tc [s]) carries a node's heartbeat: one every
/// 0.5 s simulated, at the node's own phase (in steps) within those 0.5 s, so
/// that the nodes of a run spread theirs instead of all publishing at one step.
bool heartbeat_due(std::size_t k, double tc, std::size_t phase = 0);

/// How far [s] a sample's simulated stamp may be from now before a receiver
/// refuses it as forged or implausible: 100 control periods (tc [s]) and a
/// second of clock offset between hosts (deploy/TOPICS.md, "What receivers refuse").
inline double stamp_horizon(double tc) { return 100.0 * tc + 1.0; }

/// c itself, or std::invalid_argument with c.validate()'s message: for a
/// node's member initialisers (a service's config is checked before anything
/// is acquired).
template <class Config>
const Config& validated(const Config& c) {
  if (auto e = c.validate()) throw std::invalid_argument(*e);
  return c;
}

/// An error naming --announce-period when s [s, wall] is not a usable
/// discovery announcement period, [0.05, 10] (transport::ParticipantConfig,
/// the services' and `formation run`'s option); nullopt when it is.
std::optional<std::string> check_announce_period(double s);

/// The discovery announcement period [s, wall] for a run of `participants`
/// DDS participants in one domain: each hears the other N - 1 every period, so
/// a host running all of them handles N (N - 1) / period announcements a
/// second (twice over: Fast DDS receives each on UDP and on shared memory).
/// Keeps that near 1600 a second: N (N - 1) / 1600, at least 0.5 s (up to 28
/// participants; the lease, 10 periods but at least 5 s, stays 5 s there), at
/// most 10 s. Measured: at q = 16 separate (36 processes) 0.25 s took 300 of a
/// process's 630 wake-ups a second; at q = 8 (22) 0.5 s against 0.25 s took
/// the live view from 3.31 to 3.07 % of a core and the estimator from 7.7 to
/// 7.5 % (tests/bench/view_cpu.py's wedge8, bare view, three runs each).
double auto_announce_period(std::size_t participants);

/// [s, wall] A service participant's lease with discovery announcements every
/// announce_period seconds: a peer that has heard nothing of it for that long
/// drops it (a killed process stays matched as its dead self until then).
double service_lease(double announce_period);
/// [s, wall] The recorder's lease in real time (its peers keep its
/// unacknowledged samples while it stalls that long).
inline constexpr double kRecorderLease = 30.0;

/// The start directory's hold file for `node` (DIR/<node>.hold): a launcher
/// that restarts a process before the run's start (its handshake stalled)
/// writes there the wall seconds the new one must wait, from its start, before
/// it announces itself ready (await_discovery): its predecessor's lease, after
/// which every peer has dropped the dead self, and a peer whose match was only
/// with it withdraws (so the launcher does not start on a match that is gone).
std::string hold_file(const std::string& start_dir, const std::string& node);

/// A run id from its text (exactly 8 hex digits, not all zero), or nullopt.
std::optional<std::uint32_t> parse_run_id(const std::string& text);
/// The text of a run id: 8 lowercase hex digits.
std::string run_id_text(std::uint32_t run);
/// A fresh run id (random_device; never 0).
std::uint32_t new_run_id();
/// The DDS partition of a run's entities: "formation.<8 hex digits>".
std::string run_partition(std::uint32_t run);

/// A process's name from its health node id (role * 1000 + robot; roles 1
/// executor, 2 vision, 3 estimator, 4 recorder, 5 tool): "executor2",
/// "vision0", "estimator", "recorder", "tool3". Its health topic is
/// formation/health/<name> (tools share formation/health/tool).
std::string node_name(std::uint32_t node);
/// The health topic a process of this node id writes: formation/health/<node_name>,
/// formation/health/tool for every tool (role 5).
std::string health_topic(std::uint32_t node);

/// The IPv4 addresses of this host's interfaces named by `interfaces`, each an
/// interface name ("eth0": its IPv4 addresses) or one of this host's IPv4
/// addresses, in order, without repeats. Throws std::invalid_argument naming an
/// entry that is neither, with what the host has.
std::vector<std::string> interface_addresses(const std::vector<std::string>& interfaces);

/// Options every service takes.
struct ServiceOptions {
  std::string scenario;
  int domain = 0;
  std::int64_t epoch_ns = 0;  ///< run start, CLOCK_REALTIME ns; 0: now + 1 s
  double time_scale = 1.0;
  bool udp_only = false;      ///< UDPv4 only (separate hosts)
  /// --interface IF[,IF]: names or IPv4 addresses of this host's interfaces
  /// the process's DDS binds and announces on (interface_addresses); empty: all.
  std::vector<std::string> interfaces;
  /// UDP socket send and receive buffers [bytes] (transport::ParticipantConfig); 0: the OS default.
  std::uint32_t socket_buffer = 4u << 20;
  /// Discovery announcement period [s] (transport::ParticipantConfig::announce_period).
  double announce_period = 0.5;
  std::string profiles;       ///< Fast DDS XML profiles file
  /// Link faults on what this process receives (netem::parse_link_fault specs).
  std::vector<std::string> inject;
  std::uint64_t inject_seed = 1;
  /// The Monte Carlo trial this run is (0: a run of its own): part of every
  /// noise key (the cameras', the wheel slip's, the links'), so that a lockstep
  /// run with --seed S --trial I draws what `formation sim --seed S` draws in
  /// its trial I.
  std::uint32_t trial = 0;
  /// A recorder is part of the run: writers wait for it to match before the
  /// run starts, so that it records from the first sample.
  bool recorder = false;
  /// Start handshake with the launcher (`formation run`): once its peers are
  /// matched the process creates DIR/<node>.ready, and takes the run's epoch
  /// from DIR/epoch, which the launcher writes when every process is ready (a
  /// restarted process finds it there). Replaces --epoch-ns.
  std::string start_dir;
  /// Fast DDS Discovery Server(s) to use instead of multicast discovery:
  /// IP:PORT[;IP:PORT...] (server i has Fast DDS's default GUID prefix for id i).
  std::string discovery_server;
  /// DDS Security material (deploy/security/make_security.sh): the process
  /// authenticates with its own identity from the bundle of the robot it runs
  /// on (DIR/host<j>/<process>); empty: no security.
  std::string security;
  /// The security identity to take instead of the process's own (e.g. a
  /// test tool posing as executor2); empty: its own (transport::identity_of).
  std::string identity;
  /// > 0: every thread of the process runs SCHED_FIFO at this priority once
  /// discovery is done (await_discovery); 0: the scheduling is left as it is.
  int realtime = 0;
  /// Lockstep: every process advances step by step on its inputs instead of
  /// on the wall clock (SimClock::enter_lockstep), the loop's streams are
  /// reliable, and link faults are applied in whole control steps by the
  /// receiving node (loop::Link), as `formation sim` applies them.
  bool lockstep = false;
  /// The logger's level: trace, debug, info, warn, error or off.
  std::string log_level = "info";
  /// This host's clock as if unsynchronised (ClockError): offset [s] and drift [ppm].
  double clock_offset = 0.0;
  double clock_drift_ppm = 0.0;
  std::int64_t clock_since_ns = 0;  ///< the true time the drift counts from; 0: the process's start
  /// The run this process belongs to (8 hex digits, `formation run` draws it):
  /// its DDS partition (run_partition) and the `run` of every Stamp it
  /// writes; samples stamped with another run are refused and counted. Empty:
  /// no run (the default partition, run 0), for a process started by hand.
  std::string run;
  /// Where the trackers and laws run: "centralized" (every follower's on the
  /// leader's host), "decentralized" (follower j's on its own host), or empty:
  /// the scenario's `architecture` (docs/model.md, "Architectures").
  std::string architecture;

  /// The run id as a number (0: none); run is valid (validate()).
  std::uint32_t run_id() const;

  void add_to(CLI::App& app);
  std::optional<std::string> validate() const;
};

/// The process's one logger (spdlog's default, to stdout, each line flushed:
/// the launcher keeps it in logs/<node>.log, and a killed process loses
/// nothing it logged) at `level`; throws std::invalid_argument naming the
/// level if it is not one of trace, debug, info, warn, error, off.
void init_logging(const std::string& level);

/// Adds --inputs applied|commanded to app (formation_estimator, formation run,
/// sim and delay-sweep): whether the estimator's filters take the velocities
/// the robots report they moved with (applied = true) or the commands sent, as
/// the paper (docs/model-notes.md).
CLI::Option* add_inputs_option(CLI::App& app, bool& applied);
/// The --inputs value naming `applied`.
inline const char* inputs_name(bool applied) { return applied ? "applied" : "commanded"; }

/// Adds --estimator naive|delay-aware to app (formation_estimator, formation
/// run and sim): fuse each frame on arrival, as the paper (delay_aware =
/// false), or at its capture step (core::DelayAwareEkf).
CLI::Option* add_estimator_option(CLI::App& app, bool& delay_aware);
/// The --estimator value naming `delay_aware`.
inline const char* estimator_name(bool delay_aware) { return delay_aware ? "delay-aware" : "naive"; }

/// What a node still waits for in discovery: the first endpoint (or peer) not
/// matched yet, e.g. "command writer 2: 1 of 2 readers"; nullopt when all are.
using Unmatched = std::function<std::optional<std::string>()>;

/// Waits until nothing is unmatched() (a node's DDS endpoints matched their
/// expected peers) or the run's start (for a process restarted mid-run: at
/// most 3 s of wall time); reports on stdout how long matching took, or that
/// it was incomplete and what was still unmatched (the run goes on: late peers
/// join). once_ready runs when all first are, before the run (a node's first,
/// transport-opening heartbeat).
///
/// With a start_dir (ServiceOptions::start_dir) the run's start is not known
/// yet: the process announces DIR/<node>.ready once matched and once_ready is
/// done (once_ready runs once), withdraws it while a match is lost before the
/// start (a peer restarted: its dead self leaves at its lease's end) and
/// announces it again when matched, and sets clock's epoch from DIR/epoch
/// when the launcher writes it. A restarted process announces itself no
/// earlier than its hold file says (hold_file), read and removed at the start.
///
/// realtime > 0 (ServiceOptions::realtime): then every thread of the process
/// goes SCHED_FIFO at that priority (enter_realtime), each process its own at
/// the end of its own discovery, not before (discovery under SCHED_FIFO
/// starves the processes still discovering) and not after the start (a
/// launcher switching 68 processes one by one is itself starved by the first
/// ones and leaves the last on normal priority for the first steps).
void await_discovery(const std::string& node, SimClock& clock, const std::string& start_dir,
                     const Unmatched& unmatched, const std::function<void()>& once_ready = {}, int realtime = 0);

/// The thread ids of process pid (0: this one), from /proc; empty when it is gone.
std::vector<int> threads_of(int pid);

/// Puts every thread of this process that is not SCHED_FIFO yet there at
/// priority (threads a SCHED_FIFO thread makes later inherit it) and says so
/// on stdout as node. Throws std::runtime_error naming node, the thread and
/// the kernel's reason when one is refused.
void enter_realtime(const std::string& node, int priority);

/// An error naming --realtime when priority is outside SCHED_FIFO's range
/// here; nullopt when inside.
std::optional<std::string> check_realtime_priority(int priority);

/// Why SCHED_FIFO at priority is refused to this process (the range, then the
/// kernel, tried on a probe thread), or nothing.
std::optional<std::string> realtime_refused(int priority);

/// The launcher's side of the start handshake: the processes (by node name)
/// in dir that have announced they are ready.
std::vector<std::string> ready_nodes(const std::string& dir);
/// The run's start as a host's launcher gives it to its processes (DIR/epoch).
struct RunEpoch {
  std::int64_t epoch_ns = 0;  ///< the run's start [ns, the run's clock]
  ClockMap correction;        ///< this host's clock against the run's (set_clock_correction)
};
/// The run's start in dir, once the launcher has written it.
std::optional<RunEpoch> read_epoch(const std::string& dir);
/// Empties dir (creating it if needed) for a new run's handshake; keeps the
/// directory itself, which may be a volume shared by several hosts' launchers.
void clear_start_dir(const std::string& dir);
/// Writes the run's id into dir (DIR/run, atomically) for the other hosts' launchers.
void publish_run_id(const std::string& dir, std::uint32_t run);
/// The run's id in dir, once the leader's launcher has written it (and it is valid).
std::optional<std::uint32_t> read_run_id(const std::string& dir);
/// Writes the run's start into dir for every process waiting on it (atomically: a rename).
void publish_epoch(const std::string& dir, const RunEpoch& epoch);

/// The service skeleton after option parsing: validates opt, installs the
/// signal handlers, runs body (which builds the node and runs it) and turns any
/// exception into "program: error: ..." on stderr and exit code 1.
int run_service(const char* program, const ServiceOptions& opt, const std::function<int()>& body);

}  // namespace formation::runtime
