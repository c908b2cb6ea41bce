// The launcher's restarts of processes whose start handshake stalled.
#include "launcher.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace formation::cli {
namespace {

class StallRestartsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("formation_launcher_test_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_ / "logs");
    std::filesystem::create_directories(dir_ / "start");
  }
  void TearDown() override {
    stop_all(ps_, 0.5);
    std::filesystem::remove_all(dir_);
  }
  /// A stand-in process that runs until it is stopped.
  Process& add(const std::string& name) {
    Process p;
    p.name = name;
    p.argv = {"sleep", "60"};
    ps_.push_back(p);
    spawn(ps_.back(), logs());
    return ps_.back();
  }
  std::string logs() const { return (dir_ / "logs").string(); }
  std::string start() const { return (dir_ / "start").string(); }

  std::filesystem::path dir_;
  std::vector<Process> ps_;
};

TEST_F(StallRestartsTest, NothingIsRestartedBeforeThePeriod) {
  add("vision1");
  StallRestarts restarts(1.0, logs());

  restarts.check(ps_, {"vision1"}, 0.9);

  EXPECT_EQ(ps_[0].starts, 1);
  EXPECT_EQ(restarts.rounds(), 0);
}

TEST_F(StallRestartsTest, AMissingProcessGetsAFreshOneEachPeriodAtMostThreeTimes) {
  add("vision1");
  const pid_t first = ps_[0].pid;
  StallRestarts restarts(1.0, logs());

  for (double t : {1.1, 1.5, 2.1, 3.1, 4.1, 5.1}) restarts.check(ps_, {"vision1"}, t);

  EXPECT_EQ(ps_[0].starts, 1 + StallRestarts::kMaxRounds);
  EXPECT_NE(ps_[0].pid, first);
  EXPECT_TRUE(poll(ps_[0]));
}

TEST_F(StallRestartsTest, OnlyTheMissingProcessIsRestarted) {
  add("vision1");
  add("executor1");
  StallRestarts restarts(1.0, logs());

  restarts.check(ps_, {"vision1", "estimator"}, 1.1);  // estimator: another host's

  EXPECT_EQ(ps_[0].starts, 2);
  EXPECT_EQ(ps_[1].starts, 1);
}

TEST_F(StallRestartsTest, NoPeriodNeverRestarts) {
  add("vision1");
  StallRestarts restarts(0.0, logs());

  restarts.check(ps_, {"vision1"}, 100.0);

  EXPECT_EQ(ps_[0].starts, 1);
}

TEST_F(StallRestartsTest, ARestartedProcessIsHeldThroughItsHoldFile) {
  add("vision1");
  StallRestarts restarts(1.0, logs(), start(), 6.0);

  restarts.check(ps_, {"vision1"}, 1.1);

  double hold = 0.0;
  std::ifstream(runtime::hold_file(start(), "vision1")) >> hold;
  EXPECT_EQ(ps_[0].starts, 2);
  EXPECT_DOUBLE_EQ(hold, 6.0);
  EXPECT_DOUBLE_EQ(restarts.holds_end(), 1.1 + 6.0);
}

TEST_F(StallRestartsTest, AHeldProcessIsNotRestartedAgainBeforeItsHoldAndAPeriodHavePassed) {
  add("vision1");
  StallRestarts restarts(1.0, logs(), start(), 2.0);
  restarts.check(ps_, {"vision1"}, 1.1);  // held to 3.1, left to match until 4.1

  for (double t : {2.1, 3.1, 4.0}) restarts.check(ps_, {"vision1"}, t);
  const int while_held = ps_[0].starts;
  restarts.check(ps_, {"vision1"}, 4.2);

  EXPECT_EQ(while_held, 2);
  EXPECT_EQ(ps_[0].starts, 3);
  EXPECT_EQ(restarts.rounds(), 2);  // the checks while it was held were no rounds
}

TEST_F(StallRestartsTest, AnotherHostRestartsItsOwnProcessNotReadyWhileItWaitsForTheStart) {
  add("vision1");
  add("executor1");
  std::ofstream(start() + "/executor1.ready") << "0.1\n";
  const auto t0 = std::chrono::steady_clock::now();
  EpochSource leader = [&]() -> std::optional<runtime::RunEpoch> {
    if (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(1000)) return std::nullopt;
    return runtime::RunEpoch{wall_ns(), {}};
  };
  bool failed = false;

  const auto e = await_leader_start(
      ps_, leader, [] { return true; }, 10.0, 5.0, start(), 0.25, 0.0, logs(), failed);

  ASSERT_TRUE(e.has_value());
  EXPECT_FALSE(failed);
  EXPECT_GE(ps_[0].starts, 3);  // restarted after 0.25 and 0.5 s
  EXPECT_EQ(ps_[1].starts, 1);  // ready: left alone
}

TEST_F(StallRestartsTest, AnotherHostRestartsNothingBeforeTheLeadersHostIsThere) {
  add("vision1");
  const auto t0 = std::chrono::steady_clock::now();
  auto after = [&](int ms) { return std::chrono::steady_clock::now() - t0 >= std::chrono::milliseconds(ms); };
  EpochSource leader = [&]() -> std::optional<runtime::RunEpoch> {
    if (!after(600)) return std::nullopt;
    return runtime::RunEpoch{wall_ns(), {}};
  };
  bool failed = false;

  // The leader's host announces itself at 0.5 s: the first restart is due at 0.75 s, after the start at 0.6 s
  // (counted from the launcher's own start, restarts would have come at 0.25 and 0.5 s).
  const auto e = await_leader_start(
      ps_, leader, [&] { return after(500); }, 10.0, 5.0, start(), 0.25, 0.0, logs(), failed);

  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(ps_[0].starts, 1);
}

}  // namespace
}  // namespace formation::cli
