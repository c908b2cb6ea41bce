#pragma once
// The motion executor of one robot: applies velocity commands through a Driver
// and publishes the robot's true pose every control period.

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "formation/core/model.h"
#include "formation/loop/command_gate.h"
#include "formation/loop/command_hold.h"
#include "formation/loop/leader_loop.h"
#include "formation/loop/link.h"
#include "formation/loop/plant.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"

namespace formation {

/// Drives a robot: the interface a real base implements.
class Driver {
 public:
  virtual ~Driver() = default;
  /// Applies u = (v [m/s], omega [rad/s]) for dt simulated seconds.
  virtual void apply(const core::Velocity& u, double dt) = 0;
  /// The robot's pose in the world frame.
  virtual core::Pose pose() const = 0;
};

/// The shipped driver: the unicycle integrated exactly (constant-velocity arcs).
/// With a state file it behaves like a real base across executor restarts:
/// the robot's pose outlives the process (saved after every step, atomically),
/// and a restarted executor finds the robot where it stopped.
class SimulatedUnicycle : public Driver {
 public:
  /// p0: the pose at t = 0, used unless state_file holds a saved one.
  SimulatedUnicycle(const core::Pose& p0, std::string state_file);
  ~SimulatedUnicycle() override;
  SimulatedUnicycle(const SimulatedUnicycle&) = delete;
  SimulatedUnicycle& operator=(const SimulatedUnicycle&) = delete;
  void apply(const core::Velocity& u, double dt) override;
  core::Pose pose() const override { return pose_; }
  /// Whether the pose came from the state file (a restart).
  bool resumed() const { return resumed_; }

 private:
  void save();

  core::Pose pose_;
  std::string state_file_;
  struct StateRecord* state_ = nullptr;  ///< the mapped state file
  bool resumed_ = false;
};

/// When a command takes effect.
enum class Actuation {
  /// Command k (stamped t_k) drives the robot over [t_k, t_k + Tc), whenever it
  /// arrived within that period: the paper's no-delay assumption, and the
  /// in-process simulator's discretisation, independent of process scheduling.
  /// A command that has not arrived by t_k + Tc is late: the previous one holds.
  kIdeal,
  /// A command acts from its arrival (zero-order hold, integrated every
  /// Tc / substeps): what a real base does, transport and scheduling delays included.
  kOnArrival,
};

struct ExecutorConfig {
  runtime::ServiceOptions service;
  int robot = 0;  ///< 0 = leader, 1..q followers
  Actuation actuation = Actuation::kIdeal;
  int substeps = 5;  ///< integration steps per control period (kOnArrival)
  /// The simulated robot's state file (see SimulatedUnicycle); empty: none.
  std::string state_file;
  /// Seed of the simulated robot's wheel slip (the scenario's plant; keyed as
  /// `formation sim --seed` keys trial 1's).
  std::uint64_t seed = 1;

  std::optional<std::string> validate() const;
};

class ExecutorNode {
 public:
  /// Loads the scenario and creates the DDS entities; throws on failure.
  /// shared: a participant that hosts other robots' nodes too (formation_group),
  /// null: one of its own. listen: its heartbeat also listens (one node per
  /// participant needs to: Heartbeat).
  explicit ExecutorNode(const ExecutorConfig& config, std::shared_ptr<transport::Participant> shared = nullptr,
                      bool listen = true);
  /// Runs the scenario's steps (or until a stop request); returns the exit code.
  int run();

  // The steps of run(), for a process that drives many nodes from one thread
  // (formation_group). One caller; the command listener runs concurrently.

  /// Discovery and the run's start handshake (blocks until the run starts).
  void start();
  /// Before the first step: the run (or a restart) joins at step first.
  void begin(std::size_t first);
  /// At t_k = k Tc: publishes the robot's pose (and, every 0.5 s simulated, the node's heartbeat).
  void publish_step(std::size_t k);
  /// At t_k + Tc (Actuation::kIdeal): applies step k's command over [t_k, t_k + Tc).
  void apply_step(std::size_t k);
  /// At each of the substeps of a period (Actuation::kOnArrival): applies the
  /// newest command (or a watchdog stop) over Tc / substeps.
  void apply_substep();
  /// The last heartbeat and the node's report on stdout.
  void finish();
  const runtime::SimClock& clock() const { return clock_; }
  Actuation actuation() const { return cfg_.actuation; }
  double tc() const { return sc_.tc; }
  std::size_t steps() const { return sc_.steps(); }
  int substeps() const { return cfg_.substeps; }

