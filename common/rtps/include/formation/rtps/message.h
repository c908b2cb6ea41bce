#pragma once
// Writing RTPS messages by hand (OMG DDSI-RTPS 2.x, 9.4), little-endian: the
// datagrams the guard's tests and the hostile-network sender
// (tests/hostile) make, spoofed from any participant. Not a DDS
// implementation: it writes what it is told, valid or not.

#include <array>
#include <cstdint>
#include <vector>

namespace formation::rtps {

using GuidPrefix = std::array<std::uint8_t, 12>;
/// An entity id as it travels: key (3 bytes) then kind, e.g. 0x000003c2.
using EntityId = std::uint32_t;

/// Builtin endpoints (9.3.1.2, 9.6.2.2) and DDS Security's secure ones.
namespace entity {
inline constexpr EntityId kUnknown = 0x00000000;
inline constexpr EntityId kSpdpWriter = 0x000100c2, kSpdpReader = 0x000100c7;
inline constexpr EntityId kSedpPublicationsWriter = 0x000003c2, kSedpPublicationsReader = 0x000003c7;
inline constexpr EntityId kSedpSubscriptionsWriter = 0x000004c2, kSedpSubscriptionsReader = 0x000004c7;
inline constexpr EntityId kParticipantMessageWriter = 0x000200c2, kParticipantMessageReader = 0x000200c7;
inline constexpr EntityId kSecurePublicationsWriter = 0xff0003c2, kSecurePublicationsReader = 0xff0003c7;
inline constexpr EntityId kSecureSubscriptionsWriter = 0xff0004c2, kSecureSubscriptionsReader = 0xff0004c7;
inline constexpr EntityId kSecureParticipantMessageWriter = 0xff0200c2,
                          kSecureParticipantMessageReader = 0xff0200c7;
}  // namespace entity

class MessageBuilder {
 public:
  /// A message from this participant (the header's guidPrefix; vendor 01.0f, Fast DDS's).
  explicit MessageBuilder(const GuidPrefix& source);

  MessageBuilder& info_dst(const GuidPrefix& destination);
  MessageBuilder& info_ts(std::uint32_t seconds, std::uint32_t fraction);
  /// GAP: every sequence number in [start, base) and `bits` more from base are irrelevant.
  MessageBuilder& gap(EntityId reader, EntityId writer, std::int64_t start, std::int64_t base, std::uint32_t bits = 0);
  MessageBuilder& heartbeat(EntityId reader, EntityId writer, std::int64_t first, std::int64_t last,
                            std::uint32_t count);
  /// ACKNACK asking for `bits` changes from base.
  MessageBuilder& acknack(EntityId reader, EntityId writer, std::int64_t base, std::uint32_t bits,
                          std::uint32_t count);
  /// DATA with a serialized payload (no inline QoS).
  MessageBuilder& data(EntityId reader, EntityId writer, std::int64_t sequence, const std::vector<std::uint8_t>& payload);
  /// Any submessage: its header's octetsToNextHeader is `length`, whatever the body's size.
  MessageBuilder& raw(std::uint8_t id, std::uint8_t flags, std::uint16_t length, const std::vector<std::uint8_t>& body);

  const std::vector<std::uint8_t>& bytes() const { return bytes_; }

 private:
  void submessage(std::uint8_t id, std::uint8_t flags, const std::vector<std::uint8_t>& body);
  std::vector<std::uint8_t> bytes_;
};

}  // namespace formation::rtps
