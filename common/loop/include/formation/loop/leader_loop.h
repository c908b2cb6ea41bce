#pragma once
// The leader's loop, one control step at a time (docs/model.md, "The loop"):
// for each follower its tracker (the EKF (15)-(16) with the history that fuses
// late measurements and redoes steps whose inputs turn out otherwise, its
// standing: tracked, lost, back, settling), the observability monitor
// (13)-(14) and the control law (19)-(20) on the estimate; for the leader the
// hold rule (after a restart it waits until every follower is tracked again).
//
// Pure: Eigen, formation::core and formation::netem (the link faults whose
// delays set the command lags) only; no DDS, no clock, no printing. The
// estimator service gathers each cycle's inputs from its topics, calls step()
// and publishes what it returns; `formation sim` gathers them from its
// simulated cameras and links and calls the very same code.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "formation/core/controller.h"
#include "formation/core/delayed_fusion.h"
#include "formation/core/ekf.h"
#include "formation/core/standing.h"
#include "formation/loop/active_sensing.h"
#include "formation/loop/pairing.h"
#include "formation/netem/netem.h"

namespace formation::loop {

/// Where the followers' trackers and laws run (docs/model.md, "Architectures").
/// Either way a follower's is this library's code: centralized, one
/// LeaderLoop on the leader for every follower, the commands sent to the
/// followers; decentralized, a LeaderLoop of one on each follower's host, fed
/// the leader camera's view-angles and the leader's input over the network,
/// its command applied where it is computed.
enum class Architecture { kCentralized, kDecentralized };
const char* to_string(Architecture a);  ///< "centralized", "decentralized"
/// "centralized" or "decentralized"; nullopt for anything else.
std::optional<Architecture> parse_architecture(const std::string& s);

/// Why a follower is silent this cycle.
enum class Silence {
  kNone,
  kExecutor,        ///< its executor's poses stopped (once heard from)
  kLeaderExecutor,  ///< the leader's executor's poses stopped (once heard from): the leader stands
  kCamera,          ///< its camera's frames or the leader camera's stopped
  kLeaderInput,     ///< decentralized: the leader's input (u_L) stopped reaching the follower's host
  kLeaderCamera,    ///< decentralized, a hold only: the leader camera's frames stopped reaching it
};
const char* to_string(Silence s);

/// Longest wait for a cycle's frames, in control periods after t_k = k Tc:
/// the estimator service's deadline, and the simulator's (a frame delivered
/// later is the next cycle's).
inline constexpr double kFrameWait = 0.6;

/// The lockstep deadline of step k [s]: t_k + kFrameWait Tc. What is due by
/// then is step k's: the estimator's frames and inputs, an executor's command,
/// formation sim's deliveries.
inline double step_deadline(std::size_t k, double tc) { return (static_cast<double>(k) + kFrameWait) * tc; }

/// Whether a sample stamped `stamp` [s] is the cycle's at t = k Tc [s]: stamped
/// at most a quarter period before t (the previous step's is stale; the
/// quarter absorbs the stamps' rounding and clock jitter). The estimator's
/// frames and a camera's poses are judged by it.
inline bool fresh_at(double stamp, double t, double tc) { return stamp >= t - 0.25 * tc; }

/// LoopConfig's defaults, which the estimator service's and formation sim's
/// options start from.
inline constexpr std::size_t kDefaultHistory = 100;
inline constexpr double kDefaultSettleRangeSd = 0.05;
inline constexpr double kDefaultSettleMax = 1.2;
inline constexpr double kDefaultObservableThreshold = 0.05;

/// Steps each filter keeps: `history` when delay-aware, and at least what a
/// silent executor's re-prediction needs (it is noticed lost_timeout [s] after
/// its last pose, plus a late cycle or two).
std::size_t filter_history(bool delay_aware, std::size_t history, double lost_timeout, double tc);

/// Per robot of a loop (0 the leader, then its followers 1..followers): the
/// steps a command takes to act as the delay-aware estimator assumes it
/// (core::action_lag of the command link's nominal delay under `faults`); all
/// 0 for the paper's estimator, and decentralized, where no command crosses a
/// link (each acts the step it is computed).
std::vector<std::size_t> command_lags(Architecture arch, const std::vector<netem::LinkFault>& faults,
                                      std::size_t followers, double tc, bool delay_aware);

struct LoopConfig {
  core::EkfParams ekf;
  Eigen::Matrix3d p0 = Eigen::Matrix3d::Identity() * 1e-2;  ///< P(0|-1), and after a reset
  core::ControllerConfig controller;
  /// Fuse each measurement at the step it was taken and command for the state
  /// forecast to when the command acts (the delay-aware estimator); false:
  /// the paper's, fused on arrival as current.
  bool delay_aware = false;
  /// Steps each filter keeps (>= 1): how far back a late measurement is fused,
  /// and a dead executor's steps re-predicted.
  std::size_t history = kDefaultHistory;
  /// A follower back from lost is re-initialised with its range unobserved
  /// (P = P0): it stands (u_F = 0) while the leader's motion makes the range
  /// observable, until the range's standard deviation is at most
  /// settle_range_sd (in (0, 1]) of the range estimate, or settle_max [s] has
  /// passed. The law's first commands on an unsettled range (metres per
  /// second, far from formation) could send the filter off before it converged.
  double settle_range_sd = kDefaultSettleRangeSd;
  double settle_max = kDefaultSettleMax;
  double observable_threshold = kDefaultObservableThreshold;  ///< |det Jbar| above which the range is flagged observable
  bool control_on_truth = false;       ///< drive the law with the true state (tests, studies)
  /// Compute FollowerStep::sigma_min (the EOJ's smallest singular value, a
  /// diagnostic no rule uses; the estimator publishes it, formation sim's
  /// states.csv has no column for it).
  bool sigma_min = true;
  /// The leader manoeuvring for the followers' range (off by default: the paper's leader).
  ActiveSensingConfig active_sensing;
  /// The leader's pose at step 0 (world frame): where active sensing's planned path starts.
  core::Pose leader_start;

