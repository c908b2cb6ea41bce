#pragma once
// Active sensing: a leader that manoeuvres to keep the followers' range
// observable (docs/model.md, "Active sensing"). On a straight tract det J =
// (psi_dot + omega_L) / rho collapses and the range is unobservable (Sec.
// III-D); bearing-only localisation's answer is an observer that turns. When
// the planned motion leaves a follower's range unobservable (|det J| under the
// planned input below det_j_threshold) or its relative range uncertainty
// sigma_rho / rho_hat is above on_range_sd, the leader adds a bounded turn
// rate to its planned omega_L, within a corridor around its planned path
// (cross-track and heading bounds, speed unchanged), and takes it off once the
// plan observes every follower and each one's uncertainty is below
// off_range_sd. Either policy steers back to the planned path all the time.
//
//  - kWeave (the baseline): omega_L += A cos(2 pi t / T) while on.
//  - kRecedingHorizon: every `replan` seconds it tries excitations in
//    [-A, A], predicts each follower's filter over `horizon` under each (the
//    EKF's own time and measurement updates at the predicted state, the law
//    driving the follower), and keeps the one that leaves the smallest sum of
//    log relative range variances log(P_rho / rho^2) plus deviation_weight
//    times the squared predicted cross-track over the corridor; a candidate whose
//    predicted path leaves the corridor is not taken.
//
// The deviation is the flown path's from the planned one as the leader's own
// dead reckoning has them (both integrated from the commands: no truth).
// Pure: Eigen and formation::core only, no DDS, no clock, no printing.

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/model.h"

namespace formation::loop {

struct ActiveSensingConfig {
  enum class Policy { kOff, kWeave, kRecedingHorizon };
  Policy policy = Policy::kOff;
  /// |det J| under the planned input (the law driving each follower) below
  /// which the plan leaves a range unobservable and it starts, >= 0 (0: only
  /// the uncertainty starts it). The filter's own sigma_rho is slow to show
  /// it: an overconfident filter on a straight tract (its NEES above the band)
  /// would not ask.
  double det_j_threshold = 0.05;
  double on_range_sd = 0.02;       ///< sigma_rho / rho_hat of any follower above which it starts, in (0, 1]
  double off_range_sd = 0.01;      ///< of every follower below which it stops, in (0, on_range_sd]
  double max_excitation = 0.5;     ///< [rad/s] the largest |omega_L - planned omega_L|, > 0
  double corridor = 0.05;          ///< [m] the largest cross-track from the planned path, > 0
  double heading_bound = 0.3;      ///< [rad] the largest heading difference from the planned path, in (0, pi/2)
  double weave_period = 2.0;       ///< [s] kWeave: the turn-rate wave's period, >= 4 tc
  double horizon = 0.6;            ///< [s] kRecedingHorizon: how far each candidate is predicted, >= replan
  double replan = 0.1;             ///< [s] kRecedingHorizon: how often it chooses, >= tc
  double deviation_weight = 0.05;  ///< kRecedingHorizon: the cost of a cross-track of one corridor, >= 0
  /// Steering back to the planned path: natural frequency [rad/s] of the
  /// heading/cross-track feedback (damping 0.7), > 0.
  double return_bandwidth = 1.0;
  /// The followers' limits (v_max [m/s], omega_max [rad/s]; the scenario's
  /// `limits`, not a field of its own): kRecedingHorizon does not take an
  /// excitation whose predicted commands ask a follower more beyond them than
  /// the plan's would (a saturated follower leaves the formation).
  core::Velocity follower_limits = core::Velocity::Constant(std::numeric_limits<double>::infinity());

  bool enabled() const { return policy != Policy::kOff; }
  /// The first field out of range, named as in the scenario (leader.active_sensing.<field>).
  std::optional<std::string> validate(double tc) const;
};

/// What the policy knows of one follower this step.
struct FollowerOutlook {
  /// Its filter now: centralized, predicted to this step; decentralized, as
  /// its host last published it (loop::RemoteOutlook, s_hat(k-1|k-1)).
  const core::FollowerEkf* filter = nullptr;
  core::Setpoint desired = core::Setpoint(1.0, 0.0);
  bool driven = true;  ///< false: lost or settling (it stands; its range does not count)
};

/// The run's figures (for summary.json).
struct ActiveSensingStats {
  std::uint64_t steps = 0, on_steps = 0;
  double cross_track_sq = 0.0;                      ///< sum over steps of the cross-track squared [m^2]
  double planned_length = 0.0, flown_length = 0.0;  ///< [m]
  double along_track = 0.0;  ///< [m] the flown path's end ahead (+) or behind (-) the planned one's, along it
  double cross_track_rms() const;
  /// The flown path's length over the planned path's length up to where the
  /// flown one got to (1: not longer; 1 if nothing planned moved).
  double path_length_ratio() const;
  double on_fraction() const;
};

/// The step just commanded (command() or hold()), for the record and the view.
struct ActiveSensingStep {
  core::Velocity planned = core::Velocity::Zero();  ///< the plan's input of the step (zero while held)
  core::Pose planned_pose;   ///< [m, rad] the planned path at the step's start, world frame (dead-reckoned)
  double cross_track = 0.0;  ///< [m] of the flown path from the planned one there, left positive
  bool on = false;           ///< the excitation was on over the step
};

class ActiveSensing {
 public:
  /// tc: the control period [s]; ctrl: the followers' law (to predict their
  /// motion); start: the leader's pose at step 0 (world frame), where both the
  /// planned and the flown path begin.
  ActiveSensing(const ActiveSensingConfig& config, double tc, const core::ControllerConfig& ctrl,
                const core::Pose& start = core::Pose());

  /// The leader's input over this step: planned plus the excitation and the
  /// steering back, |omega - planned omega| <= max_excitation, v unchanged.
  core::Velocity command(const core::Velocity& planned, const std::vector<FollowerOutlook>& followers);
  /// A step the leader stands (held): the planned path waits with it.
  void hold();

  bool on() const { return on_; }
  double cross_track() const;    ///< [m] of the flown path from the planned one, left positive
  double heading_error() const;  ///< [rad] flown minus planned heading
  const ActiveSensingStats& stats() const { return stats_; }
  const ActiveSensingStep& last() const { return last_; }

 private:
  double steer_back(double v, double cross, double heading) const;
  double choose(const core::Velocity& planned, const std::vector<FollowerOutlook>& followers) const;
  void advance(const core::Velocity& planned, const core::Velocity& flown);

  ActiveSensingConfig cfg_;
  double tc_;
  core::FormationController ctrl_;
  core::Pose planned_, flown_;  ///< dead-reckoned from the start, both
  bool on_ = false;
  std::uint64_t on_steps_ = 0;    ///< since it came on (the weave's phase)
  std::uint64_t since_plan_ = 0;  ///< steps since the last choice
  double excitation_ = 0.0;       ///< [rad/s] the chosen one
  ActiveSensingStats stats_;
  ActiveSensingStep last_;
};

}  // namespace formation::loop
