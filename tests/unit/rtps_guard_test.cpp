// The RTPS guard (formation/rtps/guard.h) on datagrams written by
// MessageBuilder: what Fast DDS 2.9 mishandles is refused, what its writers
// send is admitted.
#include <gtest/gtest.h>

#include "formation/rtps/guard.h"
#include "formation/rtps/message.h"

namespace formation::rtps {
namespace {

const GuidPrefix kAlice{1, 15, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
const GuidPrefix kBob{1, 15, 9, 9, 9, 9, 5, 6, 7, 8, 9, 11};
constexpr std::int64_t kHuge = 0x7FFFFFFF00000000;  // the spoofed GAPs' end that pinned Fast DDS

Refusal inspect(const MessageBuilder& m, const Limits& limits = {}) {
  return rtps::inspect(m.bytes().data(), m.bytes().size(), limits);
}

TEST(RtpsGuard, AdmitsAWritersDataHeartbeatAndGap) {
  MessageBuilder m(kAlice);
  m.info_dst(kBob).info_ts(10, 0).data(entity::kUnknown, 0x00000103, 42, {0, 1, 0, 0, 7, 7, 7, 7});
  m.heartbeat(entity::kUnknown, 0x00000103, 33, 42, 5).gap(0x00000104, 0x00000103, 30, 33, 3);
  EXPECT_EQ(inspect(m), Refusal::kAdmitted);
}

TEST(RtpsGuard, AdmitsAnEmptyWritersHeartbeat) {
  MessageBuilder m(kAlice);
  m.heartbeat(entity::kSedpPublicationsReader, entity::kSedpPublicationsWriter, 1, 0, 1);
  EXPECT_EQ(inspect(m), Refusal::kAdmitted);
}

TEST(RtpsGuard, RefusesTheSpoofedGapThatPinnedFastDds) {
  MessageBuilder m(kAlice);
  m.info_dst(kBob).gap(entity::kSedpPublicationsReader, entity::kSedpPublicationsWriter, 1, kHuge);
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuard, RefusesAGapWiderThanItsLimitInsideTheSequenceRange) {
  MessageBuilder m(kAlice);
  m.gap(entity::kSedpPublicationsReader, entity::kSedpPublicationsWriter, 1, 1 + (1 << 20));
  EXPECT_EQ(inspect(m), Refusal::kGapTooWide);
}

TEST(RtpsGuard, AdmitsAGapExactlyAsWideAsItsLimit) {
  Limits limits;
  limits.max_gap_range = 1000;
  MessageBuilder m(kAlice);
  m.gap(0x00000104, 0x00000103, 5, 1005);
  EXPECT_EQ(inspect(m, limits), Refusal::kAdmitted);
}

TEST(RtpsGuard, RefusesAHeartbeatWithAHugeLastSequenceNumber) {
  MessageBuilder m(kAlice);
  m.info_dst(kBob).heartbeat(entity::kSedpSubscriptionsReader, entity::kSedpSubscriptionsWriter, 1, kHuge, 1);
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuard, RefusesANegativeSequenceNumber) {
  MessageBuilder m(kAlice);
  m.data(entity::kUnknown, 0x00000103, -5, {0, 1, 0, 0});
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuard, RefusesADatagramOneSequenceNumberPastTheCeiling) {
  Limits limits;
  MessageBuilder at(kAlice), below(kAlice);
  at.heartbeat(0, 0x00000103, 1, static_cast<std::int64_t>(limits.max_sequence), 1);
  below.heartbeat(0, 0x00000103, 1, static_cast<std::int64_t>(limits.max_sequence) - 1, 1);
  EXPECT_EQ(inspect(at), Refusal::kSequenceOutOfRange);
  EXPECT_EQ(inspect(below), Refusal::kAdmitted);
}

TEST(RtpsGuard, RefusesTheWholeDatagramWhenItsLastSubmessageIsBad) {
  MessageBuilder m(kAlice);
  m.info_dst(kBob).data(0, 0x00000103, 1, {0, 1, 0, 0}).gap(0x000003c7, 0x000003c2, 1, kHuge);
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuard, RefusesAnAckNackOfMoreThan256Bits) {
  MessageBuilder m(kAlice);
  m.acknack(0x00000104, 0x00000103, 1, 257, 1);
  EXPECT_EQ(inspect(m), Refusal::kMalformed);
}

TEST(RtpsGuard, AdmitsAnAckNackOf256Bits) {
  MessageBuilder m(kAlice);
  m.acknack(0x00000104, 0x00000103, 1, 256, 1);
  EXPECT_EQ(inspect(m), Refusal::kAdmitted);
}

TEST(RtpsGuard, RefusesASubmessageLongerThanTheDatagram) {
  MessageBuilder m(kAlice);
  m.raw(0x15, 0x05, 400, std::vector<std::uint8_t>(30, 0));
  EXPECT_EQ(inspect(m), Refusal::kMalformed);
}

TEST(RtpsGuard, RefusesATruncatedSubmessageHeader) {
  MessageBuilder m(kAlice);
  auto bytes = m.info_dst(kBob).bytes();
  bytes.push_back(0x15);
  bytes.push_back(0x01);
  EXPECT_EQ(rtps::inspect(bytes.data(), bytes.size()), Refusal::kMalformed);
}

TEST(RtpsGuard, RefusesDataWhoseInlineQosStartsPastTheSubmessage) {
  MessageBuilder m(kAlice);
  std::vector<std::uint8_t> body{0, 0, 200, 0};  // octetsToInlineQos 200
  body.resize(24, 0);
  m.raw(0x15, 0x07, static_cast<std::uint16_t>(body.size()), body);
  EXPECT_EQ(inspect(m), Refusal::kMalformed);
}

/// A DATA_FRAG carrying fragment `first` (one fragment) of 100-byte fragments
/// of a 300-byte sample: fragments 1-3 start inside it.
MessageBuilder data_frag(std::uint8_t first) {
  MessageBuilder m(kAlice);
  std::vector<std::uint8_t> body{0, 0, 28, 0, 0, 0, 0, 0, 0, 0, 1, 3, 0, 0, 0, 0, 1, 0, 0, 0,
                                 first, 0, 0, 0, 1, 0, 100, 0, 44, 1, 0, 0};
  body.resize(body.size() + 100, 0);
  m.raw(0x16, 0x01, static_cast<std::uint16_t>(body.size()), body);
  return m;
}

TEST(RtpsGuard, RefusesAFragmentStartingPastItsSample) {
  EXPECT_EQ(inspect(data_frag(5)), Refusal::kMalformed);
}

TEST(RtpsGuard, AdmitsTheLastFragmentOfASample) {
  EXPECT_EQ(inspect(data_frag(3)), Refusal::kAdmitted);
}

/// A DATA_FRAG with flag Q: one 21-byte fragment, the whole sample, whose
/// inline QoS (a sentinel alone) starts `to_inline_qos` octets after that
/// field (28 as writers send it), followed by `payload` bytes of fragment.
MessageBuilder data_frag_with_qos(std::uint8_t to_inline_qos, std::size_t payload) {
  MessageBuilder m(kAlice);
  std::vector<std::uint8_t> body{0, 0, to_inline_qos, 0, 0, 0, 0, 0, 0, 0, 0x15, 0, 0, 0, 0, 0, 1, 0, 0, 0,
                                 1, 0, 0, 0, 1, 0, 21, 0, 21, 0, 0, 0};
  body.resize(4 + to_inline_qos, 0);
  const std::vector<std::uint8_t> sentinel{1, 0, 0, 0};
  body.insert(body.end(), sentinel.begin(), sentinel.end());
  body.resize(body.size() + payload, 0);
  m.raw(0x16, 0x03, static_cast<std::uint16_t>(body.size()), body);
  return m;
}

TEST(RtpsGuard, AdmitsADataFragWithInlineQos) {
  EXPECT_EQ(inspect(data_frag_with_qos(28, 21)), Refusal::kAdmitted);
}

// tests/fuzz/findings/fastdds_receive_raw: each of these makes Fast DDS 2.9.1
// free a pointer inside its receive buffer ("free(): invalid pointer": one such
// datagram aborted every process of a paper run).
TEST(RtpsGuard, RefusesADataFragWhoseInlineQosOverlapsItsFragmentFields) {
  EXPECT_EQ(inspect(data_frag_with_qos(16, 21)), Refusal::kMalformed);
  EXPECT_EQ(inspect(data_frag_with_qos(24, 21)), Refusal::kMalformed);
}

TEST(RtpsGuard, RefusesADataFragWithNoFragmentAfterItsInlineQos) {
  EXPECT_EQ(inspect(data_frag_with_qos(28, 0)), Refusal::kMalformed);
}

TEST(RtpsGuard, RefusesTheFuzzersDataFragAsFound) {
  const std::vector<std::uint8_t> found{
      0x52, 0x54, 0x50, 0x53, 0x02, 0x8e, 0x8e, 0x8e, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x07, 0x31, 0x03, 0x04, 0xf0,
      0x16, 0x03, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x15, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00,
      0x4a, 0x00, 0x00, 0x1c, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x15, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00};
  EXPECT_NE(rtps::inspect(found.data(), found.size()), Refusal::kAdmitted);
}

TEST(RtpsGuard, RefusesDataWhoseInlineQosHasNoSentinel) {
  MessageBuilder m(kAlice);
  std::vector<std::uint8_t> body{0, 0, 16, 0, 0, 0, 0, 0, 0, 0, 0x15, 0, 0, 0, 0, 0, 1, 0, 0, 0,
                                 0x70, 0, 4, 0, 'a', 'b', 'c', 'd'};  // PID_KEY_HASH-like, then the end
  m.raw(0x15, 0x03, static_cast<std::uint16_t>(body.size()), body);
  EXPECT_EQ(inspect(m), Refusal::kMalformed);
}

TEST(RtpsGuard, RefusesDataWhoseInlineQosParameterRunsPastTheSubmessage) {
  MessageBuilder m(kAlice);
  std::vector<std::uint8_t> body{0, 0, 16, 0, 0, 0, 0, 0, 0, 0, 0x15, 0, 0, 0, 0, 0, 1, 0, 0, 0,
                                 0x70, 0, 64, 0, 'a', 'b', 'c', 'd', 1, 0, 0, 0};
  m.raw(0x15, 0x03, static_cast<std::uint16_t>(body.size()), body);
  EXPECT_EQ(inspect(m), Refusal::kMalformed);
}

TEST(RtpsGuard, ReadsABigEndianSubmessage) {
  MessageBuilder m(kAlice);
  // HEARTBEAT, flag E clear: firstSN 1, lastSN {0x7fffffff, 0} in network order.
  std::vector<std::uint8_t> body{0, 0, 3, 0xc7, 0, 0, 3, 0xc2, 0, 0, 0, 0, 0, 0, 0, 1,
                                 0x7f, 0xff, 0xff, 0xff, 0, 0, 0, 0, 0, 0, 0, 1};
  m.raw(0x07, 0x00, static_cast<std::uint16_t>(body.size()), body);
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuard, RefusesWhatIsNotRtps) {
  const std::vector<std::uint8_t> junk(64, 0xab);
  std::vector<std::uint8_t> version3(MessageBuilder(kAlice).bytes());
  version3[4] = 3;
  EXPECT_EQ(rtps::inspect(junk.data(), junk.size()), Refusal::kNotRtps);
  EXPECT_EQ(rtps::inspect(version3.data(), version3.size()), Refusal::kNotRtps);
  EXPECT_EQ(rtps::inspect(junk.data(), 10), Refusal::kNotRtps);
}

TEST(RtpsGuard, ALastSubmessageOfLengthZeroRunsToTheEnd) {
  MessageBuilder m(kAlice);
  MessageBuilder reference(kAlice);
  reference.gap(0x000003c7, 0x000003c2, 1, kHuge);
  std::vector<std::uint8_t> body(reference.bytes().begin() + 24, reference.bytes().end());
  m.raw(0x08, 0x01, 0, body);
  EXPECT_EQ(inspect(m), Refusal::kSequenceOutOfRange);
}

TEST(RtpsGuardCounters, CountEachRefusalByKind) {
  Counters c;
  c.count(Refusal::kAdmitted);
  c.count(Refusal::kGapTooWide);
  c.count(Refusal::kGapTooWide);
  c.count(Refusal::kMalformed);
  EXPECT_EQ(c.refused(), 3u);
  EXPECT_EQ(describe(c), "3 refused (malformed 1, gap_too_wide 2)");
}

}  // namespace
}  // namespace formation::rtps
