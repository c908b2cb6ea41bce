// The live view's pure parts: the uncertainty ellipse and the estimate's
// placement (perturbation-tested), the view model's bookkeeping, the Foxglove
// protocol's messages and one client's checks, the 3D scene.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <nlohmann/json.hpp>

#include "formation/view/foxglove.h"
#include "formation/view/scene.h"
#include "formation/view/view_model.h"
#include "test_support.h"

namespace formation::view {
namespace {

namespace pb = ::formation::proto;

pb::RecordEntry pose_entry(std::uint32_t robot, double t, const core::Pose& p) {
  pb::RecordEntry e;
  auto* r = e.mutable_pose();
  r->set_robot(robot);
  r->mutable_stamp()->set_sim_time(t);
  r->mutable_stamp()->set_stamp_ns(1000000000ULL + static_cast<std::uint64_t>(t * 1e9));
  r->set_x(p.x);
  r->set_y(p.y);
  r->set_theta(p.theta);
  return e;
}

pb::RecordEntry estimate_entry(std::uint32_t follower, double t, const core::State& s, double d, bool lost = false) {
  pb::RecordEntry e;
  auto* r = e.mutable_estimate();
  r->set_follower(follower);
  r->mutable_stamp()->set_sim_time(t);
  r->set_rho(s(0));
  r->set_psi(s(1));
  r->set_beta(s(2));
  const Eigen::Matrix3d p = Eigen::Vector3d(4e-4, 1e-4, 1e-4).asDiagonal();
  for (int i = 0; i < 9; ++i) r->add_covariance(p(i / 3, i % 3));
  r->set_det_j(0.5);
  r->set_nees_valid(true);
  r->set_nees(2.5);
  r->set_observable(true);
  r->set_lost(lost);
  r->set_marker_offset(d);
  r->set_rho_des(0.3);
  r->set_psi_des(M_PI / 2);
  return e;
}

/// The leader's input at t, flying active sensing when `active`: planned
/// straight along x at 0.3 m/s from the origin, exciting by `excitation`.
pb::RecordEntry leader_input_entry(double t, bool active, double excitation = 0.2) {
  pb::RecordEntry e;
  auto* r = e.mutable_leader_input();
  r->mutable_stamp()->set_sim_time(t);
  r->set_v(0.3);
  r->set_omega(excitation);
  r->set_active(active);
  r->set_excitation_on(active && excitation != 0.0);
  r->set_planned_omega(active ? 0.0 : excitation);
  r->set_planned_x(active ? 0.3 * t : 0.0);
  r->set_cross_track(active ? 0.01 : 0.0);
  return e;
}

std::string base64_decode(const std::string& in) {
  static const std::string kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::uint32_t buf = 0;
  int bits = 0;
  for (char c : in) {
    if (c == '=') break;
    buf = (buf << 6) | static_cast<std::uint32_t>(kAlphabet.find(c));
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((buf >> bits) & 0xff));
    }
  }
  return out;
}

TEST(CovarianceEllipse, AxisAlignedGivesTheSigmasAlongTheAxes) {
  // Arrange
  const Eigen::Matrix2d cov = Eigen::Vector2d(4.0, 1.0).asDiagonal();
  // Act
  const Ellipse e = covariance_ellipse(Eigen::Vector2d(1, 2), cov, 2.0);
  // Assert
  EXPECT_NEAR(e.a, 4.0, 1e-12);
  EXPECT_NEAR(e.b, 2.0, 1e-12);
  EXPECT_NEAR(std::sin(e.angle), 0.0, 1e-12);  // along x, either way
  EXPECT_TRUE(e.centre.isApprox(Eigen::Vector2d(1, 2)));
}

TEST(CovarianceEllipse, RotatedCovarianceGivesItsMajorAxisDirection) {
  const double angle = 0.7;
  const Eigen::Matrix2d r = Eigen::Rotation2Dd(angle).toRotationMatrix();
  const Eigen::Matrix2d cov = r * Eigen::Vector2d(9.0, 0.25).asDiagonal() * r.transpose();
  const Ellipse e = covariance_ellipse(Eigen::Vector2d::Zero(), cov, 1.0);
  EXPECT_NEAR(e.a, 3.0, 1e-9);
  EXPECT_NEAR(e.b, 0.5, 1e-9);
  EXPECT_NEAR(std::sin(2 * (e.angle - angle)), 0.0, 1e-9);  // the same axis (modulo pi)
}

