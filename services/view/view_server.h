#pragma once
// The live view's server: one TCP port serving the web page (HTTP), the page's
// own stream (WebSocket subprotocol formation.view.v1: the view model's frames
// as JSON, 25 a second) and the Foxglove WebSocket protocol (subprotocol
// foxglove.websocket.v1, Protobuf channels). websocketpp on Boost.Asio, one
// thread. It knows no DDS: ingest() takes samples in their record form from
// any thread, so a test drives it without a network (the view node feeds it
// from DDS).
//
// A client is never trusted: its messages are checked (view::foxglove::Session),
// a frame longer than 64 KiB closes its connection (1009), and one that does
// not read gets its messages dropped once 1 MiB waits for it (beyond a
// 256 KiB socket buffer) and is closed when it has not caught up within 3 s. None of it stops the others or the run.

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "record.pb.h"

namespace formation::view_service {

struct ServerConfig {
  std::string bind = "127.0.0.1";  ///< address to listen on (0.0.0.0: every interface: the run is shown to all)
  int port = 8765;                 ///< 0: any free port (port() tells which)
  double frame_rate = 25.0;        ///< [1/s] page frames and Foxglove scene updates
  std::string name = "formation";  ///< serverInfo name (the run's id)
  std::size_t send_limit = 1u << 20;  ///< [bytes] waiting for one client beyond which its messages are dropped
  double slow_close = 3.0;            ///< [s] a client above the limit this long is closed
  int socket_send_buffer = 256 << 10;  ///< [bytes] SO_SNDBUF of each connection: what the kernel holds for it
  std::optional<std::string> validate() const;
};

/// What the server has done, for the summary and the tests.
struct ServerStats {
  std::uint64_t page_clients = 0, foxglove_clients = 0;  ///< connected now
  std::uint64_t frames_sent = 0, messages_sent = 0, dropped = 0, closed_slow = 0, refused = 0, errors_sent = 0;
};

class ViewServer {
 public:
  /// Binds and listens (throws std::runtime_error naming the address when it cannot).
  explicit ViewServer(const ServerConfig& config);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  /// The port it listens on.
  int port() const;
  /// Serves until stop() (call from one thread).
  void run();
  /// Closes every connection and makes run() return (any thread).
  void stop();
  /// Takes one sample (any thread): into the model, and to the Foxglove
  /// clients subscribed to its channel. wall_ns: its arrival [wall ns].
  void ingest(const formation::proto::RecordEntry& entry, std::int64_t wall_ns);
  /// Whether a Foxglove client is subscribed to the channel of this topic
  /// (e.g. "/formation/command"): the node reads the streams only the Foxglove
  /// channels show (commands, observations, leader inputs) only then.
  bool wanted(const std::string& channel_topic) const;
  /// The highest follower id seen (for the node's readers).
  std::uint32_t max_follower() const;
  ServerStats stats() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace formation::view_service
