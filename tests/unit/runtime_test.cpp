// The services' runtime: the newest-sample board's stamp rules and the clock's
// deadline waits.
#include "formation/runtime/runtime.h"

#include <gtest/gtest.h>
#include <sched.h>

#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <mutex>
#include <thread>
#include <vector>

#include "formation/runtime/stamped_board.h"

namespace formation::runtime {
namespace {

TEST(StampedBoard, KeepsANewerSample) {
  StampedBoard<int> board(10.0);
  ASSERT_EQ(board.offer(1, 10, 0.5, 0.5), Offer::kAccepted);
  EXPECT_EQ(board.offer(1, 11, 0.6, 0.6), Offer::kAccepted);
  ASSERT_NE(board.find(1), nullptr);
  EXPECT_EQ(board.find(1)->value, 11);
  EXPECT_DOUBLE_EQ(board.find(1)->time, 0.6);
}

TEST(StampedBoard, RefusesOutOfOrderAndDuplicateStamps) {
  StampedBoard<int> board(10.0);
  board.offer(1, 10, 0.5, 0.5);
  EXPECT_EQ(board.offer(1, 9, 0.4, 0.6), Offer::kStale);
  EXPECT_EQ(board.offer(1, 12, 0.5, 0.6), Offer::kStale);
  EXPECT_EQ(board.find(1)->value, 10);
}

TEST(StampedBoard, RefusesNonFiniteAndFarOffStamps) {
  StampedBoard<int> board(2.0);
  EXPECT_EQ(board.offer(1, 1, std::numeric_limits<double>::quiet_NaN(), 0.0), Offer::kImplausible);
  EXPECT_EQ(board.offer(1, 1, 1e300, 0.0), Offer::kImplausible);
  EXPECT_EQ(board.offer(1, 1, 2.5, 0.0), Offer::kImplausible);
  EXPECT_EQ(board.offer(1, 1, -2.5, 0.0), Offer::kImplausible);
  EXPECT_EQ(board.find(1), nullptr);
}

TEST(StampedBoard, AForgedFutureStampCannotLockOutLaterSamples) {
  StampedBoard<int> board(2.0);
  board.offer(1, 10, 1.0, 1.0);
  ASSERT_EQ(board.offer(1, 666, 1e9, 1.0), Offer::kImplausible);
  EXPECT_EQ(board.offer(1, 11, 1.01, 1.01), Offer::kAccepted);
}

TEST(StampedBoard, AtMatchesTimeWithinTolerance) {
  StampedBoard<int> board(10.0);
  board.offer(3, 7, 1.00, 1.0);
  ASSERT_NE(board.at(3, 1.004, 0.005), nullptr);
  EXPECT_EQ(board.at(3, 1.01, 0.005), nullptr);
  EXPECT_EQ(board.at(4, 1.0, 0.005), nullptr);
}

TEST(StampedBoard, AllSinceNeedsEveryIdFreshEnough) {
  StampedBoard<int> board(10.0);
  board.offer(0, 0, 1.0, 1.0);
  board.offer(2, 0, 1.0, 1.0);
  EXPECT_FALSE(board.all_since(0, 2, 0.9));  // id 1 missing
  board.offer(1, 0, 0.8, 1.0);
  EXPECT_FALSE(board.all_since(0, 2, 0.9));  // id 1 too old
  board.offer(1, 0, 0.95, 1.0);
  EXPECT_TRUE(board.all_since(0, 2, 0.9));
}

TEST(SimClock, RunsTimeScaleTimesFasterThanTheWallClock) {
  const SimClock clock(SimClock::wall_ns(), 4.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_NEAR(clock.now(), 0.2, 0.08);
}

/// A host clock error for one test, set back after it (it is the process's).
class HostClockError : public ::testing::Test {
 protected:
  void TearDown() override { set_host_clock_error({}); }
};

TEST_F(HostClockError, AnOffsetMovesSimulatedTimeByTheOffsetTimesTheScale) {
  // Bracketed by synchronised readings, so that a stall between the calls cannot fail it.
  const SimClock clock(SimClock::wall_ns(), 2.0);
  const double before = clock.now();
  set_host_clock_error({40'000'000, 0.0});  // 40 ms ahead
  const double ahead = clock.now();
  set_host_clock_error({});
  const double after = clock.now();

  EXPECT_GE(ahead - 2.0 * 0.040, before - 1e-9);
  EXPECT_LE(ahead - 2.0 * 0.040, after + 1e-9);
}

TEST_F(HostClockError, TrueNsUndoesOffsetAndDrift) {
  const std::int64_t before = SimClock::wall_ns();
  set_host_clock_error({-25'000'000, 50.0});
  const std::int64_t host = SimClock::wall_ns();
  const std::int64_t truth = SimClock::true_ns(host);
  set_host_clock_error({});
  const std::int64_t after = SimClock::wall_ns();

  // The drift over the test's microseconds to milliseconds is nanoseconds; 10 us of slack for rounding.
  EXPECT_NEAR(static_cast<double>(host - truth), -25e6, 1e4);
  EXPECT_GE(truth, before - 10'000);
  EXPECT_LE(truth, after + 10'000);
}

TEST_F(HostClockError, AClockAheadWakesEarlierInTrueTime) {
  // Its sleeps and waits take true time points: simulated t comes offset early.
  const std::int64_t epoch = 1'000'000'000'000'000'000;
  const SimClock clock(epoch, 1.0);
  set_host_clock_error({40'000'000, 0.0});
  const auto at = clock.wall_time(0.5);

  EXPECT_EQ(std::chrono::duration_cast<std::chrono::nanoseconds>(at.time_since_epoch()).count(),
            epoch + 500'000'000 - 40'000'000);
}

TEST(ServiceOptions, AClockOffsetBeyondTenSecondsIsRefusedByName) {
  ServiceOptions o;
  o.clock_offset = -12.0;
  const auto e = o.validate();
  ASSERT_TRUE(e.has_value());
  EXPECT_NE(e->find("--clock-offset must be within [-10, 10] s"), std::string::npos) << *e;
}

TEST(ServiceOptions, AnUnknownArchitectureIsRefusedByName) {
  ServiceOptions o;
  o.architecture = "ring";
  const auto e = o.validate();
  ASSERT_TRUE(e.has_value());
  EXPECT_NE(e->find("--architecture must be centralized or decentralized"), std::string::npos) << *e;
}

TEST(NodeName, AFollowersOwnEstimatorIsNamedForItsRobotAndTheLeadersIsNot) {
  EXPECT_EQ(node_name(3000), "estimator");
  EXPECT_EQ(node_name(3002), "estimator2");
  EXPECT_EQ(health_topic(3002), "formation/health/estimator2");
  EXPECT_EQ(node_name(1002), "executor2");
  EXPECT_EQ(node_name(4000), "recorder");
}

TEST(SimClock, WaitUntilReturnsWhenReady) {
  const SimClock clock(SimClock::wall_ns(), 1.0);
  std::mutex m;
  std::condition_variable cv;
  bool ready = false;
  std::thread t([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::lock_guard<std::mutex> lock(m);
    ready = true;
    cv.notify_one();
  });
  std::unique_lock<std::mutex> lock(m);
  const bool ok = clock.wait_until(cv, lock, 5.0, [&] { return ready; });
  const double waited = clock.now();
  lock.unlock();
  t.join();
  EXPECT_TRUE(ok);
  EXPECT_LT(waited, 1.0);  // woken by the notification, long before the deadline
}

TEST(SimClock, WaitUntilGivesUpAtTheDeadline) {
  const SimClock clock(SimClock::wall_ns(), 1.0);
  std::mutex m;
  std::condition_variable cv;
  std::unique_lock<std::mutex> lock(m);
  const bool ok = clock.wait_until(cv, lock, 0.05, [] { return false; });
  EXPECT_FALSE(ok);
  EXPECT_NEAR(clock.now(), 0.05, 0.03);
}

/// A fresh, empty start directory for the handshake tests.
std::string start_dir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "start_" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(StartHandshake, AReadyNodeAnnouncesItselfAndTakesTheLaunchersEpoch) {
  const std::string dir = start_dir("ready");
  SimClock clock(0, 1.0);  // epoch unknown yet
  bool warmed_up = false;
  std::thread node([&] { await_discovery("vision3", clock, dir, [] { return std::optional<std::string>(); }, [&] { warmed_up = true; }); });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (ready_nodes(dir).empty() && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(ready_nodes(dir), std::vector<std::string>{"vision3"});
  const std::int64_t epoch = SimClock::wall_ns() + 200000000LL;
  publish_epoch(dir, {epoch, {}});
  node.join();
  EXPECT_TRUE(warmed_up);
  EXPECT_EQ(clock.epoch_ns(), epoch);
  EXPECT_LT(clock.now(), 0.0);  // the run has not started: the node waits for it
}

TEST(StartHandshake, ANodeThatLosesAMatchBeforeTheStartWithdrawsItsAnnouncementUntilMatchedAgain) {
  const std::string dir = start_dir("lost");
  SimClock clock(0, 1.0);
  std::atomic<bool> matched{true};
  std::atomic<int> warm_ups{0};
  std::thread node([&] {
    await_discovery(
        "recorder", clock, dir,
        [&] { return matched ? std::nullopt : std::optional<std::string>("observations reader 2: no writer"); },
        [&] { ++warm_ups; });
  });
  auto announced_within = [&](bool want) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (ready_nodes(dir).empty() == want && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    return !ready_nodes(dir).empty();
  };
  const bool first = announced_within(true);

  matched = false;  // the camera restarted: its old self's lease ended
  const bool while_lost = announced_within(false);
  matched = true;
  const bool again = announced_within(true);
  publish_epoch(dir, {SimClock::wall_ns() + 200000000LL, {}});
  node.join();

  EXPECT_TRUE(first);
  EXPECT_FALSE(while_lost);
  EXPECT_TRUE(again);
  EXPECT_EQ(warm_ups, 1);
}

TEST(StartHandshake, ARestartedNodeAnnouncesItselfNoEarlierThanItsHold) {
  const std::string dir = start_dir("held");
  std::ofstream(hold_file(dir, "executor1")) << 0.6 << "\n";  // its launcher restarted it
  SimClock clock(0, 1.0);
  const auto t0 = std::chrono::steady_clock::now();
  std::thread node([&] { await_discovery("executor1", clock, dir, [] { return std::optional<std::string>(); }); });
  while (ready_nodes(dir).empty() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const double announced_after = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  publish_epoch(dir, {SimClock::wall_ns() + 200000000LL, {}});
  node.join();

  EXPECT_GE(announced_after, 0.6);  // matched at once, held
  EXPECT_LT(announced_after, 2.0);
  EXPECT_FALSE(std::filesystem::exists(hold_file(dir, "executor1")));  // taken: a later restart is not held
}

TEST(StartHandshake, ANodeStartedAfterTheEpochJoinsWithoutAnnouncing) {
  const std::string dir = start_dir("late");
  const std::int64_t epoch = SimClock::wall_ns() - 2000000000LL;  // the run began 2 s ago
  publish_epoch(dir, {epoch, {}});
  SimClock clock(0, 1.0);
  await_discovery("executor1", clock, dir, [] { return std::optional<std::string>(); });
  EXPECT_EQ(clock.epoch_ns(), epoch);
  EXPECT_NEAR(clock.now(), 2.0, 0.5);
  EXPECT_TRUE(ready_nodes(dir).empty());
}

/// In a child process (death-test style, so that this one stays SCHED_OTHER):
/// exits 0 when every thread, one made before the switch and one after, runs
/// SCHED_FIFO at 5 once await_discovery(..., realtime 5) returns.
void discover_with_realtime_then_check(const std::string& dir) {
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  std::thread before([&] {
    std::unique_lock<std::mutex> lock(m);
    cv.wait(lock, [&] { return done; });
  });
  SimClock clock(0, 1.0);
  await_discovery("executor2", clock, dir, [] { return std::optional<std::string>(); }, {}, 5);
  int code = 0;
  for (const int tid : threads_of(0)) {
    sched_param sp{};
    if (::sched_getscheduler(tid) != SCHED_FIFO || ::sched_getparam(tid, &sp) != 0 || sp.sched_priority != 5) code = 1;
  }
  int after_policy = -1;
  std::thread after([&] { after_policy = ::sched_getscheduler(0); });
  after.join();
  if (after_policy != SCHED_FIFO) code |= 2;
  {
    std::lock_guard<std::mutex> lock(m);
    done = true;
  }
  cv.notify_one();
  before.join();
  std::exit(code);
}

TEST(StartHandshake, WithRealtimeEveryThreadRunsFifoOnceDiscoveryIsDone) {
  if (auto refused = realtime_refused(5)) GTEST_SKIP() << *refused;
  const std::string dir = start_dir("realtime");
  publish_epoch(dir, {SimClock::wall_ns() - 1000000000LL, {}});  // a run that has begun: the node joins at once
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(discover_with_realtime_then_check(dir), ::testing::ExitedWithCode(0), "");
}

TEST(ServiceOptions, RealtimeOutsideSchedFifoRangeIsRefusedByName) {
  ServiceOptions o;
  o.scenario = "x.pbtxt";
  o.realtime = 100;
  const auto e = o.validate();
  ASSERT_TRUE(e.has_value());
  EXPECT_NE(e->find("--realtime must be a SCHED_FIFO priority in [1, 99] (got 100); 0: off"), std::string::npos) << *e;
  o.realtime = 0;
  EXPECT_FALSE(o.validate().has_value());
}

TEST(AutoAnnouncePeriod, StaysAtHalfASecondForSmallRuns) {
  EXPECT_DOUBLE_EQ(auto_announce_period(1), 0.5);
  EXPECT_DOUBLE_EQ(auto_announce_period(22), 0.5);  // q = 8 separate, with recorder and view
}

TEST(AutoAnnouncePeriod, KeepsAHostsAnnouncementsNear1600ASecond) {
  for (std::size_t n : {36u, 68u, 100u}) {
    const double p = auto_announce_period(n);
    EXPECT_NEAR(n * (n - 1) / p, 1600.0, 1e-9) << n << " participants";
    EXPECT_TRUE(!check_announce_period(p).has_value()) << n << " participants";
  }
}

TEST(AutoAnnouncePeriod, IsCappedAtTheLongestAllowed) {
  EXPECT_DOUBLE_EQ(auto_announce_period(1000), 10.0);
  EXPECT_FALSE(check_announce_period(auto_announce_period(1000)).has_value());
}

TEST(HeartbeatDue, OncePerHalfSecondAtTheNodesPhase) {
  // Arrange: Tc = 10 ms, so one heartbeat every 50 steps.
  const double tc = 0.01;
  // Act: the steps each phase publishes at over 2 s.
  std::vector<std::size_t> at0, at3;
  for (std::size_t k = 0; k < 200; ++k) {
    if (heartbeat_due(k, tc, 0)) at0.push_back(k);
    if (heartbeat_due(k, tc, 3)) at3.push_back(k);
  }
  // Assert: every 0.5 s, node phases apart.
  EXPECT_EQ(at0, (std::vector<std::size_t>{0, 50, 100, 150}));
  EXPECT_EQ(at3, (std::vector<std::size_t>{47, 97, 147, 197}));
}

TEST(HeartbeatDue, EveryStepWhenThePeriodIsLongerThanHalfASecond) {
  for (std::size_t k = 0; k < 5; ++k) EXPECT_TRUE(heartbeat_due(k, 1.0, 7));
}

}  // namespace
}  // namespace formation::runtime

namespace formation::runtime {
namespace {

TEST(InterfaceAddresses, AnInterfaceNameGivesItsIpv4Address) {
  EXPECT_EQ(interface_addresses({"lo"}), std::vector<std::string>{"127.0.0.1"});
}

TEST(InterfaceAddresses, AnAddressOfThisHostIsKeptOnceHoweverNamed) {
  EXPECT_EQ(interface_addresses({"127.0.0.1", "lo"}), std::vector<std::string>{"127.0.0.1"});
}

TEST(InterfaceAddresses, AnUnknownInterfaceIsAnErrorNamingItAndWhatTheHostHas) {
  try {
    interface_addresses({"lo", "eth-nowhere"});
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--interface eth-nowhere"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("lo 127.0.0.1"), std::string::npos) << e.what();
  }
}

TEST(InterfaceAddresses, AnAddressNotOfThisHostIsAnError) {
  EXPECT_THROW(interface_addresses({"192.0.2.254"}), std::invalid_argument);
}

}  // namespace
}  // namespace formation::runtime