TEST(CovarianceEllipse, RoundOffBelowZeroCountsAsZero) {
  Eigen::Matrix2d cov;
  cov << 1.0, 1.0, 1.0, 1.0 - 1e-15;  // singular, a tiny negative eigenvalue
  const Ellipse e = covariance_ellipse(Eigen::Vector2d::Zero(), cov, 2.0);
  EXPECT_TRUE(std::isfinite(e.b));
  EXPECT_NEAR(e.b, 0.0, 1e-6);
  EXPECT_NEAR(e.a, 2.0 * std::sqrt(2.0), 1e-9);
}

TEST(PlaceEstimate, JacobianMatchesFiniteDifferencesAtSeveralPoints) {
  for (const core::Pose leader : {core::Pose{0, 0, 0}, core::Pose{1.5, -2, 2.8}, core::Pose{-3, 0.5, -M_PI}})
    for (const Eigen::Vector2d& s : {Eigen::Vector2d(0.3, M_PI / 2), Eigen::Vector2d(0.05, -3.1),
                                     Eigen::Vector2d(2.0, 0.0), Eigen::Vector2d(1.0, M_PI)}) {
      const auto f = [&](const Eigen::Vector2d& x) {
        return place_estimate(leader, x(0), x(1), Eigen::Matrix3d::Zero()).marker;
      };
      const Eigen::Matrix2d numeric = test::numeric_jacobian<2, 2>(f, s, 1e-6);
      EXPECT_TRUE(placement_jacobian(leader, s(0), s(1)).isApprox(numeric, 1e-7))
          << "leader theta " << leader.theta << ", rho " << s(0) << ", psi " << s(1);
    }
}

TEST(PlaceEstimate, PutsTheTrueStateOnTheFollowersMarker) {
  // Arrange: the state of two world poses (the core's frames).
  const core::Pose leader{1.0, 2.0, 0.4}, follower{0.6, 2.5, -0.3};
  const double d = 0.1;
  const core::State s = core::relative_state(leader, follower, d);
  // Act
  const PlacedEstimate p = place_estimate(leader, s(0), s(1), Eigen::Matrix3d::Identity());
  // Assert
  EXPECT_TRUE(p.marker.isApprox(core::marker_position(follower, d), 1e-12));
}

TEST(PlaceEstimate, CovarianceIsTheJacobianSandwich) {
  const core::Pose leader{0, 0, 0.3};
  Eigen::Matrix3d p;
  p << 4e-4, 1e-5, 0, 1e-5, 1e-4, 0, 0, 0, 1e-4;
  const Eigen::Matrix2d j = placement_jacobian(leader, 0.5, 1.0);
  const PlacedEstimate placed = place_estimate(leader, 0.5, 1.0, p);
  EXPECT_TRUE(placed.covariance.isApprox(j * p.topLeftCorner<2, 2>() * j.transpose(), 1e-12));
}

TEST(ViewModel, RangeErrorWaitsForBothPosesOfItsStep) {
  // Arrange: an estimate comes before the poses of its step.
  ViewModel m;
  const core::Pose leader{0, 0, 0}, follower{-0.3, 0.1, 0.0};
  const double d = 0.1;
  const core::State truth = core::relative_state(leader, follower, d);
  core::State est = truth;
  est(0) += 0.02;
  m.ingest(estimate_entry(1, 1.0, est, d), 0);
  ASSERT_FALSE(m.estimates().at(1).range_error.has_value());
  // Act
  m.ingest(pose_entry(0, 1.0, leader), 0);
  m.ingest(pose_entry(1, 1.0, follower), 0);
  // Assert
  const EstimateView& e = m.estimates().at(1);
  ASSERT_TRUE(e.range_error.has_value());
  EXPECT_NEAR(*e.range_error, 0.02, 1e-12);
  ASSERT_TRUE(e.truth.has_value());
  EXPECT_TRUE(e.truth->isApprox(core::marker_position(follower, d)));
  ASSERT_TRUE(e.slot.has_value());
  EXPECT_TRUE(e.slot->isApprox(Eigen::Vector2d(0.0, 0.3), 1e-12));  // rho_des 0.3 at psi_des 90 deg
}

TEST(ViewModel, AnEstimateWhosePosesNeverComeIsChartedWithoutTruth) {
  ViewModel m;
  m.ingest(estimate_entry(1, 1.0, core::State(0.3, 1.0, 0.0), 0.1), 0);
  for (int k = 0; k <= 60; ++k) {  // 0.6 s of newer poses, none at t = 1.0
    m.ingest(pose_entry(0, 1.01 + 0.01 * k, {}), 0);
    m.ingest(pose_entry(1, 1.01 + 0.01 * k, {-0.3, 0, 0}), 0);
  }
  bool charted = false;
  for (const HistoryPoint& p : m.history_since(0, 100000))
    if (p.kind == HistoryPoint::Kind::kChart && p.id == 1 && p.t == 1.0) charted = std::isnan(p.v[2]);
  EXPECT_TRUE(charted);
}

