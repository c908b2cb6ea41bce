#pragma once
// A robot's command rule (the executor's, and the simulated robot's in
// `formation sim`): which command it moves with over each control step.
// Commands are taken newest first (a zero-order hold of the newest command
// that has reached the robot; one not newer than the newest taken is refused,
// counted), saturated to the robot's limits (counted), and stopped by the
// command watchdog when none has come for the timeout. Beyond the paper, which
// assumes every command arrives on time and within the robot's limits.

#include <cstddef>
#include <cstdint>
#include <utility>
#include <deque>
#include <optional>

#include "formation/core/model.h"
#include "formation/core/watchdog.h"

namespace formation::loop {

class CommandHold {
 public:
  enum class Offer {
    kAccepted,
    kStale,      ///< for a step older than the newest taken (late and overtaken)
    kDuplicate,  ///< a second command for the newest step taken
    kInvalid,    ///< a non-finite velocity or time
  };
  /// What the robot moves with over one step.
  struct Applied {
    core::Velocity u = core::Velocity::Zero();  ///< (v [m/s], omega [rad/s])
    bool on_time = false;    ///< the command for exactly that step was in
    bool saturated = false;  ///< the command in force was beyond the limits
    bool stopped = false;    ///< the watchdog stopped the robot
  };

  /// v_max, omega_max > 0 (infinity: no limit); timeout > 0 [s]; start [s]:
  /// when the robot's run (or its restart) begins, counted as an arrival.
  CommandHold(double v_max, double omega_max, double timeout, double start = 0.0);

  /// The command for control step `step`, arrived at sim time `at` [s].
  Offer offer(std::size_t step, const core::Velocity& u, double at);
  /// Over step k, [k Tc, (k + 1) Tc), ending at t_end [s] (the watchdog's time):
  /// the newest command taken for a step up to k (commands for later steps
  /// wait), else the one in force.
  Applied for_step(std::size_t k, double t_end);
  /// Acting on arrival: the newest command taken, whatever its step, at t [s].
  Applied newest(double t);
  /// Restarts at sim time t (a robot joining later than 0, or its executor
  /// back after a restart): the watchdog counts from t, commands for steps
  /// before `first` are stale (those pending dropped), and nothing is in force.
  void restart(std::size_t first, double t);

  std::uint64_t accepted() const { return accepted_; }
  std::uint64_t refused() const { return refused_; }
  /// Steps moved on a saturated command.
  std::uint64_t saturated_steps() const { return saturated_steps_; }
  /// Times the watchdog stopped the robot.
  std::uint64_t watchdog_stops() const { return watchdog_.stops(); }

 private:
  Applied apply(double t_end);

  double v_max_, omega_max_;
  core::CommandWatchdog watchdog_;
  /// Taken, not yet in force, in increasing step order (only newer ones are taken).
  std::deque<std::pair<std::size_t, core::Velocity>> pending_;
  std::optional<std::size_t> newest_;              ///< step of the newest command taken
  core::Velocity in_force_ = core::Velocity::Zero();
  bool in_force_saturated_ = false;
  std::optional<std::size_t> refuse_before_;
  std::uint64_t accepted_ = 0, refused_ = 0, saturated_steps_ = 0;
};

}  // namespace formation::loop