  std::optional<std::string> validate() const;
};

/// One follower's inputs of one cycle.
struct FollowerInputs {
  MeasurementPairing::Taken measured;  ///< from its MeasurementPairing::take(k)
  std::optional<core::State> truth;    ///< from the true poses, where known
  core::Setpoint desired = core::Setpoint(1.0, 0.0);
  Silence silence = Silence::kNone;
  /// Decentralized, with limits.leader_input_timeout or leader_camera_timeout:
  /// that stream silent for longer than its timeout (Liveness::held_by): the
  /// follower stops, its filter goes on, until it is heard again.
  Silence held = Silence::kNone;
  std::size_t last_pose_step = 0;  ///< kExecutor: the step of its executor's newest pose
  /// What its executor reports it moved with over steps before k, in step order.
  std::vector<core::AppliedReport> moved;
};

/// What the loop hears of the leader's robot in a cycle.
struct LeaderMotion {
  /// What its executor reports it moved with over steps before k, in step order.
  std::vector<core::AppliedReport> moved;
  /// Its poses have stopped (Liveness::stood_from): its robot is taken to
  /// stand from this step on (an executor that dies leaves its robot stopped).
  std::optional<std::size_t> stood_from;
};

/// One follower's outputs of one cycle.
struct FollowerStep {
  core::Velocity command = core::Velocity::Zero();  ///< u_F for [k, k + 1) (zero while lost, settling or held)
  core::State estimate = core::State::Zero();       ///< s_hat(k|k)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double det_j = 0.0;      ///< det Jbar (Eq. 13) at the estimate with the inputs expected over [k, k + 1)
  double sigma_min = 0.0;  ///< smallest singular value of the extended output Jacobian (Eq. 14); 0 when not asked for
  std::optional<double> nees;  ///< 3-dof NEES, where the truth is known
  bool lost = false, observable = false, measured = false;
  bool held = false;    ///< stopped this cycle by FollowerInputs::held (not while lost)
  bool driven = false;  ///< after the cycle, the law drives it (not lost, not settling)
};

/// A change a cycle reports, for the caller to log or count.
struct LoopEvent {
  enum class Kind {
    kLost,             ///< follower silent: stopped (repredicted_from: its filter redone stopped)
    kBack,             ///< heard again: filter re-initialised from the fresh measurement, range kept
    kSettled,          ///< its range settled: the law takes it
    kSettleTimedOut,   ///< settling ran out: the law takes it anyway
    kCovarianceReset,  ///< covariance broke (not positive definite): filter restarted with P0
    kLeaderResumes,    ///< after a restart, every follower is tracked: the leader goes on
    kHeld,             ///< decentralized: the leader's input silent (why): stopped until heard again
    kResumed,          ///< the leader's input of a hold heard again (why: the hold's): the law drives it again
  };
  Kind kind = Kind::kLost;
  std::size_t follower = 0;  ///< 1-based; 0 for the leader
  std::size_t step = 0;
  Silence why = Silence::kNone;
  std::optional<std::size_t> repredicted_from;  ///< kLost by kExecutor or kLeaderExecutor: first step redone
  bool whole = true;                            ///< that redo reached back as far as asked
  double range = 0.0, range_sd = 0.0;           ///< the filter's after the change [m]
  std::optional<double> true_range;             ///< [m], where the truth is known
};

/// What the record and the view show of the leader's step (formation sim's
/// rows and the LeaderInput topic alike).
struct LeaderStepInfo {
  core::Velocity commanded = core::Velocity::Zero();  ///< u_L over the step
  bool active = false;                                ///< the leader flies active sensing (the fields below are its)
  bool excitation_on = false;
  double planned_omega = 0.0;  ///< [rad/s] the plan's (commanded's without active sensing)
  core::Pose planned_pose;     ///< the planned path at the step's start, world frame
  double cross_track = 0.0;    ///< [m] of the flown path from it, left positive
};

/// The step a leader commanded ul for: with active sensing (a, after its
/// command() or hold() of the step) its plan and excitation; a == nullptr, ul as planned.
LeaderStepInfo leader_step_info(const ActiveSensing* a, const core::Velocity& ul);

/// Decentralized: what the leader's host knows of each follower's filter, the
/// newest estimate the follower's host published (s_hat(k|k), P(k|k), its
/// setpoint, driven or not), for active sensing's outlook. Pure bookkeeping.
class RemoteOutlook {
 public:
  /// params: the followers' filters' (the scenario's); followers: q; an
  /// estimate older than lost_timeout [s] counts its follower as not driven.
  RemoteOutlook(const core::EkfParams& params, std::size_t followers, double lost_timeout);
  /// Follower i's (0-based) estimate of step `step`; an older one than held is ignored.
  void heard(std::size_t i, std::size_t step, const core::State& s, const Eigen::Matrix3d& p,
             const core::Setpoint& desired, bool driven);
  /// The outlook at step k: each follower as last heard, driven only if it
  /// was and that estimate is at most lost_timeout old (never heard: not driven).
  std::vector<FollowerOutlook> at(std::size_t k) const;

