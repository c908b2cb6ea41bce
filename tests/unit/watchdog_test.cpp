// The executor's command watchdog (core::CommandWatchdog).
#include "formation/core/watchdog.h"

#include <gtest/gtest.h>

namespace formation {
namespace {

const core::Velocity kU(0.2, 0.1);

TEST(CommandWatchdog, MovesWithTheCommandUpToTheTimeout) {
  core::CommandWatchdog w(0.03);
  w.arrived(1.0);
  EXPECT_EQ(w.guard(kU, 1.03), kU);
  EXPECT_FALSE(w.stopped());
}

TEST(CommandWatchdog, StopsOnceSilentForLongerThanTheTimeoutAndCountsTheStopOnce) {
  core::CommandWatchdog w(0.03);
  w.arrived(1.0);
  EXPECT_EQ(w.guard(kU, 1.04), core::Velocity::Zero());
  EXPECT_EQ(w.guard(kU, 1.05), core::Velocity::Zero());
  EXPECT_TRUE(w.stopped());
  EXPECT_EQ(w.stops(), 1u);
}

TEST(CommandWatchdog, ACommandArrivingAgainReleasesTheRobot) {
  core::CommandWatchdog w(0.03);
  w.guard(kU, 0.1);
  w.arrived(0.1);
  EXPECT_EQ(w.guard(kU, 0.11), kU);
  EXPECT_FALSE(w.stopped());
  w.guard(kU, 0.2);
  EXPECT_EQ(w.stops(), 2u);
}

TEST(CommandWatchdog, TheStartCountsAsAnArrival) {
  core::CommandWatchdog w(0.03, 5.0);
  EXPECT_EQ(w.guard(kU, 5.02), kU);
  w.reset(7.0);
  EXPECT_EQ(w.guard(kU, 7.02), kU);
  EXPECT_EQ(w.guard(kU, 7.05), core::Velocity::Zero());
}

}  // namespace
}  // namespace formation
