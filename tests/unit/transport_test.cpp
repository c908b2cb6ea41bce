// The Fast DDS wrapper in one process: a sample goes from a writer to a reader
// with its stamp, the QoS of each kind, and an XML profile replacing it.
#include "formation/transport/transport.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <thread>
#include <vector>

#include "eventually.h"

namespace formation::transport {
namespace {

constexpr int kDomain = 51;  // unique to this test program

ParticipantConfig config(const std::string& profiles = "") {
  ParticipantConfig c;
  c.domain = kDomain;
  c.name = "transport_test";
  c.profiles_file = profiles;
  return c;
}

bool eventually(const std::function<bool()>& p, double seconds = 5.0) { return test::eventually(p, seconds); }

TEST(SecurityIdentity, AFollowersOwnEstimatorIsItsHostsIdentity) {
  EXPECT_EQ(transport::identity_of("estimator2"), "estimator2");
  EXPECT_EQ(transport::host_of_identity("estimator2"), 2u);
  EXPECT_EQ(transport::host_of_identity("estimator"), 0u);
  const auto ids = transport::identities_of_host(2);
  EXPECT_NE(std::find(ids.begin(), ids.end(), "estimator2"), ids.end());
}

TEST(Transport, DeliversASampleWithItsStamp) {
  Participant participant(config());
  std::mutex m;
  std::vector<msg::VelocityCommand> got;
  Reader<msg::VelocityCommand> reader(participant, topics::command(3), QosKind::kRecord,
                                      [&](const msg::VelocityCommand& c) {
                                        std::lock_guard<std::mutex> lock(m);
                                        got.push_back(c);
                                      });
  Writer<msg::VelocityCommand> writer(participant, topics::command(3), QosKind::kStream, 8);
  ASSERT_TRUE(eventually([&] { return writer.matched() >= 1; }));
  Stamper stamp(0, 0);
  msg::VelocityCommand c;
  c.robot(3);
  stamp(c.header(), 1.25);
  c.v(0.3);
  c.omega(-0.1);
  ASSERT_TRUE(writer.write(c));
  ASSERT_TRUE(eventually([&] {
    std::lock_guard<std::mutex> lock(m);
    return !got.empty();
  }));
  std::lock_guard<std::mutex> lock(m);
  EXPECT_EQ(got[0].robot(), 3u);
  EXPECT_EQ(got[0].header().seq(), 1u);
  EXPECT_DOUBLE_EQ(got[0].header().sim_time(), 1.25);
  EXPECT_GT(got[0].header().stamp_ns(), 0u);
  EXPECT_DOUBLE_EQ(got[0].v(), 0.3);
}

TEST(Transport, AWriterKnowsTheParticipantsOfItsReaders) {
  Participant a(config()), b(config()), c(config());
  Writer<msg::RobotPose> writer(a, topics::pose(1), QosKind::kStream);
  Reader<msg::RobotPose> in_b(b, topics::pose(1), QosKind::kStream, [](const msg::RobotPose&) {});
  Reader<msg::RobotPose> also_in_b(b, topics::pose(1), QosKind::kRecord, [](const msg::RobotPose&) {});
  Reader<msg::RobotPose> in_c(c, topics::pose(1), QosKind::kStream, [](const msg::RobotPose&) {});
  ASSERT_TRUE(eventually([&] { return writer.matched() == 3; }));
  EXPECT_EQ(writer.matched_peers().size(), 2u);  // three readers, two participants
}

TEST(Transport, AHeartbeatReachesAPeerOnceThePeersHeartbeatIsMatched) {
  Participant a(config()), b(config());
  Heartbeat beat_a(a, Role::kExecutor, 1);
  Writer<msg::RobotPose> writer(a, topics::pose(1), QosKind::kStream);
  Reader<msg::RobotPose> reader(b, topics::pose(1), QosKind::kStream, [](const msg::RobotPose&) {});
  ASSERT_TRUE(eventually([&] { return writer.matched() == 1; }));
  const PeerSet peers = peers_of(writer);
  EXPECT_FALSE(beat_a.reaches(peers));  // b has no hello reader yet
  Heartbeat beat_b(b, Role::kVision, 1);
  EXPECT_TRUE(eventually([&] { return beat_a.reaches(peers); }));
}

TEST(Transport, AHeartbeatHearsItsPeersButNotItself) {
  Participant a(config()), b(config());
  Heartbeat beat_a(a, Role::kExecutor, 2), beat_b(b, Role::kVision, 2);
  beat_a.publish(0.0, HealthCounters{});
  beat_b.publish(0.0, HealthCounters{});
  ASSERT_TRUE(eventually([&] { return beat_a.peers_heard() == 1 && beat_b.peers_heard() == 1; }));
  beat_a.publish(0.5, HealthCounters{});  // its own heartbeat again: still one peer
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(beat_a.peers_heard(), 1u);
}

TEST(Transport, AHeartbeatSaysHelloOnceAndTheServicesDoNotReadHealth) {
  Participant a(config()), b(config());
  Heartbeat beat_a(a, Role::kExecutor, 3), beat_b(b, Role::kVision, 3);
  Writer<msg::RobotPose> writer(a, topics::pose(3), QosKind::kStream);
  Reader<msg::RobotPose> reader(b, topics::pose(3), QosKind::kStream, [](const msg::RobotPose&) {});
  ASSERT_TRUE(eventually([&] { return writer.matched() == 1 && beat_a.reaches(peers_of(writer)); }));
  for (int k = 0; k < 5; ++k) beat_b.publish(0.5 * k, HealthCounters{});
  ASSERT_TRUE(eventually([&] { return beat_a.peers_heard() == 1; }));
  // Both heartbeats' endpoints are matched by now; health reaches no service.
  EXPECT_EQ(beat_a.health_readers(), 0);
  EXPECT_EQ(beat_b.health_readers(), 0);
  Reader<msg::Health> recorder(b, topics::health(Role::kExecutor, 3), QosKind::kRecord, [](const msg::Health&) {});
  EXPECT_TRUE(eventually([&] { return beat_a.health_readers() == 1; }));
}

ParticipantConfig run_config(std::uint32_t run) {
  ParticipantConfig c = config();
  c.run = run;
  return c;
}

TEST(Transport, TwoRunsOnOneDomainNeverMatch) {
  Participant run_a(run_config(0x0000a001)), run_b(run_config(0x0000b002));
  Writer<msg::VelocityCommand> writer(run_a, topics::command(1), QosKind::kStream, 8);
  Reader<msg::VelocityCommand> reader(run_b, topics::command(1), QosKind::kStream, [](const msg::VelocityCommand&) {});
  Reader<msg::VelocityCommand> same_run(run_a, topics::command(1), QosKind::kStream,
                                        [](const msg::VelocityCommand&) {});

  ASSERT_TRUE(eventually([&] { return same_run.matched() == 1; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // discovery has long seen the other run

  EXPECT_EQ(reader.matched(), 0);
  EXPECT_EQ(writer.matched(), 1);
}

TEST(Transport, AReaderRefusesAndCountsASampleStampedWithAnotherRun) {
  Participant participant(run_config(0x0000c003));
  std::atomic<int> delivered{0};
  Reader<msg::VelocityCommand> reader(participant, topics::command(2), QosKind::kRecord,
                                      [&](const msg::VelocityCommand&) { ++delivered; });
  Writer<msg::VelocityCommand> writer(participant, topics::command(2), QosKind::kStream, 8);
  ASSERT_TRUE(eventually([&] { return writer.matched() == 1; }));
  Stamper own(0, 0x0000c003), stale(0, 0x0000d004);
  msg::VelocityCommand c;

  stale(c.header(), 0.1);
  ASSERT_TRUE(writer.write(c));
  own(c.header(), 0.2);
  ASSERT_TRUE(writer.write(c));

  ASSERT_TRUE(eventually([&] { return reader.received() == 2; }));
  EXPECT_EQ(delivered.load(), 1);
  EXPECT_EQ(reader.foreign(), 1u);
}

TEST(Transport, AReaderKnowsTheParticipantsOfItsMatchedWriters) {
  Participant a(config()), b(config());
  Reader<msg::Health> reader(a, topics::health(Role::kEstimator, 0), QosKind::kState, [](const msg::Health&) {});
  auto writer = std::make_unique<Writer<msg::Health>>(b, topics::health(Role::kEstimator, 0), QosKind::kState, 1);
  Writer<msg::RobotPose> from_b(b, topics::pose(5), QosKind::kStream);
  Reader<msg::RobotPose> in_a(a, topics::pose(5), QosKind::kStream, [](const msg::RobotPose&) {});

  ASSERT_TRUE(eventually([&] { return reader.matched_writer_peers().size() == 1 && from_b.matched() == 1; }));
  EXPECT_EQ(reader.matched_writer_peers(), in_a.matched_writer_peers());  // both: participant b
  writer.reset();
  EXPECT_TRUE(eventually([&] { return reader.matched_writer_peers().empty(); }));
}

TEST(Transport, AReaderTellsTheWriterOfEachSample) {
  Participant a(config()), b(config());
  std::mutex m;
  std::vector<Guid> writers;
  Reader<msg::VelocityCommand> reader(a, topics::command(6), QosKind::kRecord,
                                      Reader<msg::VelocityCommand>::OriginCallback(
                                          [&](const msg::VelocityCommand&, const Guid& w) {
                                            std::lock_guard<std::mutex> lock(m);
                                            writers.push_back(w);
                                          }));
  Writer<msg::VelocityCommand> writer(b, topics::command(6), QosKind::kStream, 8);
  ASSERT_TRUE(eventually([&] { return writer.matched() == 1; }));

  ASSERT_TRUE(writer.write(msg::VelocityCommand{}));

  ASSERT_TRUE(eventually([&] {
    std::lock_guard<std::mutex> lock(m);
    return writers.size() == 1;
  }));
  EXPECT_EQ(PeerSet{prefix_of(writers[0])}, reader.matched_writer_peers());
}

TEST(Transport, AHeartbeatStartedLateHearsTheHellosSaidBeforeIt) {
  Participant a(config()), b(config());
  Heartbeat beat_a(a, Role::kExecutor, 4, false);
  beat_a.publish(0.0, HealthCounters{});
  beat_a.publish(0.5, HealthCounters{});
  Heartbeat beat_b(b, Role::kVision, 4);  // a restart mid-run
  EXPECT_TRUE(eventually([&] { return beat_b.peers_heard() == 1; }));
}

TEST(Transport, AKeyedStreamWriterKeepsItsDepthPerInstanceWithoutRefusing) {
  // The estimate: one instance per follower, keep-last 256 each. Fast DDS's
  // default caps (10 instances, 5000 samples) made the writer refuse every
  // write of followers 11 and up (3000 of these 12000 got out).
  Participant participant(config());
  Writer<msg::FollowerEstimate> writer(participant, topics::kEstimate, QosKind::kStream, 256);
  Reader<msg::FollowerEstimate> reader(participant, topics::kEstimate, QosKind::kStream,
                                       [](const msg::FollowerEstimate&) {}, 8);
  ASSERT_TRUE(eventually([&] { return writer.matched() == 1; }));
  constexpr std::uint32_t kFollowers = 40;
  constexpr int kRounds = 300;  // beyond the depth: every instance drops its oldest
  msg::FollowerEstimate e;
  for (int k = 0; k < kRounds; ++k)
    for (std::uint32_t f = 1; f <= kFollowers; ++f) {
      e.follower(f);
      writer.write(e);
    }
  EXPECT_EQ(writer.failed(), 0u);
  EXPECT_EQ(writer.written(), static_cast<std::uint64_t>(kFollowers) * kRounds);
}

TEST(Transport, EachKindGetsItsDocumentedQos) {
  Participant participant(config());
  Writer<msg::RobotPose> stream_writer(participant, topics::pose(1), QosKind::kStream, 256);
  Reader<msg::RobotPose> stream_reader(participant, topics::pose(1), QosKind::kStream, [](const msg::RobotPose&) {}, 8);
  Reader<msg::RobotPose> record_reader(participant, topics::pose(1), QosKind::kRecord, [](const msg::RobotPose&) {});
  Reader<msg::RobotPose> tap_reader(participant, topics::pose(1), QosKind::kTap, [](const msg::RobotPose&) {}, 64);
  Writer<msg::FormationSetpoint> state_writer(participant, topics::kSetpoint, QosKind::kState, 8);
  EXPECT_TRUE(stream_writer.qos().reliable);
  EXPECT_EQ(stream_writer.qos().depth, 256);
  EXPECT_FALSE(stream_reader.qos().reliable);
  EXPECT_EQ(stream_reader.qos().depth, 8);
  EXPECT_TRUE(record_reader.qos().reliable);
  EXPECT_TRUE(record_reader.qos().keep_all);
  EXPECT_FALSE(tap_reader.qos().reliable);
  EXPECT_FALSE(tap_reader.qos().keep_all);
  EXPECT_EQ(tap_reader.qos().depth, 64);
  EXPECT_TRUE(state_writer.qos().transient_local);
}

TEST(Transport, AnXmlProfileOfTheKindsNameReplacesItsQos) {
  const std::string path = ::testing::TempDir() + "formation_qos_test.xml";
  std::ofstream(path) << R"(<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
  <data_writer profile_name="formation_stream_writer">
    <topic><historyQos><kind>KEEP_LAST</kind><depth>7</depth></historyQos></topic>
    <qos><reliability><kind>BEST_EFFORT</kind></reliability></qos>
  </data_writer>
</profiles></dds>)";
  Participant participant(config(path));
  Writer<msg::RobotPose> writer(participant, topics::pose(2), QosKind::kStream, 256);
  Writer<msg::FormationSetpoint> untouched(participant, topics::kSetpoint, QosKind::kState, 8);
  EXPECT_EQ(writer.qos().depth, 7);
  EXPECT_FALSE(writer.qos().reliable);
  EXPECT_TRUE(untouched.qos().reliable);
  std::remove(path.c_str());
}

TEST(Transport, AMissingProfilesFileIsNamed) {
  try {
    Participant participant(config("/nonexistent/qos.xml"));
    FAIL() << "expected TransportError";
  } catch (const TransportError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/qos.xml"), std::string::npos);
  }
}

TEST(Transport, AProfilesFileThatIsNotFastDdsXmlIsNamed) {
  const std::string path = ::testing::TempDir() + "broken_profiles.xml";
  std::ofstream(path) << "<profiles><participant profile_name=\"p\"><rtps><builtin>";  // cut short
  const auto err = check_profiles_file(path);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find(path), std::string::npos);
  EXPECT_NE(err->find("not a valid"), std::string::npos);
}

TEST(Transport, TheShippedUdpProfileLoads) {
  EXPECT_EQ(check_profiles_file(FORMATION_SOURCE_DIR "/deploy/qos/udpv4_only.xml"), std::nullopt);
}

/// Sends n commands on robot 1's command topic, one every period, from one
/// participant to a reader in another that has `fault` injected; returns the
/// received samples with their arrival time [ns, CLOCK_REALTIME].
std::vector<std::pair<msg::VelocityCommand, std::int64_t>> send_through(const std::string& fault, int n,
                                                                         double period) {
  ParticipantConfig rc = config();
  rc.faults.push_back(netem::parse_link_fault(fault));
  rc.fault_seed = 3;
  Participant sender(config()), receiver(rc);
  std::mutex m;
  std::vector<std::pair<msg::VelocityCommand, std::int64_t>> got;
  Reader<msg::VelocityCommand> reader(receiver, topics::command(1), QosKind::kStream,
                                      [&](const msg::VelocityCommand& c) {
                                        const auto now = runtime::SimClock::wall_ns();
                                        std::lock_guard<std::mutex> lock(m);
                                        got.emplace_back(c, now);
                                      }, 64);
  Writer<msg::VelocityCommand> writer(sender, topics::command(1), QosKind::kStream, 64);
  EXPECT_TRUE(eventually([&] { return writer.matched() >= 1 && reader.matched() >= 1; }));
  Stamper stamp(0, 0);
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) {
    std::this_thread::sleep_until(start + std::chrono::duration<double>(i * period));
    msg::VelocityCommand c;
    c.robot(1);
    stamp(c.header(), i * period);
    writer.write(c);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the last ones in flight
  std::lock_guard<std::mutex> lock(m);
  return got;
}

TEST(TransportInjection, AFixedDelayIsMeasuredBackOnTheReceivingSide) {
  const auto got = send_through("cmd:robot=1:delay=50ms", 200, 0.005);
  ASSERT_EQ(got.size(), 200u);
  double sum = 0.0;
  for (const auto& [c, at] : got) sum += (at - static_cast<std::int64_t>(c.header().stamp_ns())) * 1e-9;
  EXPECT_NEAR(sum / got.size(), 0.050, 0.001);
}

TEST(TransportInjection, DropRateWithinBinomialBounds) {
  const auto got = send_through("cmd:drop=0.2", 1000, 0.001);
  // Binomial(1000, 0.8) received: sd 12.6; 5 sd either side.
  EXPECT_NEAR(static_cast<double>(got.size()), 800.0, 5 * 12.6);
}

TEST(TransportInjection, JitterWithReorderDeliversOutOfOrderAndLosesNothing) {
  const auto got = send_through("cmd:delay=20ms:jitter=15ms:reorder", 300, 0.002);
  ASSERT_EQ(got.size(), 300u);
  int overtaken = 0;
  for (std::size_t i = 1; i < got.size(); ++i) overtaken += got[i].first.header().seq() < got[i - 1].first.header().seq();
  EXPECT_GT(overtaken, 10);
}

TEST(TransportInjection, WithoutReorderTheOrderIsKept) {
  const auto got = send_through("cmd:delay=20ms:jitter=15ms", 300, 0.002);
  ASSERT_EQ(got.size(), 300u);
  for (std::size_t i = 1; i < got.size(); ++i) ASSERT_GT(got[i].first.header().seq(), got[i - 1].first.header().seq());
}

TEST(TransportInjection, OnlyTheNamedLinkIsAffected) {
  EXPECT_EQ(link_of(topics::command(3)), (std::pair<std::string, std::uint32_t>{"cmd", 3}));
  EXPECT_EQ(link_of(topics::observations(0)), (std::pair<std::string, std::uint32_t>{"obs", 0}));
  EXPECT_EQ(link_of(topics::kEstimate), (std::pair<std::string, std::uint32_t>{"estimate", 0}));
  const auto got = send_through("cmd:robot=2:delay=200ms", 20, 0.005);  // robot 2's link, not robot 1's
  ASSERT_EQ(got.size(), 20u);
  for (const auto& [c, at] : got) EXPECT_LT((at - static_cast<std::int64_t>(c.header().stamp_ns())) * 1e-9, 0.05);
}

TEST(Transport, ProfileNamesFollowTheKind) {
  EXPECT_EQ(qos_profile_name(QosKind::kStream, true), "formation_stream_writer");
  EXPECT_EQ(qos_profile_name(QosKind::kRecord, false), "formation_record_reader");
  EXPECT_EQ(topics::pose(4), "formation/robot4/pose");
}

}  // namespace
}  // namespace formation::transport
