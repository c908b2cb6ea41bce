#pragma once
// A guard in front of Fast DDS 2.9's RTPS receiver: it reads each datagram's
// RTPS header and submessages (OMG DDSI-RTPS 2.x, section 8.3 and 9.4) and
// refuses the whole datagram when one of them is malformed or carries sequence
// numbers no writer of a run can have.
//
// Why: Fast DDS 2.9.1 (Debian 12's) walks a GAP's range one sequence number
// at a time on its receive thread (StatefulReader::processGapMsg ->
// WriterProxy::irrelevant_change_set). A GAP spoofed from a known writer's GUID
// with a range up to 2^63 pins that thread for ever; one per process ruins a
// run (docs/security.md). The guard refuses
//  - any sequence number outside [0, Limits::max_sequence) (DATA, DATA_FRAG,
//    HEARTBEAT, HEARTBEAT_FRAG, GAP, ACKNACK, NACK_FRAG);
//  - a GAP whose range [gapStart, gapList.base) is wider than
//    Limits::max_gap_range. A writer of Fast DDS 2.9 sends GAPs only for holes
//    inside its history (changes below its oldest are announced by a
//    HEARTBEAT's firstSN instead), so an honest GAP is at most its history wide;
//  - submessages that break the RTPS structure: lengths past the datagram, a
//    sequence or fragment number set of more than 256 bits or shorter than its
//    bitmap, inline QoS past the submessage, fragment numbers out of range.
// It reads every visible submessage; with DDS Security's RTPS protection the
// protected body is opaque to it (SEC_BODY) and passes.
//
// Pure: no DDS, no clock, no allocation. Thread-safe (no state).

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>

namespace formation::rtps {

/// Why a datagram was refused (kAdmitted: it was not).
enum class Refusal : std::uint8_t {
  kAdmitted = 0,
  kNotRtps,            ///< shorter than the 20-byte header, no "RTPS", or protocol major version not 2
  kMalformed,          ///< a submessage breaks the structure (length, set size, inline QoS, fragments)
  kSequenceOutOfRange, ///< a sequence number < 0 or >= Limits::max_sequence
  kGapTooWide,         ///< a GAP's [gapStart, gapList.base) wider than Limits::max_gap_range
};
inline constexpr std::size_t kRefusalKinds = 5;

/// Name of a refusal for logs and summaries: "admitted", "not_rtps", "malformed",
/// "sequence_out_of_range", "gap_too_wide".
const char* to_string(Refusal r);

struct Limits {
  /// Sequence numbers at or above this are refused: 2^32 samples of one writer
  /// at 1 kHz take 50 days.
  std::uint64_t max_sequence = std::uint64_t{1} << 32;
  /// The widest GAP range admitted [sequence numbers]. It bounds the walk one
  /// spoofed GAP costs a receive thread (measured in docs/security.md) and is
  /// far above any history of this project's writers (lockstep's KEEP_ALL
  /// streams block at 4096 unacknowledged samples).
  std::uint64_t max_gap_range = std::uint64_t{1} << 16;
};

/// Reads one datagram; kAdmitted when it may be handed to Fast DDS.
Refusal inspect(const std::uint8_t* data, std::size_t size, const Limits& limits = {});

/// Counts of what a guard let through and refused, by kind; shared by the
/// receive threads of one participant (relaxed atomics).
class Counters {
 public:
  void count(Refusal r) { counts_[static_cast<std::size_t>(r)].fetch_add(1, std::memory_order_relaxed); }
  std::uint64_t of(Refusal r) const { return counts_[static_cast<std::size_t>(r)].load(std::memory_order_relaxed); }
  /// Every datagram refused, of any kind.
  std::uint64_t refused() const;

 private:
  std::array<std::atomic<std::uint64_t>, kRefusalKinds> counts_{};
};

/// "12 refused (gap_too_wide 10, malformed 2)", or "none refused".
std::string describe(const Counters& counters);

}  // namespace formation::rtps
