// The Fast DDS wrapper in one process: a sample goes from a writer to a reader
// with its stamp, the QoS of each kind, and an XML profile replacing it.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <thread>

#include "formation/transport/transport.h"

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

template <class Pred>
bool eventually(Pred p, double seconds = 5.0) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!p()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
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
  Stamper stamp(0);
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

TEST(Transport, EachKindGetsItsDocumentedQos) {
  Participant participant(config());
  Writer<msg::RobotPose> stream_writer(participant, topics::pose(1), QosKind::kStream, 256);
  Reader<msg::RobotPose> stream_reader(participant, topics::pose(1), QosKind::kStream, [](const msg::RobotPose&) {}, 8);
  Reader<msg::RobotPose> record_reader(participant, topics::pose(1), QosKind::kRecord, [](const msg::RobotPose&) {});
  Writer<msg::FormationSetpoint> state_writer(participant, topics::kSetpoint, QosKind::kState, 8);
  EXPECT_TRUE(stream_writer.qos().reliable);
  EXPECT_EQ(stream_writer.qos().depth, 256);
  EXPECT_FALSE(stream_reader.qos().reliable);
  EXPECT_EQ(stream_reader.qos().depth, 8);
  EXPECT_TRUE(record_reader.qos().reliable);
  EXPECT_TRUE(record_reader.qos().keep_all);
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

TEST(Transport, ProfileNamesFollowTheKind) {
  EXPECT_EQ(qos_profile_name(QosKind::kStream, true), "formation_stream_writer");
  EXPECT_EQ(qos_profile_name(QosKind::kRecord, false), "formation_record_reader");
  EXPECT_EQ(topics::pose(4), "formation/robot4/pose");
}

}  // namespace
}  // namespace formation::transport