TEST(ViewModel, HistoryCursorGivesOnlyWhatCameAfterIt) {
  ViewModel m;
  m.ingest(pose_entry(0, 0.0, {}), 0);
  std::uint64_t cursor = 0;
  (void)m.frame_json(&cursor, 0);
  m.ingest(pose_entry(0, 1.0, {1, 0, 0}), 0);
  const auto j = nlohmann::json::parse(m.frame_json(&cursor, 0));
  ASSERT_EQ(j["history"].size(), 1u);
  EXPECT_EQ(j["history"][0][2], 1.0);
  EXPECT_EQ(nlohmann::json::parse(m.frame_json(&cursor, 0))["history"].size(), 0u);
}

TEST(ViewModel, LearnsTheFollowersFromTheSamples) {
  ViewModel m;
  m.ingest(estimate_entry(3, 0.1, core::State(0.3, 1, 0), 0.1), 0);
  EXPECT_EQ(m.max_follower(), 3u);
}

TEST(ViewModel, AProcessIsSilentOnceItsHeartbeatIsOld) {
  ViewModel m;
  pb::RecordEntry e;
  e.mutable_health()->set_topic("formation/health/executor1");
  m.ingest(e, 1'000'000'000);
  const ProcessView& p = m.processes().at("formation/health/executor1");
  EXPECT_TRUE(m.alive(p, 2'500'000'000));
  EXPECT_FALSE(m.alive(p, 3'500'000'000));
}

TEST(ViewModel, ImplausiblePoseIsNotDrawn) {
  ViewModel m;
  m.ingest(pose_entry(0, 0.0, {NAN, 0, 0}), 0);
  EXPECT_TRUE(m.robots().empty());
}

TEST(ViewModel, ActiveSensingShowsTheExcitationAndThePlannedPath) {
  ViewModel m;
  for (int k = 0; k <= 10; ++k) m.ingest(leader_input_entry(0.01 * k, true), 0);

  const auto j = nlohmann::json::parse(m.frame_json(nullptr, 0));

  ASSERT_TRUE(j.contains("leader_input"));
  EXPECT_EQ(j["leader_input"]["excitation_on"], true);
  EXPECT_NEAR(j["leader_input"]["excitation"].get<double>(), 0.2, 1e-12);
  EXPECT_NEAR(j["leader_input"]["cross_track"].get<double>(), 0.01, 1e-12);
  EXPECT_NEAR(j["leader_input"]["planned"]["x"].get<double>(), 0.03, 1e-12);
  int planned = 0;
  for (const auto& h : j["history"]) planned += h[0] == static_cast<int>(HistoryPoint::Kind::kPlanned);
  EXPECT_EQ(planned, 3);  // every trail_step (0.05 s) of 0.1 s: at 0, 0.05 and 0.1
  EXPECT_EQ(m.planned_trail().size(), 3u);
}

TEST(ViewModel, APaperLeaderHasNoPlannedPath) {
  ViewModel m;
  m.ingest(leader_input_entry(0.0, false), 0);
  m.ingest(leader_input_entry(0.1, false), 0);

  const auto j = nlohmann::json::parse(m.frame_json(nullptr, 0));

  EXPECT_EQ(j["leader_input"]["active"], false);
  EXPECT_FALSE(j["leader_input"].contains("excitation"));
  EXPECT_TRUE(m.planned_trail().empty());
}

TEST(ViewModel, ANonFiniteLeaderInputIsNotShown) {
  ViewModel m;
  pb::RecordEntry e = leader_input_entry(0.0, true);
  e.mutable_leader_input()->set_planned_x(NAN);

  m.ingest(e, 0);

  EXPECT_FALSE(m.leader_input().has_value());
}

TEST(Foxglove, MessageDataFrameLayout) {
  const std::string f = foxglove::message_data(0x01020304u, 0x1122334455667788ULL, "ab");
  ASSERT_EQ(f.size(), 15u);
  EXPECT_EQ(f[0], '\x01');
  EXPECT_EQ(f.substr(1, 4), std::string("\x04\x03\x02\x01", 4));  // little-endian
  EXPECT_EQ(f.substr(5, 8), std::string("\x88\x77\x66\x55\x44\x33\x22\x11", 8));
  EXPECT_EQ(f.substr(13), "ab");
}

TEST(Foxglove, Base64MatchesRfc4648Vectors) {
  EXPECT_EQ(foxglove::base64(""), "");
  EXPECT_EQ(foxglove::base64("f"), "Zg==");
  EXPECT_EQ(foxglove::base64("fo"), "Zm8=");
  EXPECT_EQ(foxglove::base64("foo"), "Zm9v");
  EXPECT_EQ(foxglove::base64("foob"), "Zm9vYg==");
  EXPECT_EQ(foxglove::base64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(foxglove::base64("foobar"), "Zm9vYmFy");
}

TEST(Foxglove, SchemaIsASelfContainedDescriptorSet) {
  // Arrange
  const std::string schema = foxglove::schema_of(::foxglove::SceneUpdate::descriptor());
  google::protobuf::FileDescriptorSet set;
  ASSERT_TRUE(set.ParseFromString(base64_decode(schema)));
  // Act: a fresh pool built from it alone, imports first.
  google::protobuf::DescriptorPool pool;
  for (const auto& f : set.file()) ASSERT_NE(pool.BuildFile(f), nullptr) << f.name();
  // Assert
  EXPECT_NE(pool.FindMessageTypeByName("foxglove.SceneUpdate"), nullptr);
  EXPECT_EQ(set.file(set.file_size() - 1).name(), "foxglove/SceneUpdate.proto");
}

class SessionTest : public ::testing::Test {
 protected:
  foxglove::Session session{{1, 2, 3}};
  static int level_of(const std::string& status) { return nlohmann::json::parse(status)["level"].get<int>(); }
};

TEST_F(SessionTest, SubscribeAndUnsubscribe) {
  EXPECT_TRUE(session.handle(R"({"op":"subscribe","subscriptions":[{"id":7,"channelId":2}]})").empty());
  EXPECT_EQ(session.subscriptions_of(2), std::vector<std::uint32_t>{7});
  EXPECT_TRUE(session.handle(R"({"op":"unsubscribe","subscriptionIds":[7]})").empty());
  EXPECT_FALSE(session.subscribed(2));
}

TEST_F(SessionTest, NotJsonIsAnError) {
  const auto r = session.handle("{oops");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(level_of(r[0]), 2);
}

TEST_F(SessionTest, UnknownOpIsAnErrorNamingIt) {
  const auto r = session.handle(R"({"op":"launchMissiles"})");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_NE(r[0].find("launchMissiles"), std::string::npos);
}

TEST_F(SessionTest, AnOpOfACapabilityNotOfferedNamesTheCapability) {
  const auto r = session.handle(R"({"op":"advertise","channels":[]})");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_NE(r[0].find("clientPublish"), std::string::npos);
}

TEST_F(SessionTest, AChannelThatDoesNotExistIsRefusedAndTheValidOnesTakeEffect) {
  const auto r =
      session.handle(R"({"op":"subscribe","subscriptions":[{"id":1,"channelId":99},{"id":2,"channelId":1}]})");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_NE(r[0].find("channel 99 does not exist"), std::string::npos);
  EXPECT_TRUE(session.subscribed(1));
  EXPECT_EQ(session.subscription_count(), 1u);
}

TEST_F(SessionTest, ASubscriptionIdInUseIsRefused) {
  (void)session.handle(R"({"op":"subscribe","subscriptions":[{"id":1,"channelId":1}]})");
  const auto r = session.handle(R"({"op":"subscribe","subscriptions":[{"id":1,"channelId":2}]})");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_FALSE(session.subscribed(2));
}

TEST_F(SessionTest, WrongFieldTypesAreErrors) {
  EXPECT_EQ(session.handle(R"({"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]})").size(), 1u);
  EXPECT_EQ(session.handle(R"({"op":"subscribe","subscriptions":{"id":1}})").size(), 1u);
  EXPECT_EQ(session.handle(R"(["op","subscribe"])").size(), 1u);
  EXPECT_EQ(session.handle(R"({"op":"unsubscribe","subscriptionIds":["1"]})").size(), 1u);
  EXPECT_EQ(session.subscription_count(), 0u);
}

TEST_F(SessionTest, AMessageLongerThanTheLimitIsRefusedUnread) {
  const std::string big(foxglove::kMaxClientMessage + 1, ' ');
  const auto r = session.handle(big);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_NE(r[0].find("longer than"), std::string::npos);
}

TEST_F(SessionTest, StatusQuotesInvalidUtf8Safely) {
  const auto r = session.handle("\xff\xfe");
  ASSERT_EQ(r.size(), 1u);
  EXPECT_FALSE(nlohmann::json::parse(r[0], nullptr, false).is_discarded());
}

TEST(Scene, DrawsEachRobotAndEachEstimateWithItsStanding) {
  // Arrange
  ViewModel m;
  const core::Pose leader{0, 0, 0}, follower{-0.3, 0.1, 0};
  m.ingest(pose_entry(0, 1.0, leader), 0);
  m.ingest(pose_entry(1, 1.0, follower), 0);
  m.ingest(estimate_entry(1, 1.0, core::relative_state(leader, follower, 0.1), 0.1, /*lost=*/true), 0);
  // Act
  const ::foxglove::SceneUpdate u = scene_update(m, 5);
  // Assert
  ASSERT_EQ(u.entities_size(), 3);
  EXPECT_EQ(u.entities(0).id(), "robot0");
  EXPECT_EQ(u.entities(0).frame_id(), "world");
  const auto& est = u.entities(2);
  EXPECT_EQ(est.id(), "estimate1");
  ASSERT_EQ(est.lines_size(), 1);
  EXPECT_EQ(est.lines(0).type(), ::foxglove::LinePrimitive::LINE_LOOP);
  EXPECT_GT(est.lines(0).color().r(), 0.8);  // lost: red
  ASSERT_EQ(est.texts_size(), 1);
  EXPECT_NE(est.texts(0).text().find("LOST"), std::string::npos);
}

TEST(Scene, AHeldFollowersEstimateIsDrawnStoppedAndSaysHeld) {
  ViewModel m;
  const core::Pose leader{0, 0, 0}, follower{-0.3, 0.1, 0};
  m.ingest(pose_entry(0, 1.0, leader), 0);
  m.ingest(pose_entry(1, 1.0, follower), 0);
  pb::RecordEntry e = estimate_entry(1, 1.0, core::relative_state(leader, follower, 0.1), 0.1);
  e.mutable_estimate()->set_held(true);
  m.ingest(e, 0);

  const ::foxglove::SceneUpdate u = scene_update(m, 5);

  ASSERT_EQ(u.entities_size(), 3);
  const auto& est = u.entities(2);
  ASSERT_EQ(est.lines_size(), 1);
  EXPECT_GT(est.lines(0).color().r(), 0.8);  // stopped: red
  ASSERT_EQ(est.texts_size(), 1);
  EXPECT_NE(est.texts(0).text().find("HELD"), std::string::npos);
  std::uint64_t cursor = 0;
  EXPECT_EQ(nlohmann::json::parse(m.frame_json(&cursor, 0))["estimates"][0]["held"], true);  // the web page's
}

TEST(Scene, ActiveSensingDrawsThePlannedPathAndSaysTheExcitation) {
  ViewModel m;
  for (int k = 0; k <= 10; ++k) m.ingest(leader_input_entry(0.01 * k, true), 0);

  const ::foxglove::SceneUpdate u = scene_update(m, 5);

  ASSERT_EQ(u.entities_size(), 1);
  EXPECT_EQ(u.entities(0).id(), "planned");
  ASSERT_EQ(u.entities(0).lines_size(), 1);
  EXPECT_EQ(u.entities(0).lines(0).points_size(), 3);
  ASSERT_EQ(u.entities(0).texts_size(), 1);
  EXPECT_NE(u.entities(0).texts(0).text().find("active sensing ON, excitation +0.20 rad/s"), std::string::npos);
}

TEST(Scene, TransformIsEachRobotsNewestPoseAsAYaw) {
  ViewModel m;
  m.ingest(pose_entry(2, 0.5, {0.0, 0.0, 0.0}), 0);
  m.ingest(pose_entry(2, 1.0, {1.0, -2.0, M_PI / 2}), 0);

  const ::foxglove::FrameTransforms t = transforms_of(m, 1234);

  ASSERT_EQ(t.transforms_size(), 1);
  EXPECT_EQ(t.transforms(0).child_frame_id(), "robot2");
  EXPECT_EQ(t.transforms(0).parent_frame_id(), "world");
  EXPECT_EQ(t.transforms(0).timestamp().nanos(), 1234);
  EXPECT_DOUBLE_EQ(t.transforms(0).translation().y(), -2.0);
  EXPECT_NEAR(t.transforms(0).rotation().z(), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(t.transforms(0).rotation().w(), std::sqrt(0.5), 1e-12);
}

}  // namespace
}  // namespace formation::view
