// A follower's standing: tracked, lost, back and settling (core::FollowerStanding).
#include "formation/core/standing.h"

#include <gtest/gtest.h>

#include "test_support.h"

namespace formation {
namespace {

using Change = core::FollowerStanding::Change;

/// A filter at rho_hat = 0.3 m whose range sd is sd [m].
core::FollowerEkf filter_with_range_sd(double sd) {
  const Eigen::Matrix3d p = Eigen::Vector3d(sd * sd, 1e-4, 1e-4).asDiagonal();
  return core::FollowerEkf(test::paper_ekf_params(), core::State(0.3, 2.0, 0.0), p);
}

TEST(FollowerStanding, StartsDrivenByTheLaw) {
  const core::FollowerStanding f(120, 0.05);
  EXPECT_TRUE(f.driven());
  EXPECT_FALSE(f.lost());
}

TEST(FollowerStanding, ASilentFollowerIsLostOnce) {
  core::FollowerStanding f(120, 0.05);
  EXPECT_EQ(f.on_cycle(10, true, false), Change::kLost);
  EXPECT_EQ(f.on_cycle(11, true, true), Change::kNone);
  EXPECT_TRUE(f.lost());
  EXPECT_FALSE(f.driven());
}

TEST(FollowerStanding, ALostFollowerHeardAgainWithoutAMeasurementStaysLost) {
  core::FollowerStanding f(120, 0.05);
  f.on_cycle(10, true, false);
  EXPECT_EQ(f.on_cycle(11, false, false), Change::kNone);
  EXPECT_TRUE(f.lost());
}

TEST(FollowerStanding, BackWithAFreshMeasurementItStandsUntilItsRangeSettles) {
  core::FollowerStanding f(120, 0.05);
  f.on_cycle(10, true, false);
  EXPECT_EQ(f.on_cycle(20, false, true), Change::kBack);
  EXPECT_EQ(f.on_filtered(20, filter_with_range_sd(0.1)), Change::kNone);  // 0.1 m > 5 % of 0.3 m
  EXPECT_TRUE(f.settling());
  EXPECT_FALSE(f.driven());
  EXPECT_EQ(f.on_filtered(60, filter_with_range_sd(0.01)), Change::kSettled);
  EXPECT_TRUE(f.driven());
}

TEST(FollowerStanding, SettlingEndsAfterSettleStepsUnsettled) {
  core::FollowerStanding f(120, 0.05);
  f.on_cycle(10, true, false);
  f.on_cycle(20, false, true);
  EXPECT_EQ(f.on_filtered(139, filter_with_range_sd(0.1)), Change::kNone);
  EXPECT_EQ(f.on_filtered(140, filter_with_range_sd(0.1)), Change::kSettleTimedOut);
  EXPECT_TRUE(f.driven());
}

TEST(FollowerStanding, SilentAgainWhileSettlingItIsLostAndSettlesAfresh) {
  core::FollowerStanding f(120, 0.05);
  f.on_cycle(10, true, false);
  f.on_cycle(20, false, true);
  EXPECT_EQ(f.on_cycle(30, true, false), Change::kLost);
  EXPECT_FALSE(f.settling());
  EXPECT_EQ(f.on_filtered(200, filter_with_range_sd(0.01)), Change::kNone);  // lost: nothing to settle
  EXPECT_EQ(f.on_cycle(300, false, true), Change::kBack);
  EXPECT_EQ(f.on_filtered(419, filter_with_range_sd(0.1)), Change::kNone);
}

TEST(FollowerStanding, SetLostWaitsForAFreshMeasurement) {
  core::FollowerStanding f(0, 0.05);
  f.set_lost();
  EXPECT_EQ(f.on_cycle(5, false, false), Change::kNone);
  EXPECT_EQ(f.on_cycle(6, false, true), Change::kBack);
  EXPECT_EQ(f.on_filtered(6, filter_with_range_sd(0.1)), Change::kSettleTimedOut);  // settle_steps 0
}

}  // namespace
}  // namespace formation
