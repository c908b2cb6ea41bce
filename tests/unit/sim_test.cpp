// The in-process simulator on the paper's scenario (Section V-A).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "formation/sim/simulator.h"

namespace formation {
namespace {

sim::SimOptions trials(int n, std::uint64_t seed) {
  sim::SimOptions o;
  o.trials = n;
  o.seed = seed;
  return o;
}

scenario::Scenario paper() {
  return scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
}

TEST(Simulator, DeterministicForAGivenSeed) {
  const auto sc = paper();
  const auto a = sim::simulate(sc, trials(2, 42));
  const auto b = sim::simulate(sc, trials(2, 42));
  ASSERT_EQ(a.rows.size(), b.rows.size());
  for (std::size_t i = 0; i < a.rows.size(); i += 97) {
    EXPECT_EQ(a.rows[i].estimate, b.rows[i].estimate);
    EXPECT_EQ(a.rows[i].nees, b.rows[i].nees);
  }
}

TEST(Simulator, DifferentSeedsGiveDifferentNoise) {
  const auto sc = paper();
  EXPECT_NE(sim::simulate(sc, trials(1, 1)).rows[500].estimate, sim::simulate(sc, trials(1, 2)).rows[500].estimate);
}

TEST(Simulator, RowsCoverEveryTrialStepAndFollower) {
  const auto r = sim::simulate(paper(), trials(3, 1));
  ASSERT_EQ(r.rows.size(), 3u * 4000u * 2u);
  EXPECT_EQ(r.rows.back().trial, 2);
  EXPECT_EQ(r.rows.back().follower, 2);
  EXPECT_NEAR(r.rows.back().t, 39.99, 1e-9);
}

TEST(Simulator, TheSummaryBuiltTrialByTrialEqualsTheOneFromEveryRow) {
  const auto sc = paper();
  sim::SimOptions held = trials(3, 5), streamed = trials(3, 5);
  streamed.keep_rows = false;
  std::size_t seen = 0;
  streamed.on_trial = [&](int, std::vector<sim::StepRow>& rows) { seen += rows.size(); };
  const auto a = sim::simulate(sc, held);
  const auto b = sim::simulate(sc, streamed);
  const sim::Summary from_rows = sim::summarize(a.rows, 3, sc.follower_count());
  EXPECT_TRUE(b.rows.empty());
  EXPECT_EQ(seen, a.rows.size());
  EXPECT_EQ(b.summary.follower_steps, from_rows.follower_steps);
  for (const auto& [x, y] : {std::pair{b.summary.straight, from_rows.straight}, std::pair{b.summary.curved, from_rows.curved}}) {
    EXPECT_EQ(x.steps, y.steps);
    EXPECT_EQ(x.nees_in_band_fraction, y.nees_in_band_fraction);
    EXPECT_EQ(x.det_j_median_abs, y.det_j_median_abs);
    EXPECT_NEAR(x.rho_error_mean_abs, y.rho_error_mean_abs, 1e-15);
    EXPECT_NEAR(x.rho_estimate_error_mean_abs, y.rho_estimate_error_mean_abs, 1e-15);
  }
}

TEST(Simulator, ATrialsRowsTakenByOnTrialAreRefilledInTheVectorGivenBack) {
  const auto sc = paper();
  sim::SimOptions o = trials(3, 1);
  o.keep_rows = false;
  std::vector<std::vector<sim::StepRow>> taken;
  o.on_trial = [&](int trial, std::vector<sim::StepRow>& rows) {
    EXPECT_EQ(rows.front().trial, trial);
    taken.emplace_back();
    std::swap(taken.back(), rows);  // rows is now empty: the simulator must size it again
  };
  sim::simulate(sc, o);
  ASSERT_EQ(taken.size(), 3u);
  EXPECT_EQ(taken[2].size(), sc.steps() * sc.follower_count());
  EXPECT_EQ(taken[2].back().trial, 2);
}

TEST(Simulator, RefusesMoreRowsThanItHoldsNamingWhatToShorten) {
  scenario::Scenario sc = paper();
  sc.duration = 1e6;  // 1e8 steps x 2 followers
  try {
    sim::simulate(sc, trials(1, 1));
    FAIL() << "no error";
  } catch (const std::length_error& e) {
    EXPECT_NE(std::string(e.what()).find("100000000 steps x 2 followers x 1 trials"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("shorten duration"), std::string::npos) << e.what();
  }
}

scenario::Scenario decentralized(scenario::Scenario sc) {
  sc.architecture = loop::Architecture::kDecentralized;
  return sc;
}

netem::LinkFault delay(const std::string& link, double seconds) {
  netem::LinkFault f;
  f.link = link;
  f.delay = seconds;
  return f;
}

/// Largest |a - b| of the estimates and the follower poses over two runs' rows.
double largest_difference(const sim::SimResult& a, const sim::SimResult& b) {
  double worst = 0.0;
  for (std::size_t i = 0; i < a.rows.size(); ++i) {
    worst = std::max(worst, (a.rows[i].estimate - b.rows[i].estimate).cwiseAbs().maxCoeff());
    worst = std::max(worst, std::abs(a.rows[i].follower_pose.x - b.rows[i].follower_pose.x));
  }
  return worst;
}

TEST(Decentralized, OnPerfectLinksEveryRowEqualsCentralizedExactly) {
  // One per-follower loop on each follower's host runs the very arithmetic the
  // leader's loop runs for it: with nothing in between, the same numbers.
  const auto sc = paper();
  const auto central = sim::simulate(sc, trials(2, 3));
  const auto local = sim::simulate(decentralized(sc), trials(2, 3));
  ASSERT_EQ(central.rows.size(), local.rows.size());
  EXPECT_EQ(largest_difference(central, local), 0.0);
  EXPECT_EQ(central.summary.curved.rho_error_mean_abs, local.summary.curved.rho_error_mean_abs);
}

TEST(Decentralized, EachFollowersHostReceivesTheLeaderCamerasFramesOnItsOwnLink) {
  // xi reaches the leader's loop on the leader's host at once (centralized)
  // but each follower's over the network (decentralized).
  const auto sc = paper();
  sim::SimOptions o = trials(1, 3);
  o.faults = {delay("xi", 0.1)};
  const auto central = sim::simulate(sc, o), local = sim::simulate(decentralized(sc), o);
  o.faults.clear();
  const auto clean = sim::simulate(sc, o);
  EXPECT_GT(largest_difference(central, clean), 0.0);  // centralized: the frame reaches the estimator late too
  EXPECT_GT(largest_difference(local, clean), 0.0);
  EXPECT_EQ(central.links.sent, 4000u);     // one link, the leader camera's to the estimator
  EXPECT_EQ(local.links.sent, 2u * 4000u);  // one to each follower's host
}

TEST(Decentralized, ALateLeaderInputIsHeldUntilTheNextArrivesAndTheFormationHolds) {
  const auto sc = decentralized(paper());
  sim::SimOptions o = trials(1, 3);
  o.faults = {delay("leader_input", 0.05)};
  const auto late = sim::simulate(sc, o);
  o.faults.clear();
  const auto on_time = sim::simulate(sc, o);
  // Late u_L: the followers' laws use a stale leader input at each switch of
  // tract, which moves them; the formation is still held on curves.
  EXPECT_GT(largest_difference(late, on_time), 1e-6);
  EXPECT_LT(late.summary.curved.rho_error_mean_abs, 0.01);
}

TEST(Decentralized, ACommandLinkFaultIsRefusedNamingTheLinksThatExist) {
  sim::SimOptions o = trials(1, 1);
  o.faults = {delay("cmd", 0.05)};
  try {
    sim::simulate(decentralized(paper()), o);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no cmd link"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("leader_input"), std::string::npos) << e.what();
  }
}

TEST(Decentralized, ALeaderInputFaultIsRefusedCentralized) {
  sim::SimOptions o = trials(1, 1);
  o.faults = {delay("leader_input", 0.05)};
  EXPECT_THROW(sim::simulate(paper(), o), std::invalid_argument);
}

TEST(PaperScenario, DetJbarCollapsesOnStraightTracts) {
  const auto s = sim::simulate(paper(), trials(15, 1)).summary;
  EXPECT_LT(s.straight.det_j_median_abs, 0.1 * s.curved.det_j_median_abs)
      << s.straight.det_j_median_abs << " vs " << s.curved.det_j_median_abs;
}

TEST(PaperScenario, RangeErrorLargerOnStraightTracts) {
  const auto s = sim::simulate(paper(), trials(15, 1)).summary;
  EXPECT_GT(s.straight.rho_error_mean_abs, s.curved.rho_error_mean_abs);
  EXPECT_GT(s.straight.rho_estimate_error_mean_abs, s.curved.rho_estimate_error_mean_abs);
}

/// The largest |rho_hat - rho| [m] over t in (14, 20] (a straight tract after a curve), exact cameras.
double noise_free_straight_range_error(core::Discretization how) {
  scenario::Scenario sc = paper();
  sc.discretization = how;
  sim::SimOptions o = trials(1, 1);
  o.measurement_noise = false;
  double worst = 0.0;
  for (const auto& r : sim::simulate(sc, o).rows)
    if (r.t > 14.0 && r.t <= 20.0) worst = std::max(worst, std::abs(r.estimate(0) - r.truth(0)));
  return worst;
}

TEST(PaperScenario, WithExactCamerasTheExactPredictionKeepsTheRangeLearntOnTheCurve) {
  // Nothing disturbs the robots or the cameras and the prediction is the plant:
  // the range the filter has at the end of the curve it keeps while unobservable.
  EXPECT_LT(noise_free_straight_range_error(core::Discretization::kExact), 1e-5);
}

TEST(PaperScenario, WithExactCamerasThePapersEulerStepDriftsTheRangeOnTheStraightTract) {
  // Its O(Tc) error, taken in part for range information where there is none.
  EXPECT_GT(noise_free_straight_range_error(core::Discretization::kEuler), 2e-4);
}

/// The last time [s] the trial-mean NEES is above its band, 15 trials of seed
/// 1 of the paper's simulation, exact prediction, updates in `coordinates`.
double last_time_above_the_band(core::RangeCoordinates coordinates) {
  scenario::Scenario sc = paper();
  sc.discretization = core::Discretization::kExact;
  sc.range_coordinates = coordinates;
  const sim::Summary s = sim::simulate(sc, trials(15, 1)).summary;
  double last = -1.0;
  for (std::size_t k = 0; k < s.mean_nees.size(); ++k)
    if (s.mean_nees[k] > s.band.hi) last = static_cast<double>(k) * sc.tc;
  return last;
}

TEST(PaperScenario, InverseRangeUpdatesLeaveTheNeesAboveItsBandOnlyAtTheInitialGuess) {
  // The 1.5x initial ranges are 1.3 and 1.8 sd of P0 off in every trial: the
  // first steps' NEES is the scenario's; after them the filter is consistent.
  EXPECT_LT(last_time_above_the_band(core::RangeCoordinates::kInverseRange), 0.05);
}

TEST(PaperScenario, RangeUpdatesOvershootTheInitialGuessAndAreOverconfidentForASecond) {
  EXPECT_GT(last_time_above_the_band(core::RangeCoordinates::kRange), 1.0);
}

TEST(PaperScenario, FormationReachedOnCurvedTracts) {
  const auto s = sim::simulate(paper(), trials(5, 1)).summary;
  EXPECT_LT(s.curved.rho_error_mean_abs, 0.01);  // 1 cm of 30 cm
}

TEST(PaperStateNoise, ANegativeOrNonFiniteScaleIsRefusedNamingTheOption) {
  sim::SimOptions o = trials(1, 1);
  o.paper_state_noise = -1.0;
  const auto e = o.validate();

  ASSERT_TRUE(e.has_value());
  EXPECT_NE(e->find("paper_state_noise"), std::string::npos) << *e;
  o.paper_state_noise = std::nan("");
  EXPECT_TRUE(o.validate().has_value());
}

TEST(PaperStateNoise, ItMovesTheFollowersAndNotTheLeader) {
  const auto sc = paper();
  sim::SimOptions o = trials(1, 1);
  o.measurement_noise = false;
  const auto quiet = sim::simulate(sc, o).rows;
  o.paper_state_noise = 1.0;
  const auto pushed = sim::simulate(sc, o).rows;
  ASSERT_EQ(quiet.size(), pushed.size());

  double moved = 0.0;
  for (std::size_t i = 0; i < quiet.size(); ++i) {
    // The leader plays its plan either way.
    EXPECT_EQ(quiet[i].leader.x, pushed[i].leader.x) << i;
    EXPECT_EQ(quiet[i].leader.y, pushed[i].leader.y) << i;
    EXPECT_EQ(quiet[i].leader.theta, pushed[i].leader.theta) << i;
    moved = std::max(moved, (quiet[i].truth - pushed[i].truth).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(moved, 1e-4);
}

}  // namespace
}  // namespace formation
