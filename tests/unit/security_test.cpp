// DDS Security with the project's material (deploy/security/make_security.sh):
// authenticated robots exchange samples as their permissions allow; a
// participant without certificates, or with another CA's, gets and delivers
// nothing; a follower cannot write another follower's commands. Label security.
#include <gtest/gtest.h>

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

constexpr int kDomain = 60;  // unique to this test program

class Security : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = ::testing::TempDir() + "formation_security";
    other_ = ::testing::TempDir() + "formation_security_other";
    for (const auto& [d, ca] : {std::pair{dir_, "formation"}, std::pair{other_, "intruder"}}) {
      std::filesystem::remove_all(d);
      const std::string cmd = "bash " FORMATION_SOURCE_DIR "/deploy/security/make_security.sh " + d + " 2 --ca-name " +
                              ca + " > /dev/null";
      ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    }
  }

  static ParticipantConfig config(const std::string& security_dir, std::uint32_t robot) {
    ParticipantConfig c;
    c.domain = kDomain;
    c.name = "security_test";
    c.udp_only = true;
    c.security_dir = security_dir;
    c.security_robot = robot;
    return c;
  }

  /// Writes n poses of robot 1 from `from`, one every 20 ms; returns how many `to` received.
  static int poses_through(Participant& from, Participant& to, int n = 50) {
    std::atomic<int> got{0};
    Reader<msg::RobotPose> reader(to, topics::pose(1), QosKind::kStream, [&](const msg::RobotPose&) { ++got; }, 64);
    Writer<msg::RobotPose> writer(from, topics::pose(1), QosKind::kStream);
    std::this_thread::sleep_for(std::chrono::seconds(2));  // discovery and the security handshake
    Stamper stamp(1, 0);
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

TEST_F(Security, AuthenticatedRobotsExchangeWhatTheyMay) {
  Participant follower(config(dir_, 1)), leader(config(dir_, 0));
  EXPECT_GT(poses_through(follower, leader), 40);  // follower 1's pose to the leader
}

TEST_F(Security, AParticipantWithoutCertificatesGetsNothing) {
  Participant follower(config(dir_, 1)), stranger(config("", 0));
  EXPECT_EQ(poses_through(follower, stranger), 0);
}

TEST_F(Security, AParticipantWithoutCertificatesDeliversNothing) {
  Participant stranger(config("", 0)), leader(config(dir_, 0));
  EXPECT_EQ(poses_through(stranger, leader), 0);
}

TEST_F(Security, ACertificateFromAnotherCaDeliversNothing) {
  Participant intruder(config(other_, 1)), leader(config(dir_, 0));
  EXPECT_EQ(poses_through(intruder, leader), 0);
}

TEST_F(Security, ProcessesSharingTheLeadersIdentityAllMatch) {
  // The leader's estimator, recorder, camera and executor all authenticate as robot 0.
  std::vector<std::unique_ptr<Participant>> leader;
  for (int i = 0; i < 4; ++i) leader.push_back(std::make_unique<Participant>(config(dir_, 0)));
  std::vector<std::unique_ptr<Writer<msg::LeaderInput>>> writers;
  std::vector<std::unique_ptr<Reader<msg::LeaderInput>>> readers;
  for (auto& p : leader) {
    writers.push_back(std::make_unique<Writer<msg::LeaderInput>>(*p, topics::kLeaderInput, QosKind::kStream));
    readers.push_back(std::make_unique<Reader<msg::LeaderInput>>(*p, topics::kLeaderInput, QosKind::kStream,
                                                                 [](const msg::LeaderInput&) {}));
  }
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  auto all_matched = [&] {
    for (const auto& w : writers)
      if (w->matched() < 4) return false;
    return true;
  };
  while (!all_matched() && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  for (std::size_t i = 0; i < writers.size(); ++i) EXPECT_EQ(writers[i]->matched(), 4) << "participant " << i;
}

TEST_F(Security, AFollowerCannotWriteAnotherFollowersCommands) {
  Participant follower(config(dir_, 1));
  EXPECT_THROW(Writer<msg::VelocityCommand>(follower, topics::command(2), QosKind::kStream), TransportError);
}

TEST_F(Security, AFollowerCannotWriteItsOwnCommandsEither) {
  Participant follower(config(dir_, 1));
  EXPECT_THROW(Writer<msg::VelocityCommand>(follower, topics::command(1), QosKind::kStream), TransportError);
}

TEST_F(Security, TheLeaderMayWriteEveryCommand) {
  Participant leader(config(dir_, 0));
  EXPECT_NO_THROW(Writer<msg::VelocityCommand>(leader, topics::command(2), QosKind::kStream));
}

}  // namespace
}  // namespace formation::transport
