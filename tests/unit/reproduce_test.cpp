// The paper's claims as checks on rows (services/formation/reproduce): each
// criterion holds on rows made to meet it and fails on rows made to miss it.
#include "reproduce.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>

namespace formation {
namespace {

scenario::Scenario scenario_of(const char* file) {
  return scenario::load_scenario(std::string(FORMATION_SOURCE_DIR "/deploy/scenarios/") + file);
}

/// Rows of `trials` trials over the scenario's steps, one per follower, whose
/// truth, estimate and det J come from f(t, row) (row pre-filled: desired, t).
std::vector<sim::StepRow> rows_of(const scenario::Scenario& sc, int trials,
                                  const std::function<void(double, sim::StepRow&)>& f) {
  std::vector<sim::StepRow> rows;
  for (int trial = 0; trial < trials; ++trial)
    for (std::size_t k = 0; k < sc.steps(); ++k)
      for (std::size_t i = 0; i < sc.follower_count(); ++i) {
        sim::StepRow r;
        r.trial = trial;
        r.step = k;
        r.t = static_cast<double>(k) * sc.tc;
        r.follower = static_cast<int>(i) + 1;
        r.desired = sc.followers[i].desired;
        r.omega_l = sc.leader_input(k)(1);
        r.truth = core::State(r.desired(0), r.desired(1), 0.0);
        r.estimate = r.truth;
        r.nees = 6.0 / sc.follower_count();
        f(r.t, r);
        rows.push_back(r);
      }
  return rows;
}

const cli::Claim& claim(const std::vector<cli::Claim>& claims, const std::string& id) {
  const auto it = std::find_if(claims.begin(), claims.end(), [&](const cli::Claim& c) { return c.id == id; });
  if (it == claims.end()) throw std::runtime_error("no claim " + id);
  return *it;
}

/// The experiment's rows: estimate and tracking errors of `curve` [m] on the
/// circle, `line` on the last straight tract; det J 0.3 on the circle.
std::vector<sim::StepRow> experiment_rows(double curve, double line) {
  const auto sc = scenario_of("paper_experiment.pbtxt");
  return rows_of(sc, 3, [&](double t, sim::StepRow& r) {
    const double e = t > 55.0 ? line : curve;
    r.estimate(0) = r.desired(0) + e;  // |rho_des - rho_hat| = e
    r.truth(0) = r.estimate(0) + e;    // |rho - rho_hat| = e
    r.det_j = r.omega_l != 0.0 ? 0.3 : 0.001;
  });
}

TEST(Reproduce, ErrorsTwiceAsLargeOnTheLastStraightTractHoldVB2) {
  const auto claims = cli::judge_experiment(experiment_rows(0.001, 0.0025));
  EXPECT_TRUE(claim(claims, "V-B.1").held) << claim(claims, "V-B.1").measured;
  EXPECT_TRUE(claim(claims, "V-B.2").held) << claim(claims, "V-B.2").measured;
  EXPECT_TRUE(claim(claims, "V-B.3").held) << claim(claims, "V-B.3").measured;
}

TEST(Reproduce, ErrorsOneAndAHalfTimesAsLargeDoNotHoldVB2) {
  const auto claims = cli::judge_experiment(experiment_rows(0.001, 0.0015));
  EXPECT_FALSE(claim(claims, "V-B.2").held) << claim(claims, "V-B.2").measured;
}

TEST(Reproduce, ThePapersBandHoldsForFifteenTrialsOnly) {
  const auto sc = scenario_of("paper_simulation.pbtxt");
  auto none = [](double, sim::StepRow&) {};
  EXPECT_TRUE(claim(cli::judge_simulation(rows_of(sc, 15, none), 15, sc), "V-A.1").held);
  EXPECT_FALSE(claim(cli::judge_simulation(rows_of(sc, 5, none), 5, sc), "V-A.1").held);
}

TEST(Reproduce, TheFormationMissedOnAStraightTractAndRecoveredSoonAfter) {
  // 1 mm on the curve before, 10 mm on (14, 20], back to 1 mm from t = 21.5 s.
  const auto sc = scenario_of("paper_simulation.pbtxt");
  auto error = [](double t, sim::StepRow& r) {
    r.truth(0) = r.desired(0) + (t > 14.0 + 1e-9 && t < 21.5 - 1e-9 ? 0.010 : 0.001);
  };
  const auto claims = cli::judge_simulation(rows_of(sc, 2, error), 2, sc);
  EXPECT_TRUE(claim(claims, "V-A.4").held) << claim(claims, "V-A.4").measured;
  EXPECT_TRUE(claim(claims, "V-A.5").held) << claim(claims, "V-A.5").measured;
  EXPECT_NE(claim(claims, "V-A.5").measured.find("t = 21.50 s"), std::string::npos) << claim(claims, "V-A.5").measured;
}

TEST(Reproduce, AFormationNotBackWithinFourSecondsDoesNotHoldVA5) {
  const auto sc = scenario_of("paper_simulation.pbtxt");
  auto error = [](double t, sim::StepRow& r) {
    r.truth(0) = r.desired(0) + (t > 14.0 + 1e-9 && t < 25.0 ? 0.010 : 0.001);
  };
  EXPECT_FALSE(claim(cli::judge_simulation(rows_of(sc, 2, error), 2, sc), "V-A.5").held);
}

}  // namespace
}  // namespace formation
