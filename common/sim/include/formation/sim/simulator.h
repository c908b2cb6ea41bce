#pragma once
// In-process Monte Carlo simulator: truth integrated as unicycle poses in the
// world frame, synthetic view-angle measurements with white Gaussian noise, the
// EKF bank, the observability monitor and the controller on the estimate.
// Deterministic for a given seed. No clock reads but the wall-time figure.

#include <cstdint>
#include <vector>

#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"

namespace formation::sim {

struct SimOptions {
  int trials = 1;
  std::uint64_t seed = 1;
  bool control_on_truth = false;  ///< drive the law with the true state (tests, studies)
  bool measurement_noise = true;

  std::optional<std::string> validate() const;
};

struct SimResult {
  std::vector<StepRow> rows;  ///< ordered by (trial, step, follower)
  Summary summary;
};

/// Runs options.trials independent trials of the scenario.
SimResult simulate(const scenario::Scenario& scenario, const SimOptions& options);

}  // namespace formation::sim
