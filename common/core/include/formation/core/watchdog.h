#pragma once
// The executor's command watchdog (an addition to the paper, which assumes
// every command arrives): a robot that has received no command for longer than
// the scenario's command_timeout stops until a command arrives again. One rule
// for the executor service and the in-process simulator.

#include <cassert>
#include <cmath>
#include <cstdint>

#include "formation/core/model.h"

namespace formation::core {

class CommandWatchdog {
 public:
  /// timeout > 0 [s]; `start` [s, sim time]: when the robot's run (or its
  /// restart) begins, counted as an arrival so that it does not start stopped.
  explicit CommandWatchdog(double timeout, double start = 0.0) : timeout_(timeout), last_arrival_(start) {
    assert(timeout > 0.0 && std::isfinite(start));
  }
  /// A command was accepted at t [s, sim time].
  void arrived(double t) { last_arrival_ = t; }
  /// Restarts the count at t (a run that joins later than 0).
  void reset(double t) {
    last_arrival_ = t;
    stopped_ = false;
  }
  /// What the robot moves with at t: u, or a stop when the last command came
  /// more than the timeout before t (by more than a nanosecond: times computed
  /// as k Tc then compare as the periods they count).
  Velocity guard(const Velocity& u, double t) {
    const bool silent = t - last_arrival_ > timeout_ + 1e-9;
    stops_ += silent && !stopped_;
    stopped_ = silent;
    return silent ? Velocity::Zero() : u;
  }
  /// Whether the last guard stopped the robot.
  bool stopped() const { return stopped_; }
  /// How many times guard went from moving to stopped.
  std::uint64_t stops() const { return stops_; }

 private:
  double timeout_;
  double last_arrival_;
  bool stopped_ = false;
  std::uint64_t stops_ = 0;
};

}  // namespace formation::core
