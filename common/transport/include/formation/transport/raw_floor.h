// The DDS floor without this library's wrapper: a ping-pong on bare Fast DDS
// entities (DomainParticipant, DataWriter, DataReader with a listener), the
// project's message types and the control loop's stream QoS (reliable
// keep-last writer, best-effort keep-last reader, synchronous publishing).
// It is what the formation_pingpong benchmark compares the project's
// transport and its hops against (tests/bench/pingpong.sh).
#pragma once

#include <functional>
#include <vector>

namespace formation::transport {

/// One end of the raw ping-pong. Topics "bench/raw/{ping,pong}/{command,observations}".
struct RawPingPongConfig {
  int domain = 80;
  bool udp_only = false;  ///< UDPv4 only (else Fast DDS's builtin transports: shared memory on one host)
  int samples = 2000;     ///< echoes measured per message type (after 20 warm-up ones)
  double rate = 100.0;    ///< pings per second [Hz]
  int angles = 4;         ///< view-angles in each camera frame (2 per follower)
};

/// One-way latencies [ms] (round trip / 2), in order, per message type.
struct RawPingPongResult {
  std::vector<double> command_ms;
  std::vector<double> frame_ms;
};

/// The echo end: writes every ping back until stop() holds (polled every 20 ms).
/// Throws TransportError when an entity cannot be created.
void raw_echo(const RawPingPongConfig& config, const std::function<bool()>& stop);

/// The measuring end: pings VelocityCommand, then Observations samples, each
/// waited for (at most 100 ms) before the next; a lost echo is not counted.
/// Throws TransportError when an entity cannot be created or no echo matches in 10 s.
RawPingPongResult raw_ping(const RawPingPongConfig& config);

}  // namespace formation::transport
