#include "formation/rtps/guard.h"

#include <cstring>

namespace formation::rtps {
namespace {

// Submessage ids (DDSI-RTPS 2.5, 9.4.5.1.1).
constexpr std::uint8_t kPad = 0x01;
constexpr std::uint8_t kAckNack = 0x06;
constexpr std::uint8_t kHeartbeat = 0x07;
constexpr std::uint8_t kGap = 0x08;
constexpr std::uint8_t kInfoTs = 0x09;
constexpr std::uint8_t kInfoSrc = 0x0c;
constexpr std::uint8_t kInfoDst = 0x0e;
constexpr std::uint8_t kNackFrag = 0x12;
constexpr std::uint8_t kHeartbeatFrag = 0x13;
constexpr std::uint8_t kData = 0x15;
constexpr std::uint8_t kDataFrag = 0x16;

constexpr std::size_t kHeaderSize = 20;
constexpr std::size_t kSubmessageHeaderSize = 4;
constexpr std::uint32_t kMaxSetBits = 256;  // SequenceNumberSet, FragmentNumberSet (9.4.2.6, 9.4.2.8)

/// One submessage's body, read in its own byte order (flag E).
class Body {
 public:
  Body(const std::uint8_t* p, std::size_t n, bool little) : p_(p), n_(n), little_(little) {}
  std::size_t size() const { return n_; }
  bool has(std::size_t offset, std::size_t bytes) const { return offset <= n_ && bytes <= n_ - offset; }
  std::uint16_t u16(std::size_t o) const {
    return little_ ? static_cast<std::uint16_t>(p_[o] | p_[o + 1] << 8)
                   : static_cast<std::uint16_t>(p_[o] << 8 | p_[o + 1]);
  }
  std::uint32_t u32(std::size_t o) const {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= std::uint32_t{p_[o + i]} << (little_ ? 8 * i : 8 * (3 - i));
    return v;
  }
  /// A SequenceNumber_t (int32 high, uint32 low); negative values come out as < 0.
  std::int64_t sequence(std::size_t o) const {
    const auto high = static_cast<std::int32_t>(u32(o));
    return static_cast<std::int64_t>(high) * (std::int64_t{1} << 32) + u32(o + 4);
  }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
  bool little_;
};

bool sequence_in_range(std::int64_t sn, const Limits& limits) {
  return sn >= 0 && static_cast<std::uint64_t>(sn) < limits.max_sequence;
}

/// A SequenceNumberSet at offset o: base, numBits <= 256, its bitmap present;
/// its last member below the ceiling. `end` is set past the set.
Refusal sequence_set(const Body& b, std::size_t o, const Limits& limits, std::size_t& end) {
  if (!b.has(o, 12)) return Refusal::kMalformed;
  const std::int64_t base = b.sequence(o);
  const std::uint32_t bits = b.u32(o + 8);
  if (bits > kMaxSetBits) return Refusal::kMalformed;
  const std::size_t words = (bits + 31) / 32;
  if (!b.has(o + 12, 4 * words)) return Refusal::kMalformed;
  end = o + 12 + 4 * words;
  if (!sequence_in_range(base, limits) || !sequence_in_range(base + bits, limits)) return Refusal::kSequenceOutOfRange;
  return Refusal::kAdmitted;
}

constexpr std::uint16_t kPidSentinel = 0x0001;

/// DATA and DATA_FRAG: extraFlags, octetsToInlineQos, readerId, writerId,
/// writerSN, then DATA_FRAG's fragment fields: `fixed` bytes (9.4.5.3,
/// 9.4.5.4). The inline QoS (flag Q) or else the payload starts after them,
/// and an inline QoS is a parameter list inside the body ending with its
/// sentinel (9.4.2.11). `payload` is set to where the payload starts.
Refusal data_common(const Body& b, std::uint8_t flags, std::size_t fixed, const Limits& limits,
                    std::size_t& payload) {
  if (!b.has(0, fixed)) return Refusal::kMalformed;
  const std::size_t to_inline_qos = b.u16(2);
  // Counted from the end of the field: less than the fixed fields puts the
  // inline QoS over them, where Fast DDS 2.9 takes a DATA_FRAG apart wrongly
  // (docs/security.md, tests/fuzz/findings).
  if (to_inline_qos < fixed - 4 || !b.has(4, to_inline_qos)) return Refusal::kMalformed;
  if (!sequence_in_range(b.sequence(12), limits)) return Refusal::kSequenceOutOfRange;
  payload = 4 + to_inline_qos;
  if (flags & 0x02) {
    for (;;) {
      if (!b.has(payload, 4)) return Refusal::kMalformed;  // no sentinel before the end
      const std::uint16_t pid = b.u16(payload), length = b.u16(payload + 2);
      payload += 4;
      if (pid == kPidSentinel) break;  // its length is ignored (9.4.2.11)
      if (!b.has(payload, length)) return Refusal::kMalformed;
      payload += length;
    }
  }
  return Refusal::kAdmitted;
}

Refusal submessage(std::uint8_t id, std::uint8_t flags, const Body& b, const Limits& limits) {
  std::size_t end = 0;
  switch (id) {
    case kAckNack: {  // readerId, writerId, readerSNState, count
      if (auto r = sequence_set(b, 8, limits, end); r != Refusal::kAdmitted) return r;
      return b.has(end, 4) ? Refusal::kAdmitted : Refusal::kMalformed;
    }
    case kHeartbeat: {  // readerId, writerId, firstSN, lastSN, count
      if (!b.has(0, 28)) return Refusal::kMalformed;
      const std::int64_t first = b.sequence(8), last = b.sequence(16);
      if (!sequence_in_range(first, limits) || !sequence_in_range(last, limits)) return Refusal::kSequenceOutOfRange;
      return Refusal::kAdmitted;
    }
    case kGap: {  // readerId, writerId, gapStart, gapList
      if (!b.has(0, 16)) return Refusal::kMalformed;
      const std::int64_t start = b.sequence(8);
      if (auto r = sequence_set(b, 16, limits, end); r != Refusal::kAdmitted) return r;
      if (!sequence_in_range(start, limits)) return Refusal::kSequenceOutOfRange;
      const std::int64_t base = b.sequence(16);
      if (base > start && static_cast<std::uint64_t>(base - start) > limits.max_gap_range) return Refusal::kGapTooWide;
      return Refusal::kAdmitted;
    }
    case kInfoTs:  // flag I: no timestamp
      return (flags & 0x02) || b.has(0, 8) ? Refusal::kAdmitted : Refusal::kMalformed;
    case kInfoSrc:
      return b.has(0, 20) ? Refusal::kAdmitted : Refusal::kMalformed;
    case kInfoDst:
      return b.has(0, 12) ? Refusal::kAdmitted : Refusal::kMalformed;
    case kNackFrag: {  // readerId, writerId, writerSN, fragmentNumberState, count
      if (!b.has(0, 28)) return Refusal::kMalformed;
      if (!sequence_in_range(b.sequence(8), limits)) return Refusal::kSequenceOutOfRange;
      const std::uint32_t base = b.u32(16), bits = b.u32(20);
      if (base == 0 || bits > kMaxSetBits || !b.has(24, 4 * ((bits + 31) / 32) + 4)) return Refusal::kMalformed;
      return Refusal::kAdmitted;
    }
    case kHeartbeatFrag:  // readerId, writerId, writerSN, lastFragmentNum, count
      if (!b.has(0, 24)) return Refusal::kMalformed;
      return sequence_in_range(b.sequence(8), limits) ? Refusal::kAdmitted : Refusal::kSequenceOutOfRange;
    case kData: {
      std::size_t payload = 0;
      return data_common(b, flags, 20, limits, payload);
    }
    case kDataFrag: {  // ... fragmentStartingNum, fragmentsInSubmessage, fragmentSize, sampleSize
      std::size_t payload = 0;
      if (auto r = data_common(b, flags, 32, limits, payload); r != Refusal::kAdmitted) return r;
      const std::uint64_t first = b.u32(20), count = b.u16(24), size = b.u16(26), sample = b.u32(28);
      // 8.3.7.3.3: fragment numbers from 1, each fragment starting inside the
      // sample; and a fragment carries data (Fast DDS 2.9 frees inside its
      // receive buffer on an empty one after an inline QoS).
      if (first == 0 || count == 0 || size == 0 || (first + count - 2) * size >= sample) return Refusal::kMalformed;
      if (payload >= b.size()) return Refusal::kMalformed;
      return Refusal::kAdmitted;
    }
    default:  // PAD, INFO_REPLY*, security and vendor submessages: structure only
      return Refusal::kAdmitted;
  }
}

}  // namespace

const char* to_string(Refusal r) {
  switch (r) {
    case Refusal::kAdmitted: return "admitted";
    case Refusal::kNotRtps: return "not_rtps";
    case Refusal::kMalformed: return "malformed";
    case Refusal::kSequenceOutOfRange: return "sequence_out_of_range";
    case Refusal::kGapTooWide: return "gap_too_wide";
  }
  return "unknown";
}

Refusal inspect(const std::uint8_t* data, std::size_t size, const Limits& limits) {
  if (size < kHeaderSize || std::memcmp(data, "RTPS", 4) != 0 || data[4] != 2) return Refusal::kNotRtps;
  std::size_t at = kHeaderSize;
  while (at < size) {
    if (size - at < kSubmessageHeaderSize) return Refusal::kMalformed;
    const std::uint8_t id = data[at], flags = data[at + 1];
    const bool little = flags & 0x01;
    const std::size_t length = little ? (data[at + 2] | data[at + 3] << 8) : (data[at + 2] << 8 | data[at + 3]);
    const std::size_t body_at = at + kSubmessageHeaderSize;
    std::size_t body_size = length;
    // 9.4.5.1.3: octetsToNextHeader 0 means "to the end of the message",
    // except for PAD and INFO_TS, whose body may be empty.
    if (length == 0 && id != kPad && id != kInfoTs) body_size = size - body_at;
    if (body_size > size - body_at) return Refusal::kMalformed;
    if (auto r = submessage(id, flags, Body(data + body_at, body_size, little), limits); r != Refusal::kAdmitted)
      return r;
    at = body_at + body_size;
  }
  return Refusal::kAdmitted;
}

std::uint64_t Counters::refused() const {
  std::uint64_t n = 0;
  for (std::size_t k = 1; k < kRefusalKinds; ++k) n += counts_[k].load(std::memory_order_relaxed);
  return n;
}

std::string describe(const Counters& counters) {
  const std::uint64_t total = counters.refused();
  if (total == 0) return "none refused";
  std::string s = std::to_string(total) + " refused (";
  bool first = true;
  for (std::size_t k = 1; k < kRefusalKinds; ++k) {
    const auto r = static_cast<Refusal>(k);
    if (counters.of(r) == 0) continue;
    s += (first ? "" : ", ") + std::string(to_string(r)) + " " + std::to_string(counters.of(r));
    first = false;
  }
  return s + ")";
}

}  // namespace formation::rtps
