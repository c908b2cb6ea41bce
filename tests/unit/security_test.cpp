// DDS Security with the project's material (deploy/security/make_security.sh):
// authenticated processes exchange samples as their permissions allow, in a
// run's partition; a participant without certificates, or with another CA's,
// gets and delivers nothing; a camera cannot write commands; a process cannot
// write another's health; a host's bundle holds no CA key and no other host's
// keys. Label security.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <vector>
#include <thread>

#include "formation/transport/transport.h"

namespace formation::transport {
namespace {

constexpr int kDomain = 67;  // unique to this test program

class Security : public ::testing::Test {
 protected:
  /// The material, made once for every test of the run (CTest fixture
  /// security.material, FORMATION_SECURITY_MATERIAL) or, run by hand, here.
  static void SetUpTestSuite() {
    const std::string base = FORMATION_SECURITY_MATERIAL;
    dir_ = base + "/formation";
    other_ = base + "/intruder";
    for (const auto& [d, ca] : {std::pair{dir_, "formation"}, std::pair{other_, "intruder"}}) {
      if (std::filesystem::exists(d + "/host2/executor2/permissions.smime")) continue;
      std::filesystem::remove_all(d);
      std::filesystem::remove_all(d + "-ca");
      const std::string cmd = "bash " FORMATION_SOURCE_DIR "/deploy/security/make_security.sh " + d + " 2 --ca-name " +
                              ca + " > /dev/null";
      ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    }
  }

  static constexpr std::uint32_t kRun = 0x5ec00001;

  /// The participant of `identity` from host `host`'s bundle, in run kRun.
  static ParticipantConfig config(const std::string& security_dir, std::uint32_t host, const std::string& identity) {
    ParticipantConfig c;
    c.domain = kDomain;
    c.name = "security_test";
    c.udp_only = true;
    c.run = kRun;
    c.security_dir = security_dir;
    c.security_host = host;
    c.security_identity = identity;
    return c;
  }

