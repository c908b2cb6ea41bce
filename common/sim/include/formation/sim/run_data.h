#pragma once
// What a run produced, step by step, whether it ran in one process (formation
// sim) or as separate processes (formation run, rebuilt from the record), and
// the figures computed from it (summary.json, states.csv).

#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

#include "formation/core/controller.h"
#include "formation/core/model.h"
#include "formation/core/nees.h"
#include "formation/loop/leader_loop.h"

namespace formation::sim {

/// One follower at one control step of one trial (a states.csv row).
struct StepRow {
  int trial = 0;         ///< 0-based
  std::size_t step = 0;  ///< control period index k, t = k tc
  double t = 0.0;        ///< [s]
  int follower = 1;      ///< 1-based
  core::Pose leader;
  core::Pose follower_pose;
  core::State truth;
  core::State estimate;
  double det_j = 0.0;      ///< det(Jbar) from the estimate and the applied input
  double nees = 0.0;       ///< 3-dof NEES of this follower; NaN where the truth is unknown
  double omega_l = 0.0;    ///< leader's planned omega on this step (0 while held): decides the phase
  core::Setpoint desired;  ///< s_r_des in force
  double sd_rho = 0.0;     ///< [m] the filter's standard deviation of rho (sqrt P(0, 0)); NaN: unknown
  /// The leader's step, the same in every follower's row of it (leader.csv).
  loop::LeaderStepInfo leader_step;
};

/// The median of v (the mean of the two middle values for an even count; 0 for none).
double median(std::vector<double> v);

/// Figures over one phase of the leader's trajectory.
struct PhaseStats {
  std::size_t steps = 0;  ///< control steps in this phase (per trial)
  double nees_in_band_fraction = 0.0;  ///< steps whose trial-mean joint NEES is in band
  double nees_above_band_fraction = 0.0;  ///< steps whose trial-mean joint NEES is above it
  double det_j_median_abs = 0.0;
  double rho_error_mean_abs = 0.0;           ///< |rho - rho_des|
  double rho_estimate_error_mean_abs = 0.0;  ///< |rho_hat - rho|
};

struct Summary {
  int trials = 0;
  std::size_t followers = 0;
  std::size_t follower_steps = 0;  ///< trials x steps x followers
  double wall_seconds = 0.0;       ///< the loop alone, no output
  core::NeesBand band;             ///< for trials x 3q dof
  PhaseStats straight, curved;
  std::vector<double> mean_nees;   ///< per step: trial-mean of the joint (3q) NEES; NaN where one is unknown
};

/// The summary built trial by trial, so a Monte Carlo run need not hold
/// every row: per step the trial-mean NEES and the phase, per phase the
/// error sums and every |det J| (for the median: 8 bytes a row).
class Summarizer {
 public:
  /// trials >= 1 that will be added, followers >= 1, steps per trial.
  Summarizer(int trials, std::size_t followers, std::size_t steps);
  /// Rows of one or more trials, any order; each row's step < steps.
  void add(const StepRow* begin, const StepRow* end);
  /// The summary of every row added; wall_seconds is left for the caller.
  Summary finish() const;

 private:
  struct Phase {
    std::vector<double> det_abs;
    double rho_err = 0.0, rho_est_err = 0.0;
    std::size_t rows = 0;
  };
  int trials_;
  std::size_t followers_, rows_ = 0;
  std::vector<double> nees_sum_;
  std::vector<char> straight_, seen_, nees_missing_;
  Phase phase_[2];  ///< 0 straight, 1 curved
};

/// Computes the summary from rows ordered by (trial, step, follower), every trial
/// holding the same steps (Summarizer over all of them).
Summary summarize(const std::vector<StepRow>& rows, int trials, std::size_t followers);

/// A table of the rows written in pieces (formation sim writes each trial
/// while the next runs): states.csv, a row per follower and step, or
/// leader.csv, a row per step (from each step's follower 1 row, its
/// leader_step and leader pose).
class StepCsv {
 public:
  enum class Table { kStates, kLeader };
  /// Creates path and writes the header; throws std::runtime_error naming it.
  StepCsv(const std::string& path, Table table);
  ~StepCsv();
  StepCsv(const StepCsv&) = delete;
  StepCsv& operator=(const StepCsv&) = delete;
  void append(const StepRow* begin, const StepRow* end);
  /// Flushes and closes; throws std::runtime_error naming the file if anything failed.
  void close();

 private:
  char* put_states(char* p, char* last, const StepRow& r) const;
  char* put_leader(char* p, char* last, const StepRow& r) const;

  std::string path_;
  Table table_;
  std::FILE* f_ = nullptr;
  std::vector<char> buf_;
};

/// Writes states.csv (header: trial,t,follower,x_l,...,det_j,nees,rho_des,psi_des,omega_l,sd_rho);
/// a value that does not exist (NaN: the NEES without the truth) is left empty.
void write_states_csv(const std::string& path, const std::vector<StepRow>& rows);
/// Writes leader.csv (header: trial,t,x_l,y_l,theta_l,v_l,omega_l,active,excitation_on,
/// planned_omega_l,planned_x_l,planned_y_l,planned_theta_l,cross_track): the flown
/// path (the leader's true pose at each step), its command and, with active
/// sensing, the planned path and the excitation on or off.
void write_leader_csv(const std::string& path, const std::vector<StepRow>& rows);

/// Writes DIR/summary.json; extra holds further JSON members (already serialised
/// object members such as "\"scenario\": \"x\"") to merge at the top level.
void write_summary_json(const std::string& path, const Summary& summary,
                        const std::string& scenario_name, double tc,
                        const std::string& extra_json_object = "{}");

/// Prints a short summary table to stdout.
/// throughput: also the follower-steps per second of the loop (in-process runs).
void print_summary(const Summary& summary, bool throughput = true);

}  // namespace formation::sim
