// The launchers' link over DDS in one process (two participants on a domain of
// its own): a host's launcher hears the leader's announcement, the leader hears
// which of the host's processes are ready, measures the host's clock, and the
// host hears the start with its correction.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <thread>

#include "eventually.h"
#include "formation/runtime/clock_sync.h"
#include "launch_sync.h"

namespace formation::cli {
namespace {

constexpr int kDomain = 76;  // unique to this test program

bool eventually(const std::function<bool()>& p, double seconds = 10.0) { return test::eventually(p, seconds); }

TEST(LaunchLink, AHostJoinsTheLeadersRunIsMeasuredAndGetsTheStart) {
  LaunchLink leader({kDomain, false, "", 0, 2, "", {}});
  LaunchLink host({kDomain, false, "", 1, 2, "", {}});
  constexpr std::uint32_t kRun = 0x00c0ffee;

  leader.announce(kRun, "paper_simulation", 42);
  ASSERT_TRUE(eventually([&] { return choose_run(host.announcements(), "paper_simulation", 42).has_value(); }));
  const std::uint32_t run = *choose_run(host.announcements(), "paper_simulation", 42);
  host.announce(run, "paper_simulation", 42, {"executor1", "vision1"});
  ASSERT_TRUE(eventually([&] { return leader.remote_ready(kRun).size() == 2; }));
  ASSERT_TRUE(eventually([&] { return leader.exchanges(1).size() >= 10; }));
  const auto clock = runtime::estimate_clock(leader.exchanges(1));
  leader.start(kRun, "paper_simulation", 42, 123456789, {{}, {1000, 2.5, 77}});
  ASSERT_TRUE(eventually([&] {
    const auto a = host.announcements();
    return a.count(kRun) && a.at(kRun).epoch_ns != 0;
  }));
  const LeaderAnnouncement started = host.announcements().at(kRun);

  EXPECT_EQ(run, kRun);
  EXPECT_EQ(leader.remote_ready(kRun), (std::vector<std::string>{"executor1", "vision1"}));
  EXPECT_TRUE(leader.remote_ready(kRun + 1).empty());
  ASSERT_TRUE(clock.has_value());
  EXPECT_LT(std::abs(clock->map.offset_ns), 2'000'000) << "one clock, one process: no offset beyond the delays";
  EXPECT_EQ(started.epoch_ns, 123456789);
  ASSERT_EQ(started.clocks.size(), 2u);
  EXPECT_EQ(started.clocks[1].offset_ns, 1000);
  EXPECT_DOUBLE_EQ(started.clocks[1].drift_ppm, 2.5);
  EXPECT_EQ(started.clocks[1].reference_ns, 77);
}

TEST(LaunchLink, ARefusalReachesTheHost) {
  LaunchLink leader({kDomain, false, "", 0, 2, "", {}});
  LaunchLink host({kDomain, false, "", 1, 2, "", {}});
  constexpr std::uint32_t kRun = 0x00beef01;

  leader.refuse(kRun, "wedge4", 7, "host 1's clock is 200.0 ms ahead of the leader's");

  ASSERT_TRUE(eventually([&] { return host.announcements().count(kRun) == 1; }));
  EXPECT_EQ(host.announcements().at(kRun).refused, "host 1's clock is 200.0 ms ahead of the leader's");
  EXPECT_EQ(choose_run(host.announcements(), "wedge4", 7), std::nullopt);
}

}  // namespace
}  // namespace formation::cli