  /// Writes n poses of robot 1 from `from`, one every 20 ms; returns how many `to` received.
  /// Writing starts once the writer has matched the reader (discovery and the
  /// security handshake: seconds on a loaded machine), or after 2 s where no
  /// match is expected; a match awaited in vain for 30 s starts it anyway.
  static int poses_through(Participant& from, Participant& to, bool expect_match, int n = 50) {
    std::atomic<int> got{0};
    Reader<msg::RobotPose> reader(to, topics::pose(1), QosKind::kStream, [&](const msg::RobotPose&) { ++got; }, 64);
    Writer<msg::RobotPose> writer(from, topics::pose(1), QosKind::kStream);
    const auto start = std::chrono::steady_clock::now();
    const auto wait = expect_match ? std::chrono::seconds(30) : std::chrono::seconds(2);
    while (std::chrono::steady_clock::now() - start < wait && !(expect_match && writer.matched() >= 1))
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    Stamper stamp(1, kRun);
    for (int i = 0; i < n; ++i) {
      msg::RobotPose p;
      p.robot(1);
      stamp(p.header(), 0.01 * i);
      writer.write(p);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    return got.load();
  }

  static std::string dir_, other_;
};
std::string Security::dir_, Security::other_;

TEST_F(Security, AnExecutorsPoseReachesTheEstimator) {
  Participant executor(config(dir_, 1, "executor1")), estimator(config(dir_, 0, "estimator"));
  EXPECT_GT(poses_through(executor, estimator, true), 40);
}

TEST_F(Security, AParticipantWithoutCertificatesGetsNothing) {
  Participant executor(config(dir_, 1, "executor1")), stranger(config("", 0, ""));
  EXPECT_EQ(poses_through(executor, stranger, false), 0);
}

TEST_F(Security, AParticipantWithoutCertificatesDeliversNothing) {
  Participant stranger(config("", 0, "")), estimator(config(dir_, 0, "estimator"));
  EXPECT_EQ(poses_through(stranger, estimator, false), 0);
}

TEST_F(Security, ACertificateFromAnotherCaDeliversNothing) {
  Participant intruder(config(other_, 1, "executor1")), estimator(config(dir_, 0, "estimator"));
  EXPECT_EQ(poses_through(intruder, estimator, false), 0);
}

TEST_F(Security, ACameraCannotCreateACommandWriter) {
  Participant camera(config(dir_, 2, "vision2"));
  EXPECT_THROW(Writer<msg::VelocityCommand>(camera, topics::command(2), QosKind::kStream), TransportError);
}

TEST_F(Security, AnExecutorCannotWriteItsOwnCommands) {
  Participant executor(config(dir_, 1, "executor1"));
  EXPECT_THROW(Writer<msg::VelocityCommand>(executor, topics::command(1), QosKind::kStream), TransportError);
}

TEST_F(Security, TheEstimatorMayWriteEveryCommand) {
  Participant estimator(config(dir_, 0, "estimator"));
  EXPECT_NO_THROW(Writer<msg::VelocityCommand>(estimator, topics::command(2), QosKind::kStream));
}

TEST_F(Security, AFollowersOwnEstimatorMayWriteItsRobotsCommandAndEstimate) {
  Participant estimator(config(dir_, 1, "estimator1"));
  EXPECT_NO_THROW(Writer<msg::VelocityCommand>(estimator, topics::command(1), QosKind::kStream));
  EXPECT_NO_THROW(Writer<msg::FollowerEstimate>(estimator, topics::kEstimate, QosKind::kStream));
  EXPECT_NO_THROW(Heartbeat(estimator, Role::kEstimator, 1));
}

TEST_F(Security, AFollowersOwnEstimatorCannotCommandAnotherRobotNorTheLeadersInput) {
  Participant estimator(config(dir_, 1, "estimator1"));
  EXPECT_THROW(Writer<msg::VelocityCommand>(estimator, topics::command(2), QosKind::kStream), TransportError);
  EXPECT_THROW(Writer<msg::VelocityCommand>(estimator, topics::command(0), QosKind::kStream), TransportError);
  EXPECT_THROW(Writer<msg::LeaderInput>(estimator, topics::kLeaderInput, QosKind::kStream), TransportError);
}

TEST_F(Security, AFollowerCannotWriteAnotherProcesssHealth) {
  Participant executor(config(dir_, 2, "executor2"));
  EXPECT_THROW(Writer<msg::Health>(executor, topics::health(Role::kExecutor, 1), QosKind::kState, 1), TransportError);
  EXPECT_THROW(Writer<msg::Health>(executor, topics::health(Role::kEstimator, 0), QosKind::kState, 1),
               TransportError);
}

TEST_F(Security, AProcessMayWriteItsOwnHealth) {
  Participant executor(config(dir_, 2, "executor2"));
  EXPECT_NO_THROW(Heartbeat(executor, Role::kExecutor, 2));
}

TEST_F(Security, AToolMayWriteSetpointsButNoCommand) {
  Participant tool(config(dir_, 0, kToolIdentity));
  EXPECT_NO_THROW(Writer<msg::FormationSetpoint>(tool, topics::kSetpoint, QosKind::kState, 8));
  EXPECT_THROW(Writer<msg::VelocityCommand>(tool, topics::command(1), QosKind::kStream), TransportError);
}

TEST_F(Security, AFollowersLauncherCannotAnnounceTheRun) {
  Participant launcher(config(dir_, 1, "launcher1"));
  EXPECT_THROW(Writer<msg::LauncherStatus>(launcher, "formation/launch/leader", QosKind::kState, 1), TransportError);
}

TEST_F(Security, AFollowersLauncherCannotSpeakForAnotherHost) {
  Participant launcher(config(dir_, 1, "launcher1"));
  EXPECT_THROW(Writer<msg::LauncherStatus>(launcher, "formation/launch/host2", QosKind::kState, 1), TransportError);
  EXPECT_THROW(Writer<msg::ClockProbe>(launcher, "formation/launch/clock_reply2", QosKind::kStream, 1), TransportError);
}

TEST_F(Security, AFollowersLauncherMaySpeakForItsHost) {
  Participant launcher(config(dir_, 1, "launcher1"));
  EXPECT_NO_THROW(Writer<msg::LauncherStatus>(launcher, "formation/launch/host1", QosKind::kState, 1));
  EXPECT_NO_THROW(Writer<msg::ClockProbe>(launcher, "formation/launch/clock_reply1", QosKind::kStream, 1));
}

TEST_F(Security, AHostsBundleHoldsNoCaKeyAndNoOtherHostsKeys) {
  std::vector<std::string> keys;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir_ + "/host1"))
    if (e.path().filename().string().find("key") != std::string::npos)
      keys.push_back(std::filesystem::relative(e.path(), dir_ + "/host1").string());
  std::sort(keys.begin(), keys.end());

  EXPECT_EQ(keys, (std::vector<std::string>{"estimator1/key.pem", "executor1/key.pem", "launcher1/key.pem",
                                            "vision1/key.pem"}));
  EXPECT_TRUE(std::filesystem::exists(dir_ + "-ca/identity_ca_key.pem"));  // beside the bundles, not in them
}

}  // namespace
}  // namespace formation::transport
