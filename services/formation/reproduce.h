#pragma once
// The paper's quantitative statements of Sections V-A (simulation) and V-B
// (experiment) as claims checked against a run's rows: each with the paper's
// words, the criterion (fixed before looking at any result) and what was
// measured. Pure: rows in, claims out; no clock, no files, no printing.

#include <string>
#include <vector>

#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"

namespace formation::cli {

struct Claim {
  std::string id;         ///< "V-A.2"
  std::string paper;      ///< the paper's words (abridged, quoted)
  std::string criterion;  ///< what must hold, with its numbers
  std::string measured;   ///< what the rows give, with its numbers
  bool held = false;
};

/// Section V-A (Fig. 4) on rows of the paper_simulation scenario ordered by
/// (trial, step, follower), `trials` trials, every row with its truth.
std::vector<Claim> judge_simulation(const std::vector<sim::StepRow>& rows, int trials,
                                    const scenario::Scenario& sc);

/// Section V-B (Fig. 7) on rows of the paper_experiment scenario (one follower).
std::vector<Claim> judge_experiment(const std::vector<sim::StepRow>& rows);

/// DIR/report.md (a table, one row per claim) and DIR/report.json (the claims
/// and `meta`, an already serialised JSON object of what was run). Throws
/// std::runtime_error naming the file it cannot write.
void write_report(const std::string& dir, const std::vector<Claim>& claims, const std::string& meta_json);

}  // namespace formation::cli