 private:
  struct Heard {
    core::FollowerEkf filter;
    core::Setpoint desired = core::Setpoint(1.0, 0.0);
    bool driven = false;
    std::optional<std::size_t> step;
  };
  std::vector<Heard> followers_;
  std::size_t stale_;  ///< [steps] lost_timeout
};

/// lost, back, settled, settle_timed_out, covariance_reset, leader_resumes, held, resumed.
const char* to_string(LoopEvent::Kind kind);

class LeaderLoop {
 public:
  /// initial: s_hat(0|-1) per follower; lags: per robot (0 the leader), the
  /// steps a command takes to act (core::action_lag of the command link's
  /// nominal delay; used by the delay-aware estimator, else 0).
  LeaderLoop(const LoopConfig& config, const std::vector<core::State>& initial, const std::vector<std::size_t>& lags);

  /// A loop (re)started at step first > 0 knows nothing of now: every follower
  /// starts lost, its filter at (rho_des, psi_des, 0), the leader held.
  void join(std::size_t first, const std::vector<core::Setpoint>& desired);

  /// The leader's input for step k: the planned one (with active sensing's
  /// excitation when configured, from the filters as they are now), or a stop while held.
  core::Velocity leader_command(std::size_t k, const core::Velocity& planned, std::vector<LoopEvent>& events);

  /// Step k for every follower, with the leader's input ul (leader_command's)
  /// and what is heard of the leader's robot. While leader.stood_from is set
  /// every filter predicts the leader standing, and the steps from there that
  /// it predicted on ul are redone standing (once, when its poses stop).
  /// in.size() == out.size() == followers().
  void step(std::size_t k, const core::Velocity& ul, const LeaderMotion& leader, const std::vector<FollowerInputs>& in,
            std::vector<FollowerStep>& out, std::vector<LoopEvent>& events);

