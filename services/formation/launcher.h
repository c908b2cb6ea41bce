#pragma once
// The `formation run` launcher's processes: starting them (fork/exec, each
// with its log), watching and stopping them (wait4, /proc), what they cost
// (CPU, memory), and the start handshake with them (the services' side is
// runtime::await_discovery).

#include <sys/resource.h>
#include <sys/types.h>

#include <cstdint>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "formation/runtime/runtime.h"

namespace formation::cli {

/// One process of a run, as the launcher starts, watches and accounts for it.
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
  bool optional = false;  ///< no part of the run (the live view): its failure is a warning, not the run's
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

/// Parses a --kill NAME@T[+R]; throws std::invalid_argument naming what is wrong.
Kill parse_kill(const std::string& spec);

/// The wall clock (CLOCK_REALTIME) [ns].
std::int64_t wall_ns();

/// Starts p (its argv; stdout and stderr to LOG_DIR/NAME.log, or
/// NAME.restartN.log for a restart); throws if fork fails. p gets SIGTERM if
/// the calling thread (keep it the launcher's main one) dies first.
void spawn(Process& p, const std::string& log_dir);
/// Whether p is still running (reaps it, with its rusage, once it has exited).
bool poll(Process& p);
/// Stops every process still running: SIGINT, then SIGTERM, then SIGKILL,
/// each given grace_s seconds.
void stop_all(std::vector<Process>& ps, double grace_s);

/// CPU time (user + system) a running process has used so far [s] (/proc/PID/stat), if readable.
std::optional<double> cpu_seconds(pid_t pid);
/// Resident memory of a running process [MiB] (/proc/PID/status VmRSS), if readable.
std::optional<double> resident_mib(pid_t pid);
/// The kernel's count of UDP datagrams dropped for a full socket receive
/// buffer (/proc/net/snmp, Udp RcvbufErrors; host-wide), if readable.
std::optional<std::uint64_t> udp_receive_buffer_errors();
/// CPU and peak memory of each finished process, from the OS (wait4), printed
/// and as summary.json's "resources"; `run_wall` [s] the run's wall duration.
nlohmann::json resources_of(const std::vector<Process>& ps, double run_wall);

/// The words of a --launch-prefix template for a process on robot `robot`.
std::vector<std::string> launch_prefix(const std::string& tmpl, std::size_t robot);

/// How the run started (the leader's launcher's start handshake).
struct RunStart {
  std::int64_t epoch_ns = 0;
  double discovery_seconds = 0.0;    ///< until every process had matched its peers (or the limit)
  std::vector<std::string> missing;  ///< processes that had not when the run started
};

/// The names under which a process announces itself in the start handshake:
/// its nodes' (formation_group), or its own; none if it takes no part.
std::vector<std::string> handshake_names(const Process& p);

/// Secured, a participant whose handshake stalled gets further chances with a
/// fresh one (in Fast DDS 2.9 a pair of participants sometimes never completes
/// its PKI-DH handshake, nothing logged). check() restarts each of `ps` with a
/// handshake name in `missing` once `elapsed` passes every_seconds, again
/// after each further every_seconds while some are missing, up to kMaxRounds
/// rounds; every_seconds <= 0 never restarts.
///
/// A restarted process's dead self stays matched at its peers until its lease
/// ends, and a peer whose match was only with it would not know: so each
/// restarted process gets a hold of hold_seconds (wall; runtime::hold_file in
/// start_dir: it announces itself no earlier), is not restarted again before
/// its hold and a further every_seconds have passed, and the start waits for
/// it (holds_end); hold_seconds <= 0 holds nothing.
class StallRestarts {
 public:
  static constexpr int kMaxRounds = 3;
  StallRestarts(double every_seconds, std::string logs, std::string start_dir = {}, double hold_seconds = 0.0)
      : every_(every_seconds), logs_(std::move(logs)), dir_(std::move(start_dir)), hold_(hold_seconds) {}
  void check(std::vector<Process>& ps, const std::vector<std::string>& missing, double elapsed);
  int rounds() const { return rounds_; }
  /// [s] the elapsed time at which the last hold given ends; 0 before any.
  double holds_end() const { return holds_end_; }

 private:
  double every_;
  std::string logs_, dir_;
  double hold_;
  int rounds_ = 0;
  double holds_end_ = 0.0;
  std::map<std::string, double> not_before_;  ///< [s] per process: no restart before (its hold, then every_)
};

/// The leader's launcher's side of the start handshake (runtime::await_discovery):
/// waits until every process, its own (`ps`) and other hosts' (`remote`), has
/// announced it matched its peers (extras do not take part), at most `limit`
/// wall seconds, then sets the epoch 0.3 s ahead. One of its own processes
/// failing meanwhile sets `failed`. With `restart_after` > 0, its own
/// processes not matched by then are restarted (StallRestarts: a new
/// participant, new discovery and authentication with every peer), each held
/// `hold` seconds, and the start waits past `limit` for the last hold to end.
/// remote_ready, when given, says which of `remote` are ready (their hosts'
/// launchers report them over DDS) instead of dir. The caller publishes the
/// epoch (runtime::publish_epoch), once it has checked the hosts' clocks.
using RemoteReady = std::function<std::vector<std::string>()>;
RunStart start_run(std::vector<Process>& ps, const std::vector<std::string>& remote, const std::string& dir,
                   double limit, double restart_after, double hold, const std::string& logs, bool& failed,
                   const RemoteReady& remote_ready = {});

/// Where another host's launcher learns the run's start: the shared start
/// directory (runtime::read_epoch) or the leader's announcement over DDS;
/// nullopt until it is set. May throw (the leader refused the run).
using EpochSource = std::function<std::optional<runtime::RunEpoch>()>;
/// Another host's launcher (--host j > 0): waits for the leader's start at
/// most `limit` wall seconds, polling `source` every 20 ms. A start left from
/// an earlier, finished run (its epoch over `run_wall` seconds ago) is not
/// this run's: it waits for the leader to clear it. A process of its own
/// failing meanwhile sets `failed`. Its own processes not announced in `dir`
/// (runtime::ready_nodes) are restarted as start_run does (restart_after),
/// counted from when leader_here() first holds (the leader's host has
/// announced the run: before, nobody can match).
std::optional<runtime::RunEpoch> await_leader_start(std::vector<Process>& ps, const EpochSource& source,
                                                    const std::function<bool()>& leader_here, double run_wall,
                                                    double limit, const std::string& dir, double restart_after,
                                                    double hold, const std::string& logs, bool& failed);

}  // namespace formation::cli
