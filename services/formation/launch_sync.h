#pragma once
// A run across hosts with nothing shared but the network: each host's
// `formation run --host N` finds the others over DDS (formation/launch/*
// topics, idl/formation.idl), the leader's launcher measures every host's clock
// against its own (four-timestamp exchanges), refuses a host too far off, and
// announces the run's start with each host's measured correction.

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "formation/runtime/clock_sync.h"

namespace formation::cli {

/// FNV-1a 64 of a file's bytes: the scenario digest the hosts compare (every
/// host must run the leader's scenario); throws std::runtime_error naming an unreadable file.
std::uint64_t file_digest(const std::string& path);

/// An error when host `host`'s clock, as measured (e), is no fit for the run:
/// further than max_offset_s [s] off the leader's (a host that far off runs no
/// clock synchronisation, and one that starts mid-run would step its clock
/// under the run's correction), or its offset not measured to within
/// tolerance_s (the exchanges' spread: a congested or slow link). Names the
/// host, the offset and what to do (chrony or PTP, docs/deploy.md); nullopt
/// when it is fit.
std::optional<std::string> check_clock_offset(std::size_t host, const runtime::ClockEstimate& e, double tolerance_s,
                                              double max_offset_s);

/// A host's clock as summary.json reports it: the offset and drift measured
/// before the start (what its processes were corrected with), and over the
/// whole run (exchanges continue at 1 Hz): the drift fitted then, the offset
/// at the end and how far it is from the correction's prediction.
struct HostClockReport {
  runtime::ClockEstimate at_start;
  std::optional<runtime::ClockEstimate> over_run;
};

/// The run's launcher announcements, as one launcher sees them.
struct LeaderAnnouncement {
  std::uint32_t run = 0;
  std::string scenario;
  std::uint64_t digest = 0;
  std::int64_t epoch_ns = 0;              ///< 0: not started yet
  std::vector<runtime::ClockMap> clocks;  ///< entry j: host j's correction (epoch set)
  std::string refused;
};

/// The run this host's launcher joins among the leader announcements heard:
/// the one of its scenario (by name) that was not refused; nullopt while there
/// is none. Throws std::runtime_error when the leader runs another version of
/// the file (its digest differs) or two runs of it are announced (--run-id
/// chooses then).
std::optional<std::uint32_t> choose_run(const std::map<std::uint32_t, LeaderAnnouncement>& announcements,
                                        const std::string& scenario, std::uint64_t digest);

class LaunchLink;
/// Waits (at most limit_s wall seconds, or a stop request) for the leader's
/// announcement of this scenario's run (choose_run) and returns its id;
/// throws std::runtime_error naming the domain when none comes.
std::uint32_t await_announcement(const LaunchLink& link, const std::string& scenario, std::uint64_t digest, int domain,
                                 double limit_s = 60.0);

/// One launcher's link to the others over DDS (a participant of its own on
/// the run's domain, default partition; topics formation/launch/leader,
/// host<j>, clock_probe and clock_reply<j>, one writer each, deploy/TOPICS.md). The leader's (host 0) probes every
/// other host's clock from a thread of its own, every 50 ms until start() and
/// every second after; another host's answers each probe on the DDS listener
/// thread, stamping its arrival and its reply with its own clock.
class LaunchLink {
 public:
  struct Options {
    int domain = 0;
    bool udp_only = false;
    std::string discovery_server;
    std::size_t host = 0;   ///< this launcher's robot (0: the leader's)
    std::size_t hosts = 1;  ///< robots of the run, leader included (q + 1)
    /// DDS Security material (make_security.sh's DIR): the launcher takes
    /// identity launcher<host> from its host's bundle; empty: unsecured.
    std::string security;
    std::vector<std::string> interfaces;  ///< transport::ParticipantConfig::interfaces
  };
  /// Throws std::runtime_error when DDS cannot be joined (or without transport support).
  explicit LaunchLink(const Options& options);
  ~LaunchLink();

  /// Publishes this launcher's status (host 0: the run's announcement). Ready
  /// names: a host's processes that matched their peers (ignored for host 0).
  void announce(std::uint32_t run, const std::string& scenario, std::uint64_t digest,
                const std::vector<std::string>& ready = {});
  /// Leader: the run's start, each host's clock correction (entry j), or a refusal.
  void start(std::uint32_t run, const std::string& scenario, std::uint64_t digest, std::int64_t epoch_ns,
             const std::vector<runtime::ClockMap>& clocks);
  void refuse(std::uint32_t run, const std::string& scenario, std::uint64_t digest, const std::string& why);

  /// Leader: the names other hosts' launchers report ready for `run`.
  std::vector<std::string> remote_ready(std::uint32_t run) const;
  /// Leader: the exchanges with host j so far.
  std::vector<runtime::ClockExchange> exchanges(std::size_t host) const;
  /// Another host: the leader announcements heard, by run id.
  std::map<std::uint32_t, LeaderAnnouncement> announcements() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace formation::cli
