#pragma once
// The one wrapper of Fast DDS 2.9 in this project: a participant, typed
// writers and readers, the project's QoS per topic kind. Nothing else includes
// Fast DDS headers; the message types (formation.h, from idl/formation.idl) are
// plain classes.
//
// Errors: construction throws TransportError naming the entity; write() returns
// false when DDS refused the sample. Every DDS return code is checked.

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "formation.h"

namespace formation::transport {

class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Which QoS a topic gets (deploy/TOPICS.md documents the choice per topic).
enum class QosKind {
  /// Control loop data (poses, view-angles, commands, estimates): writers
  /// RELIABLE KEEP_LAST(depth) so a reliable recorder can take every sample;
  /// control-loop readers BEST_EFFORT KEEP_LAST(1): the newest sample only.
  kStream,
  /// State that must arrive (setpoints, health): RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(depth).
  kState,
  /// The recorder: RELIABLE KEEP_ALL reader (and TRANSIENT_LOCAL for state topics).
  kRecord,
};

struct ParticipantConfig {
  int domain = 0;
  std::string name = "formation";
  /// Fast DDS XML profiles file (e.g. deploy/qos/udpv4_only.xml); empty: the
  /// FASTRTPS_DEFAULT_PROFILES_FILE environment variable, or built-in defaults.
  std::string profiles_file;
  /// Profile name of the participant in that file; empty: the default profile.
  std::string participant_profile;
  /// Only UDPv4 (no shared memory): models separate hosts on one machine.
  bool udp_only = false;

  std::optional<std::string> validate() const;
};

class Participant {
 public:
  explicit Participant(const ParticipantConfig& config);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// Writer of message type T on one topic.
template <class T>
class Writer {
 public:
  Writer(Participant& participant, const std::string& topic, QosKind qos, int depth = 64);
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// Publishes one sample; false if DDS refused it.
  bool write(const T& sample);
  /// Number of matched readers.
  int matched() const;
  std::uint64_t written() const { return written_; }

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  std::uint64_t written_ = 0;
};

/// Reader of message type T on one topic; on_sample runs on the DDS listener
/// thread for every valid sample (keep it short and thread-safe).
template <class T>
class Reader {
 public:
  using Callback = std::function<void(const T&)>;
  Reader(Participant& participant, const std::string& topic, QosKind qos, Callback on_sample, int depth = 1);
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  int matched() const;
  std::uint64_t received() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// Topic names (deploy/TOPICS.md).
namespace topics {
inline constexpr const char* kPose = "formation/pose";
inline constexpr const char* kObservations = "formation/observations";
inline constexpr const char* kCommand = "formation/command";
inline constexpr const char* kLeaderInput = "formation/leader_input";
inline constexpr const char* kEstimate = "formation/estimate";
inline constexpr const char* kSetpoint = "formation/setpoint";
inline constexpr const char* kHealth = "formation/health";
}  // namespace topics

}  // namespace formation::transport