  std::size_t followers() const { return trackers_.size(); }
  const core::DelayAwareEkf& filter(std::size_t i) const { return trackers_[i].filter; }
  bool lost(std::size_t i) const { return trackers_[i].standing.lost(); }
  bool holding_leader() const { return hold_leader_; }
  /// Steps each filter keeps (LoopConfig::history).
  std::size_t history() const { return cfg_.history; }
  /// Measurements dropped as older than the history reaches.
  std::uint64_t too_old() const { return too_old_; }
  /// The leader's active sensing, or nullptr when off.
  const ActiveSensing* active_sensing() const { return active_ ? &*active_ : nullptr; }
  /// The step leader_command last gave ul for.
  LeaderStepInfo leader_step(const core::Velocity& ul) const { return leader_step_info(active_sensing(), ul); }
  /// Follower i's filter now, its setpoint and whether the law drives it (active sensing's view of it).
  FollowerOutlook outlook(std::size_t i) const;

 private:
  struct Tracker {
    core::DelayAwareEkf filter;
    core::FollowerStanding standing;
    core::InputDelay expected;  ///< its commands as the filter expects them applied
    core::Setpoint desired = core::Setpoint(1.0, 0.0);  ///< the last cycle's (active sensing predicts with it)
    Silence held = Silence::kNone;                      ///< the last cycle's hold (kNone while lost)
  };
  /// One follower's cycle k, phase by phase (docs/model.md, "The loop").
  void step_one(std::size_t i, std::size_t k, const core::Velocity& ul, const LeaderMotion& leader,
                const FollowerInputs& in, FollowerStep& out, std::vector<LoopEvent>& events);
  /// What the phases of one follower's cycle share.
  struct Cycle {
    std::size_t i, k;
    const core::Velocity& ul;
    const LeaderMotion& leader;
    const FollowerInputs& in;
    FollowerStep& out;
    std::vector<LoopEvent>& events;
    Tracker& t;
    bool leader_whole = true;       ///< revise: the leader's standing steps were all redone
    bool measured = false;          ///< a measurement was fused (or re-initialised from)
    bool reinitialised = false;     ///< stand: back, re-initialised from its first fresh measurement
    Silence held = Silence::kNone;  ///< stand: this cycle's hold (kNone while lost)
    core::State est = core::State::Zero();          ///< command: the estimate after the update
    Eigen::Matrix3d p = Eigen::Matrix3d::Zero();    ///< command: its covariance
    core::InputMatrix g = core::InputMatrix::Zero();  ///< command: G(est)
  };
  /// The inputs the robots really moved with replace what the filter assumed: the predictions (15) redone.
  void revise(Cycle& c);
  /// The follower's standing (lost, back, held), with the events it changes by.
  void stand(Cycle& c);
  /// The update (16) with the cycle's measurements.
  void fuse(Cycle& c);
  /// The law (19)-(20) on the estimate (zero when lost or held; on the forecast when commands lag).
  void command(Cycle& c);
  /// The prediction (15) to k + 1, det Jbar (13)-(14) and the EOJ's smallest singular value.
  void predict(Cycle& c);
  /// The covariance kept positive definite; the step's flags and NEES.
  void monitor(Cycle& c);
  LoopEvent event(const Cycle& c, LoopEvent::Kind kind) const;

  LoopConfig cfg_;
  core::FormationController ctrl_;
  std::vector<Tracker> trackers_;
  core::InputDelay leader_expected_;
  bool hold_leader_ = false;
  bool leader_stood_ = false;  ///< the last cycle's LeaderMotion::stood_from was set
  std::uint64_t too_old_ = 0;
  std::optional<ActiveSensing> active_;
};

/// The leader's input u_L of step k from its plan's `planned`: centralized
/// (`centralized` its loop) the loop's, held while a follower is lost, with
/// active sensing's excitation; decentralized, the leader host's active sensing
/// (`host`) on what it last heard of the followers (`remote`), or else the plan.
core::Velocity leader_input(std::size_t k, const core::Velocity& planned, LeaderLoop* centralized, ActiveSensing* host,
                            const RemoteOutlook* remote, std::vector<LoopEvent>& events);

}  // namespace formation::loop
