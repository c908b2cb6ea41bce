#pragma once
// In-process Monte Carlo simulator: truth integrated as unicycle poses in the
// world frame, synthetic view-angle measurements with white Gaussian noise, the
// EKF bank, the observability monitor and the controller on the estimate.
// Deterministic for a given seed. No clock reads but the wall-time figure.

#include <cstdint>
#include <functional>
#include <vector>

#include "formation/loop/leader_loop.h"
#include "formation/netem/netem.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"

namespace formation::sim {

/// How the leader's filter treats what comes late.
enum class EstimatorKind {
  /// The paper's: fuse the newest leader frame and the newest eta as the
  /// current measurement when both are new, and predict with the commands as
  /// issued (no delay assumed, Sec. II-C).
  kNaive,
  /// Fuse each (leader frame, eta) pair at the step it was taken
  /// (core::DelayAwareEkf), predict with the commands as the robots apply
  /// them under the command link's nominal delay, and compute each command
  /// for the state predicted at the time it will act.
  kDelayAware,
};

struct SimOptions {
  int trials = 1;
  std::uint64_t seed = 1;
  bool control_on_truth = false;  ///< drive the law with the true state (tests, studies)
  bool measurement_noise = true;
  /// Link faults; the simulator models the links xi (the leader's camera), eta
  /// (the followers' cameras), obs (both) and cmd (commands to every robot).
  std::vector<netem::LinkFault> faults;
  EstimatorKind estimator = EstimatorKind::kNaive;
  std::size_t history_steps = loop::kDefaultHistory;  ///< kDelayAware: how many steps back a measurement may be fused
  /// The filters' time update over [k, k + 1) with the inputs the robots
  /// applied (the newest command that reached each, or the executor's
  /// watchdog stop: what an executor reports with its next pose, estimator
  /// --inputs applied); false: the commands as issued (kNaive, the paper's) or
  /// as kDelayAware expects them applied.
  bool applied_inputs = true;
  /// The paper's process model (15) taken literally: each follower's true
  /// state pushed by Tc z, z ~ N(0, scale Q) every period, Q the scenario's
  /// filter Q (loop::StateNoise; a world for studying the claims, sim only).
  /// 0: none (the default).
  double paper_state_noise = 0.0;
  /// Keep every trial's rows in SimResult::rows (tests, callers that read
  /// rows). false: the summary is built trial by trial and the rows exist
  /// only while on_trial sees them, so memory does not grow with trials.
  bool keep_rows = true;
  /// Called (on the simulating thread) when a trial's rows are complete
  /// (steps x followers, ordered by step then follower). The callee may take
  /// them by swapping the vector with one of its own (whose storage the next
  /// trial then reuses): how `formation sim` writes a trial while the next runs.
  std::function<void(int trial, std::vector<StepRow>& rows)> on_trial;

  std::optional<std::string> validate() const;
};

/// What the links and the robots' command rules did, over all trials.
struct LinkCounts {
  std::uint64_t sent = 0;
  std::uint64_t dropped = 0;  ///< lost on a link
  std::uint64_t too_old = 0;  ///< arrived later than the delay-aware history reaches
  std::uint64_t late_fused = 0;
  std::uint64_t unpaired = 0;  ///< measurement halves whose partner never came
  /// Times a robot's watchdog stopped it (no command for the scenario's command_timeout).
  std::uint64_t watchdog_stops = 0;
  /// Steps a robot moved on a command saturated to its limits (v_max, omega_max).
  std::uint64_t saturated_steps = 0;
  std::uint64_t lost = 0;  ///< times a follower was declared lost (its cameras silent)
  /// Decentralized: times a follower's host held its robot (the leader's input or
  /// camera silent for limits.leader_input_timeout / leader_camera_timeout,
  /// loop::Liveness::held_by).
  std::uint64_t held = 0;
};

/// The leader's path against its plan, means over the trials (from its own
/// dead reckoning of the commands: what active sensing flew, not the slip).
struct LeaderPath {
  double cross_track_rms = 0.0;    ///< [m]
  double path_length_ratio = 1.0;  ///< flown / planned ground covered
  double active_sensing_on = 0.0;  ///< fraction of steps with the excitation on
};

struct SimResult {
  std::vector<StepRow> rows;  ///< ordered by (trial, step, follower); empty without keep_rows
  /// What the leader's loop reported in the first trial (lost, back, settled, ...), in order.
  std::vector<loop::LoopEvent> events;
  Summary summary;
  LinkCounts links;
  LeaderPath leader;
};

/// Runs options.trials independent trials of the scenario. At most kMaxRows
/// rows (steps x followers x trials; held, 256 bytes each, with
/// keep_rows; else 8 bytes each for the summary), else it throws
/// std::length_error saying how many it would be and what to shorten.
SimResult simulate(const scenario::Scenario& scenario, const SimOptions& options);

inline constexpr std::size_t kMaxRows = 50'000'000;

}  // namespace formation::sim
