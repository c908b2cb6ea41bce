#pragma once
// The Foxglove WebSocket protocol, server side (subprotocol
// foxglove.websocket.v1, https://github.com/foxglove/ws-protocol, docs/spec.md):
// the JSON messages a server sends (serverInfo, status, advertise), the binary
// Message Data frame, the Protobuf schema of a channel, and one client's
// subscriptions with the checks its messages get. Pure: no sockets; the view's
// server (services/view) moves the bytes.
//
// The server advertises no capabilities, so a client may only subscribe and
// unsubscribe; anything else it sends is answered with an error status.

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace google::protobuf {
class Descriptor;
}

namespace formation::view::foxglove {

inline constexpr const char* kSubprotocol = "foxglove.websocket.v1";
/// The longest client message the server reads [bytes]; a longer one closes the connection.
inline constexpr std::size_t kMaxClientMessage = 64 * 1024;
/// The most subscriptions one client may hold.
inline constexpr std::size_t kMaxSubscriptions = 1024;

enum class Level { kInfo = 0, kWarning = 1, kError = 2 };

struct Channel {
  std::uint32_t id = 0;
  std::string topic;
  std::string schema_name;  ///< fully qualified Protobuf message name, e.g. foxglove.SceneUpdate
  std::string schema;       ///< base64 of its FileDescriptorSet (schema_of)
};

/// {"op":"serverInfo",...}: no capabilities, the protobuf encoding.
std::string server_info(const std::string& name, const std::string& session_id);
/// {"op":"advertise","channels":[...]}: encoding protobuf, schemaEncoding protobuf.
std::string advertise(const std::vector<Channel>& channels);
/// {"op":"status","level":L,"message":M}
std::string status(Level level, const std::string& message);
/// The binary Message Data frame: opcode 0x01, subscription id (uint32 LE),
/// log time [ns] (uint64 LE), then the payload.
std::string message_data(std::uint32_t subscription, std::uint64_t log_time_ns, std::string_view payload);
/// Base64 (RFC 4648, padded) of bytes.
std::string base64(std::string_view bytes);
/// The serialized FileDescriptorSet holding d's file and every file it
/// imports, each once, imports first (the protobuf schema encoding of
/// Foxglove's protocol and of MCAP).
std::string file_descriptor_set(const google::protobuf::Descriptor* d);
/// The schema of a channel of message d: base64 of file_descriptor_set(d).
std::string schema_of(const google::protobuf::Descriptor* d);

/// One client's view of the protocol: which of the advertised channels it
/// subscribed to, under which subscription ids.
class Session {
 public:
  explicit Session(std::set<std::uint32_t> channels) : channels_(std::move(channels)) {}

  /// Handles one text message from the client and returns the status messages
  /// to send back (none when it was all valid). A malformed message (not
  /// JSON, no op, wrong field types), an op the server does not offer, a
  /// subscription to a channel that was never advertised, a subscription id
  /// already in use or an unknown one to unsubscribe: an error status naming
  /// it; the valid parts of a message still take effect.
  std::vector<std::string> handle(std::string_view text);

  /// The client's subscription ids on a channel (empty: none).
  std::vector<std::uint32_t> subscriptions_of(std::uint32_t channel) const;
  std::size_t subscription_count() const { return subscriptions_.size(); }
  bool subscribed(std::uint32_t channel) const;

 private:
  std::set<std::uint32_t> channels_;
  std::map<std::uint32_t, std::uint32_t> subscriptions_;  ///< subscription id -> channel id
};

}  // namespace formation::view::foxglove
