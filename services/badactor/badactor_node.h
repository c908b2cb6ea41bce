#pragma once
// A misbehaving participant, for fault tests: it publishes, on every topic the
// services read, samples no correct node sends (NaN, +-inf, 1e300, angles
// beyond pi, unknown robot ids, stale and far-off stamps). Every one of them
// must be refused and counted; none may crash a process or reach an estimate.

#include <memory>
#include <optional>
#include <vector>
#include <string>

#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"

namespace formation {

struct BadActorConfig {
  runtime::ServiceOptions service;
  double rate = 100.0;  ///< bursts per wall second (each burst: one bad sample per topic)
  /// >= 0: a rogue commander instead: plausible commands to this robot, as the
  /// estimator would send them (source 0, stamped at each step), every Tc
  /// from simulated time rogue_from on, from a writer of its own.
  int rogue_robot = -1;
  double rogue_from = 0.0;  ///< [s] simulated
  /// > 0: a forger instead: heartbeats claiming this node id (e.g. 1001,
  /// executor 1) with rejected = 777, on the claimed process's health topic
  /// if DDS Security lets it write there, else on its own identity's.
  std::uint32_t forge_node = 0;

  std::optional<std::string> validate() const;
};

class BadActorNode {
 public:
  /// The bad actor mostly impersonates the legitimate writer of what it sends
  /// (a faulty node), so that the receivers' value checks are what is tested;
  /// one sample in five carries this source id instead (not the instance's writer).
  static constexpr std::uint32_t kSource = 900;

  explicit BadActorNode(const BadActorConfig& config);
  int run();

 private:
  /// The i-th bad value: NaN, +inf, -inf, 1e300, -1e300, 4 (beyond pi).
  static double bad_value(std::size_t i);
  /// A time the receivers must refuse: NaN, +-1e300, or stale (well before now).
  double bad_time(std::size_t i, double now) const;
  void burst(std::size_t i, double now);
  /// The rogue commander's loop (rogue_robot >= 0).
  int rogue();
  /// The forger's loop (forge_node > 0).
  int forge();
  /// Refused everything it tried: stays in the run to its end, as an attacker would (an
  /// extra process that leaves before the run ends is a failure of the run).
  int sit_out();
  /// Its start handshake (nothing to match): returns once it knows the run's epoch.
  void join_run();
  /// The writers of the bursts: every robot's topics, one beyond q, setpoints.
  void make_burst_writers();

  BadActorConfig cfg_;
  scenario::Scenario sc_;
  runtime::SimClock clock_;
  transport::Stamper stamp_;
  transport::Participant participant_;
  std::vector<std::unique_ptr<transport::Writer<msg::RobotPose>>> pose_;  ///< by robot topic
  std::vector<std::unique_ptr<transport::Writer<msg::Observations>>> obs_;
  std::vector<std::unique_ptr<transport::Writer<msg::VelocityCommand>>> cmd_;
  std::unique_ptr<transport::Writer<msg::FormationSetpoint>> setpoint_;
};

}  // namespace formation
