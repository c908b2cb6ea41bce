// Clocks of separate hosts: the linear clock map, the offset and drift from
// four-timestamp exchanges, the run's clock corrected by a measured offset,
// and the launchers' choice of run and refusal of a host too far off.
#include "formation/runtime/clock_sync.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <thread>

#include "formation/runtime/runtime.h"
#include "launch_sync.h"

namespace formation {
namespace {

using runtime::ClockEstimate;
using runtime::ClockExchange;
using runtime::ClockMap;

TEST(ClockMap, InvertUndoesApplyWithOffsetAndDrift) {
  const ClockMap m{-25'000'000, 50.0, 1'700'000'000'000'000'000};
  for (const std::int64_t dt : {0LL, 1'000'000'000LL, -3'000'000'000LL, 3'600'000'000'000LL}) {
    const std::int64_t base = m.reference_ns + dt;
    EXPECT_NEAR(static_cast<double>(m.invert(m.apply(base)) - base), 0.0, 1.0) << dt;
  }
}

TEST(ClockMap, DriftAddsPartsPerMillionOfTheTimeSinceTheReference) {
  const ClockMap m{40'000'000, 50.0, 0};

  EXPECT_EQ(m.apply(10'000'000'000) - 10'000'000'000, 40'000'000 + 500'000);  // 50 ppm of 10 s: 0.5 ms
}

/// Exchanges with a host whose clock is `offset_ns` + drift ahead of the
/// leader's, every `period_s` from t0, each way 0.2 ms of wire and, on a
/// third of them, up to 5 ms of one-sided queueing (keyed draws: seed 7).
std::vector<ClockExchange> exchanges(double offset_ns, double drift_ppm, std::size_t n, double period_s) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> queue(0.0, 5e6);
  std::vector<ClockExchange> out;
  const std::int64_t t0 = 1'700'000'000'000'000'000;
  // Times relative to t0 in doubles (exact to well under a nanosecond), stamps as integers.
  auto host_of = [&](double rel_ns) {
    return t0 + static_cast<std::int64_t>(std::llround(rel_ns + offset_ns + drift_ppm * 1e-6 * rel_ns));
  };
  for (std::size_t i = 0; i < n; ++i) {
    const double t1 = i * period_s * 1e9;
    const double out_delay = 2e5 + (i % 3 == 0 ? queue(rng) : 0.0);
    const double back_delay = 2e5 + (i % 3 == 1 ? queue(rng) : 0.0);
    const double turnaround = 3e4;
    ClockExchange x;
    x.t1 = t0 + std::llround(t1);
    x.t2 = host_of(t1 + out_delay);
    x.t3 = host_of(t1 + out_delay + turnaround);
    x.t4 = t0 + std::llround(t1 + out_delay + turnaround + back_delay);
    out.push_back(x);
  }
  return out;
}

TEST(EstimateClock, FewerThanThreeExchangesSayNothing) {
  EXPECT_FALSE(runtime::estimate_clock(exchanges(1e6, 0.0, 2, 0.05)).has_value());
}

TEST(EstimateClock, AnOffsetIsFoundDespiteOneSidedQueueing) {
  const auto e = runtime::estimate_clock(exchanges(40e6, 0.0, 60, 0.05));  // 3 s at 20 Hz

  ASSERT_TRUE(e.has_value());
  EXPECT_NEAR(e->map.offset_ns, 40e6, 1e4);  // within 10 us
  EXPECT_LE(e->spread_ns, 1e4);
  EXPECT_EQ(e->exchanges, 60u);
  EXPECT_EQ(e->kept, 16u);  // 2 of each of 8 stretches of 7 or 8
  EXPECT_NEAR(e->min_delay_ns, 4e5, 1.0);
}

TEST(EstimateClock, ADriftIsFittedOverTheSpanAndTheOffsetIsTheNewest) {
  const auto e = runtime::estimate_clock(exchanges(-25e6, 50.0, 100, 0.05));  // 5 s

  ASSERT_TRUE(e.has_value());
  ASSERT_TRUE(e->drift_fitted);
  EXPECT_NEAR(e->map.drift_ppm, 50.0, 1.0);
  // At the newest kept exchange (about 5 s on): -25 ms + 50 ppm x 5 s.
  const double at_reference = -25e6 + 50e-6 * static_cast<double>(e->map.reference_ns - 1'700'000'000'000'000'000);
  EXPECT_NEAR(e->map.offset_ns, at_reference, 1e4);
}

TEST(EstimateClock, ASignificantDriftIsCorrected) {
  const auto e = runtime::estimate_clock(exchanges(-25e6, 50.0, 100, 0.05));

  ASSERT_TRUE(e.has_value());
  EXPECT_GT(e->drift_se_ppm, 0.0);
  EXPECT_DOUBLE_EQ(e->correction().drift_ppm, e->map.drift_ppm);
}

TEST(EstimateClock, ADriftWithinItsNoiseIsNotCorrected) {
  // No drift, and every exchange's queueing on one side or the other: a
  // fitted slope that is noise only.
  const auto e = runtime::estimate_clock(exchanges(1e6, 0.0, 60, 0.05));

  ASSERT_TRUE(e.has_value());
  ASSERT_TRUE(e->drift_fitted);
  EXPECT_LE(std::abs(e->map.drift_ppm), 3.0 * e->drift_se_ppm + 1e-9);
  EXPECT_EQ(e->correction().drift_ppm, 0.0);
  EXPECT_EQ(e->correction().offset_ns, e->map.offset_ns);
}

TEST(EstimateClock, ASpanShorterThanTheMinimumFitsNoDrift) {
  const auto e = runtime::estimate_clock(exchanges(1e6, 50.0, 20, 0.05), 2.0);  // 1 s

  ASSERT_TRUE(e.has_value());
  EXPECT_FALSE(e->drift_fitted);
  EXPECT_EQ(e->map.drift_ppm, 0.0);
}

/// A host clock error and correction for one test, set back after it (they are the process's).
class RunClock : public ::testing::Test {
 protected:
  void TearDown() override {
    runtime::set_host_clock_error({});
    runtime::set_clock_correction({});
  }
};

TEST_F(RunClock, AMeasuredCorrectionTakesTheHostsOffsetOut) {
  // The host 40 ms ahead, corrected by 40 ms: the run's clock is the true one again.
  const std::int64_t before = runtime::SimClock::wall_ns();
  runtime::set_host_clock_error({40'000'000, 0.0, 0});
  runtime::set_clock_correction({40'000'000, 0.0, 0});
  const std::int64_t corrected = runtime::SimClock::wall_ns();
  const std::int64_t host = runtime::host_clock_ns();
  runtime::set_host_clock_error({});
  runtime::set_clock_correction({});
  const std::int64_t after = runtime::SimClock::wall_ns();

  EXPECT_GE(corrected, before);
  EXPECT_LE(corrected, after);
  EXPECT_GE(host - corrected, 40'000'000);
}

TEST_F(RunClock, TrueNsUndoesTheCorrectionAndTheError) {
  runtime::set_host_clock_error({-25'000'000, 50.0, 0});
  runtime::set_clock_correction({-24'000'000, 40.0, runtime::host_clock_ns()});
  const std::int64_t wall = 1'800'000'000'000'000'000;

  const std::int64_t truth = runtime::SimClock::true_ns(wall);

  EXPECT_NEAR(static_cast<double>(runtime::clock_correction().invert(runtime::host_clock_error().apply(truth)) - wall),
              0.0, 2.0);
}

TEST_F(RunClock, TheStartHandshakeSetsTheCorrectionBeforeTheEpoch) {
  const std::string dir = std::filesystem::temp_directory_path() / ("formation_clock_" + std::to_string(::getpid()));
  runtime::clear_start_dir(dir);
  const std::int64_t epoch = runtime::SimClock::wall_ns() - 2'000'000'000LL;
  runtime::publish_epoch(dir, {epoch, {3'000'000, 12.5, 42}});
  runtime::SimClock clock(0, 1.0);

  runtime::await_discovery("executor1", clock, dir, [] { return std::optional<std::string>(); });

  EXPECT_EQ(clock.epoch_ns(), epoch);
  EXPECT_EQ(runtime::clock_correction().offset_ns, 3'000'000);
  EXPECT_DOUBLE_EQ(runtime::clock_correction().drift_ppm, 12.5);
  EXPECT_EQ(runtime::clock_correction().reference_ns, 42);
  std::filesystem::remove_all(dir);
}

TEST(CheckClockOffset, AHostBeyondTheLargestCorrectionIsRefusedNamingItAndWhatToDo) {
  ClockEstimate e;
  e.map.offset_ns = 200'000'000;
  e.exchanges = 40;

  const auto refused = cli::check_clock_offset(2, e, 0.0025, 0.1);

  ASSERT_TRUE(refused.has_value());
  EXPECT_NE(refused->find("host 2's clock is 200.0 ms ahead of the leader's"), std::string::npos) << *refused;
  EXPECT_NE(refused->find("beyond the 100 ms the run corrects"), std::string::npos) << *refused;
  EXPECT_NE(refused->find("chrony"), std::string::npos) << *refused;
}

TEST(CheckClockOffset, AnOffsetMeasuredNoBetterThanTheToleranceIsRefused) {
  ClockEstimate e;
  e.map.offset_ns = -25'000'000;
  e.spread_ns = 3'000'000;

  const auto refused = cli::check_clock_offset(1, e, 0.0025, 0.1);

  ASSERT_TRUE(refused.has_value());
  EXPECT_NE(refused->find("not measured to within the tolerance of 2.50 ms"), std::string::npos) << *refused;
}

TEST(CheckClockOffset, AHostWithinBothIsCorrectedAndStarts) {
  ClockEstimate e;
  e.map.offset_ns = 40'000'000;
  e.spread_ns = 50'000;

  EXPECT_FALSE(cli::check_clock_offset(1, e, 0.0025, 0.1).has_value());
}

cli::LeaderAnnouncement announcement(std::uint32_t run, const std::string& scenario, std::uint64_t digest) {
  cli::LeaderAnnouncement a;
  a.run = run;
  a.scenario = scenario;
  a.digest = digest;
  return a;
}

TEST(ChooseRun, TheOneRunOfThisScenarioIsJoined) {
  const std::map<std::uint32_t, cli::LeaderAnnouncement> anns = {{7, announcement(7, "paper", 11)},
                                                                 {9, announcement(9, "wedge4", 12)}};

  EXPECT_EQ(cli::choose_run(anns, "paper", 11), std::optional<std::uint32_t>(7));
  EXPECT_EQ(cli::choose_run(anns, "wedge8", 13), std::nullopt);
}

TEST(ChooseRun, AnotherVersionOfTheScenarioIsAnError) {
  const std::map<std::uint32_t, cli::LeaderAnnouncement> anns = {{7, announcement(7, "paper", 11)}};

  EXPECT_THROW(cli::choose_run(anns, "paper", 99), std::runtime_error);
}

TEST(ChooseRun, TwoRunsOfTheScenarioNeedARunId) {
  const std::map<std::uint32_t, cli::LeaderAnnouncement> anns = {{7, announcement(7, "paper", 11)},
                                                                 {8, announcement(8, "paper", 11)}};
  try {
    cli::choose_run(anns, "paper", 11);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("give --run-id"), std::string::npos) << e.what();
  }
}

TEST(ChooseRun, ARefusedRunIsNotJoined) {
  auto a = announcement(7, "paper", 11);
  a.refused = "host 2's clock is 200.0 ms ahead";

  EXPECT_EQ(cli::choose_run({{7, a}}, "paper", 11), std::nullopt);
}

}  // namespace
}  // namespace formation
