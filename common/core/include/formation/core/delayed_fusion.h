#pragma once
// Fusing late measurements at the time they were taken. The paper assumes no
// delay in the transmission of eta (Sec. II-C) and fuses every measurement on
// arrival as if it were current; with a delayed link that fuses stale angles
// as fresh ones. DelayAwareEkf keeps, for the last `history` control steps,
// each step's prior (state, covariance), the inputs applied over it and the
// measurement fused at it; a measurement taken at an earlier step j is fused
// at j and the filter re-propagated through the stored inputs to the current
// step. For the EKF this is exact: the same operations as if the measurement
// had come on time (the linearisation points downstream of j move with it).
// With no late measurement it performs exactly the FollowerEkf's operations.
// The same history corrects inputs found afterwards to have been other than
// assumed (a robot whose executor died stopped while the filter predicted it
// moving on its commands): revise_follower_input redoes the window, and
// revise_applied puts in, step by step, the velocities the robots report they
// moved with (a late command's step runs on the one before, a watchdog stops
// the robot, a command beyond its limits is saturated).

#include <boost/circular_buffer.hpp>
#include <cstdint>
#include <optional>
#include <vector>

#include "formation/core/ekf.h"

namespace formation::core {

class DelayAwareEkf {
 public:
  enum class Fusion {
    kFused,      ///< fused (at its own step; re-propagated if late)
    kSingular,   ///< the update was refused (singular innovation covariance)
    kTooOld,     ///< taken before the oldest step held: dropped
    kDuplicate,  ///< that step already has a measurement: dropped
    kFuture,     ///< taken after the current step: refused
  };
  enum class Revision {
    kUnchanged,  ///< the step's inputs were those reported: nothing redone
    kRevised,    ///< replaced, and the time updates from that step redone
    kTooOld,     ///< before the oldest step held: dropped
    kNotYet,     ///< no time update over that step yet (at >= step()): nothing to revise
  };
  struct Stats {
    std::uint64_t on_time = 0;   ///< fused at the current step
    std::uint64_t late = 0;      ///< fused at an earlier step
    std::uint64_t too_old = 0;
    std::uint64_t duplicate = 0;
    std::uint64_t replayed_steps = 0;  ///< predict/update steps redone (late measurements, revised inputs)
    std::uint64_t revised = 0;         ///< revise_applied calls that changed a step's inputs
  };

  /// filter: at control step `step` (its state is the prior s(step|step-1));
  /// history >= 1: how many steps back a measurement may be fused.
  DelayAwareEkf(const FollowerEkf& filter, std::size_t history, std::size_t step = 0);

  /// Measurement y = (psi, beta) taken at control step `taken_at` (<= step()).
  Fusion fuse(std::size_t taken_at, const Output& y);

  /// Time update from step() to step() + 1 with the inputs applied over it
  /// (as FollowerEkf::predict; g = input_matrix(state(), d)).
  Linearization predict(const InputMatrix& g, const Velocity& u_f, const Velocity& u_l);

  /// The follower applied u_f over every step from `from` to the current one,
  /// not what predict() was told: the time updates from there are redone with
  /// it (the leader's inputs and the measurements fused since as stored).
  /// A `from` older than the history revises from the oldest step held and
  /// returns false; from >= step() changes nothing (true: no time update from there yet).
  bool revise_follower_input(std::size_t from, const Velocity& u_f);
  /// The same for the leader: it applied u_l over every step from `from` on
  /// (its executor died and its robot stood while predict() was told it moved).
  bool revise_leader_input(std::size_t from, const Velocity& u_l);

  /// The velocities the follower (u_f) and the leader (u_l) report they moved
  /// with over control step `at`, [at, at + 1) (each [m/s, rad/s]; nullopt: not
  /// reported). Where one differs from what predict() was given by more than
  /// tol in a component, it replaces it and the time updates from `at` on are
  /// redone (the measurements fused since as stored).
  Revision revise_applied(std::size_t at, const std::optional<Velocity>& u_f, const std::optional<Velocity>& u_l,
                          double tol = 1e-9);

  /// Restarts at control step `step` from s0 = s(step|step-1), P0 (the history is dropped).
  void reset(const State& s0, const Eigen::Matrix3d& p0, std::size_t step);

  std::size_t step() const { return first_ + slots_.size() - 1; }
  const State& state() const { return f_.state(); }
  const Eigen::Matrix3d& covariance() const { return f_.covariance(); }
  const FollowerEkf& filter() const { return f_; }
  const Stats& stats() const { return stats_; }

 private:
  struct Slot {
    State prior_s;
    Eigen::Matrix3d prior_p;
    std::optional<Output> y;
    Velocity u_f = Velocity::Zero(), u_l = Velocity::Zero();  ///< applied over [step, step + 1)
  };

  /// Back to the prior of slots_[start] and forward through every slot since
  /// (update with its measurement, predict with its inputs). A measurement
  /// the update now refuses is dropped from its slot. Returns whether
  /// slots_[start]'s measurement (if any) was fused.
  bool replay(std::size_t start);
  /// Sets one input (slot member `which`) to u over every step from `from` and replays.
  bool revise_input_from(std::size_t from, Velocity Slot::*which, const Velocity& u);

  FollowerEkf f_;
  std::size_t first_;       ///< step of slots_.front()
  /// slots_.back() is the current step; history + 1 slots, allocated once
  /// (a deque would allocate and free a block every few steps).
  boost::circular_buffer<Slot> slots_;
  Stats stats_;
};

/// What a robot reports it moved with over control step [step, step + 1).
struct AppliedReport {
  std::size_t step;
  Velocity u;  ///< (v [m/s], omega [rad/s])
};

/// Puts a follower's reports and the leader's (each in step order) into the
/// follower's filter, step by step (DelayAwareEkf::revise_applied, with both
/// where both report a step); returns how many steps' inputs they changed.
std::size_t revise_applied(DelayAwareEkf& filter, const std::vector<AppliedReport>& follower,
                           const std::vector<AppliedReport>& leader);

/// Steps from issue to action of a command delayed by `delay` [s]: it acts from
/// the first control step whose start (plus half a period) it has reached.
std::size_t action_lag(double delay, double tc);

/// The inputs a robot applies when its commands take `lag` control steps to
/// act (a delayed command link): u(m) = the command issued at m - lag, zero
/// before the first one has arrived.
class InputDelay {
 public:
  explicit InputDelay(std::size_t lag = 0) : lag_(lag), issued_(lag + 1) {}
  /// Records the command issued at the next step (0, 1, 2, ...).
  void issue(const Velocity& u);
  /// The input applied over step m, for m at or after the last step issued
  /// (the current one and the lag steps ahead a forecast reads).
  Velocity applied(std::size_t m) const;
  std::size_t lag() const { return lag_; }

 private:
  std::size_t lag_;
  std::size_t first_ = 0;  ///< step of issued_.front()
  boost::circular_buffer<Velocity> issued_;  ///< the last lag + 1 commands
};

/// The state forecast from step k to step k + lag: steps of the model
/// (relative_step, Sec. III-E) through the inputs already on their way. A command computed
/// now acts at k + lag; the law is applied to this forecast (a predictor).
State forecast(const State& s, std::size_t k, const InputDelay& follower, const InputDelay& leader, double d, double tc,
               Discretization how = Discretization::kExact);

}  // namespace formation::core