 private:
  void on_command(const msg::VelocityCommand& c, const transport::Guid& writer);
  /// Passes c's writer through the gate (mutex_ held): false when it is not the run's estimator.
  bool gate(const msg::VelocityCommand& c, const transport::Guid& writer);
  /// u, or a stop while the gate holds a conflict stop.
  core::Velocity gated(const core::Velocity& u);
  void publish_pose(double t);
  /// The node's heartbeat stamped t, with its counters (published poses, late commands).
  void publish_health(double t);
  struct Command {
    std::size_t step;
    core::Velocity u;
  };
  /// Puts a command into the rule, arrived at sim time `at` (mutex_ held).
  void offer(const Command& c, double at);
  /// This executor over step k under executor faults (lockstep only).
  netem::ExecutorPhase phase_at(std::size_t k) const {
    return netem::executor_phase(participant_->config().faults, static_cast<std::uint32_t>(cfg_.robot), k, sc_.tc);
  }
  /// Counts what the command rule applied (saturation, watchdog stop) and returns its velocity.
  core::Velocity applied(const loop::CommandHold::Applied& a, std::uint64_t stops_before);
  /// Drives the robot with u for dt [s] within period k (its wheels slip:
  /// loop::WheelSlip) and adds u to what the next pose reports applied.
  void move(const core::Velocity& u, double dt, std::size_t k);

  ExecutorConfig cfg_;
  scenario::Scenario sc_;
  std::uint32_t command_source_;  ///< the Stamp source (and health topic's robot) of its commands' estimator
  runtime::SimClock clock_;
  std::unique_ptr<Driver> driver_;
  /// The simulated base's wheel slip (the scenario's plant.velocity_noise_sd).
  loop::WheelSlip slip_;
  std::mutex mutex_;
  /// The command rule (loop::CommandHold, as `formation sim`'s robots): newest
  /// first, saturated to the robot's limits, stopped by the watchdog.
  loop::CommandHold hold_;
  /// Who may command this robot (loop::CommandGate): the participant writing the estimator's health topic.
  loop::CommandGate gate_;
  /// Lockstep: the command link's fault in whole steps, the commands in
  /// flight on it, and the newest step received from the estimator.
  loop::Link cmd_link_;
  netem::DelayLine<Command> cmd_line_;
  long received_ = -1;
  std::condition_variable command_in_;
  /// By control step, the pending commands' source stamps and arrival times [wall ns].
  std::map<std::size_t, std::pair<std::uint64_t, std::uint64_t>> arrivals_;
  /// The command the next pose results from (RobotPose::applied_command_ns, command_arrival_ns).
  std::pair<std::uint64_t, std::uint64_t> applied_{0, 0};
  /// Integral of the velocity applied since the last pose [m, rad] over moved_time_ [s]
  /// (RobotPose::applied_v, applied_omega: its mean).
  core::Velocity moved_ = core::Velocity::Zero();
  double moved_time_ = 0.0;
  core::Velocity last_moved_ = core::Velocity::Zero();
  int moves_ = 0;  ///< since the last pose
  transport::HealthCounters counters_;
  std::uint64_t late_ = 0;
  transport::Stamper stamp_;
  std::shared_ptr<transport::Participant> participant_;
  transport::Writer<msg::RobotPose> pose_writer_;
  transport::Heartbeat heartbeat_;
  /// The estimator's heartbeat: its writer's participant is the run's command
  /// source (each sample's writer is heard by the gate).
  transport::Reader<msg::Health> estimator_health_;
  transport::Reader<msg::VelocityCommand> command_reader_;
};

}  // namespace formation
