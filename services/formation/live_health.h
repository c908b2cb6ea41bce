#pragma once
// `formation run`'s live view of its processes while the run goes on: each
// process's newest heartbeat, and from two snapshots the rates a failing run
// shows first (the estimator's missed cycles, the cameras' frames, the
// executors' refused or late commands), for the progress lines.

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace formation::cli {

/// One process's counters from its heartbeat, at its simulated time [s].
struct HealthSnapshot {
  double sim_time = 0.0;
  std::uint64_t published = 0;
  std::uint64_t rejected = 0;
  std::uint64_t missed = 0;  ///< missed deadlines (the executors': late commands)
};
/// By process name (runtime::node_name): "estimator", "vision1", "executor2", ...
using HealthSnapshots = std::map<std::string, HealthSnapshot>;

/// Rates over the interval between two snapshots (fractions; nullopt: no
/// process of that kind reported twice with time between).
struct LiveRates {
  std::optional<double> estimator_missed;  ///< the worst estimator's missed cycles per cycle
  std::string worst_estimator;             ///< its name (decentralized: one per follower's host too)
  std::optional<double> frames;            ///< the lowest camera's frames per step
  std::string lowest_camera;
  std::optional<double> commands_bad;      ///< the worst executor's (refused + late) per step
  std::string worst_executor;
};

/// tc [s]: the control period (steps per simulated second = 1 / tc).
LiveRates live_rates(const HealthSnapshots& before, const HealthSnapshots& now, double tc);

/// "estimator missed 0.5 %, frames 99.8 % (lowest vision2), commands refused or late 0.2 % (executor1)";
/// "no heartbeats yet" when nothing is known.
std::string to_string(const LiveRates& r);

/// Reads the run's heartbeats over DDS (a participant of its own in the run's
/// partition: it writes nothing, so nobody waits for it). Without transport
/// support, or when it cannot join (a secured run without a tool identity),
/// snapshots() stays empty.
class LiveHealth {
 public:
  struct Options {
    int domain = 0;
    std::uint32_t run = 0;
    std::size_t followers = 0;
    bool udp_only = false;
    std::vector<std::string> interfaces;  ///< transport::ParticipantConfig::interfaces
    std::string discovery_server;
    std::string security;  ///< the run's security directory; the tool identity is used
    /// Non-empty: no participant, for this reason (this host may not read the heartbeats).
    std::string not_read;
  };
  explicit LiveHealth(const Options& options);
  ~LiveHealth();
  HealthSnapshots snapshots() const;
  /// Options::not_read: why this launcher reads no heartbeats, or empty.
  const std::string& not_read() const { return not_read_; }

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  std::string not_read_;
};

}  // namespace formation::cli
