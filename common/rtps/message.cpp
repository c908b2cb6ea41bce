#include "formation/rtps/message.h"

#include <algorithm>
#include <iterator>

namespace formation::rtps {
namespace {

constexpr std::uint8_t kLittleEndian = 0x01;

void put_u16(std::vector<std::uint8_t>& b, std::uint16_t v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_u32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
/// Entity ids are octet arrays on the wire: big-endian whatever flag E says.
void put_entity(std::vector<std::uint8_t>& b, EntityId id) {
  for (int i = 3; i >= 0; --i) b.push_back(static_cast<std::uint8_t>(id >> (8 * i)));
}
void put_sequence(std::vector<std::uint8_t>& b, std::int64_t sn) {
  put_u32(b, static_cast<std::uint32_t>(static_cast<std::uint64_t>(sn) >> 32));
  put_u32(b, static_cast<std::uint32_t>(sn));
}
/// The body of a submessage addressed from `writer` to `reader` (or back):
/// every one this builder writes but INFO_* and DATA starts with the two ids.
std::vector<std::uint8_t> between(EntityId reader, EntityId writer) {
  std::vector<std::uint8_t> b;
  put_entity(b, reader);
  put_entity(b, writer);
  return b;
}
void put_set(std::vector<std::uint8_t>& b, std::int64_t base, std::uint32_t bits) {
  put_sequence(b, base);
  put_u32(b, bits);
  for (std::uint32_t w = 0; w < (bits + 31) / 32; ++w) put_u32(b, 0xffffffffu);
}

}  // namespace

MessageBuilder::MessageBuilder(const GuidPrefix& source) {
  // "RTPS", protocol 2.3, vendor 01.0f, then the source's GUID prefix (9.4.4).
  const std::uint8_t head[8] = {'R', 'T', 'P', 'S', 2, 3, 0x01, 0x0f};
  bytes_.resize(sizeof head + source.size());
  std::copy(std::begin(head), std::end(head), bytes_.begin());
  std::copy(source.begin(), source.end(), bytes_.begin() + sizeof head);
}

void MessageBuilder::submessage(std::uint8_t id, std::uint8_t flags, const std::vector<std::uint8_t>& body) {
  raw(id, flags | kLittleEndian, static_cast<std::uint16_t>(body.size()), body);
}

MessageBuilder& MessageBuilder::raw(std::uint8_t id, std::uint8_t flags, std::uint16_t length,
                                    const std::vector<std::uint8_t>& body) {
  bytes_.push_back(id);
  bytes_.push_back(flags);
  if (flags & kLittleEndian) {
    put_u16(bytes_, length);
  } else {
    bytes_.push_back(static_cast<std::uint8_t>(length >> 8));
    bytes_.push_back(static_cast<std::uint8_t>(length));
  }
  bytes_.insert(bytes_.end(), body.begin(), body.end());
  return *this;
}

MessageBuilder& MessageBuilder::info_dst(const GuidPrefix& destination) {
  submessage(0x0e, 0, std::vector<std::uint8_t>(destination.begin(), destination.end()));
  return *this;
}

MessageBuilder& MessageBuilder::info_ts(std::uint32_t seconds, std::uint32_t fraction) {
  std::vector<std::uint8_t> b;
  put_u32(b, seconds);
  put_u32(b, fraction);
  submessage(0x09, 0, b);
  return *this;
}

MessageBuilder& MessageBuilder::gap(EntityId reader, EntityId writer, std::int64_t start, std::int64_t base,
                                    std::uint32_t bits) {
  std::vector<std::uint8_t> b = between(reader, writer);
  put_sequence(b, start);
  put_set(b, base, bits);
  submessage(0x08, 0, b);
  return *this;
}

MessageBuilder& MessageBuilder::heartbeat(EntityId reader, EntityId writer, std::int64_t first, std::int64_t last,
                                          std::uint32_t count) {
  std::vector<std::uint8_t> b = between(reader, writer);
  put_sequence(b, first);
  put_sequence(b, last);
  put_u32(b, count);
  submessage(0x07, 0, b);
  return *this;
}

MessageBuilder& MessageBuilder::acknack(EntityId reader, EntityId writer, std::int64_t base, std::uint32_t bits,
                                        std::uint32_t count) {
  std::vector<std::uint8_t> b = between(reader, writer);
  put_set(b, base, bits);
  put_u32(b, count);
  submessage(0x06, 0, b);
  return *this;
}

MessageBuilder& MessageBuilder::data(EntityId reader, EntityId writer, std::int64_t sequence,
                                     const std::vector<std::uint8_t>& payload) {
  std::vector<std::uint8_t> b;
  put_u16(b, 0);   // extraFlags
  put_u16(b, 16);  // octetsToInlineQos: the payload follows the writerSN
  put_entity(b, reader);
  put_entity(b, writer);
  put_sequence(b, sequence);
  b.insert(b.end(), payload.begin(), payload.end());
  submessage(0x15, 0x04, b);  // flag D: serialized data
  return *this;
}

}  // namespace formation::rtps
