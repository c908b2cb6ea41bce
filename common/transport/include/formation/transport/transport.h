#pragma once
// The one wrapper of Fast DDS 2.9 in this project: a participant, typed
// writers and readers, the project's QoS per topic kind. Nothing else includes
// Fast DDS headers; the message types (formation.h, from idl/formation.idl) are
// plain classes.
//
// Errors: construction throws TransportError naming the entity; write() returns
// false when DDS refused the sample. Every DDS return code is checked.

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "formation.h"
#include "formation/netem/netem.h"
#include "formation/rtps/guard.h"
#include "formation/runtime/runtime.h"

namespace formation::transport {

class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Which QoS a topic gets (deploy/TOPICS.md documents the choice per topic).
/// The built-in QoS below is replaced wholesale by an XML profile of the name
/// qos_profile_name() gives (e.g. `formation_stream_writer`), when the loaded
/// profiles file (ParticipantConfig::profiles_file) has one.
enum class QosKind {
  /// Control loop data (poses, view-angles, commands, estimates): writers
  /// RELIABLE KEEP_LAST(depth) so a reliable recorder can take every sample;
  /// control-loop readers BEST_EFFORT KEEP_LAST(1): the newest sample only.
  kStream,
  /// State that must arrive (setpoints): RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(depth).
  kState,
  /// The recorder: RELIABLE KEEP_ALL reader (and TRANSIENT_LOCAL for state topics).
  kRecord,
  /// A recorder that never holds a writer back: BEST_EFFORT KEEP_LAST(depth)
  /// reader. A reliable reader that falls behind makes every stream writer
  /// keep (and re-send) its samples until it acknowledges them, and blocks
  /// their writes when their histories fill; this one only loses samples
  /// (each stream's seq shows which).
  kTap,
};

/// XML profile name that overrides a QoS kind: formation_{stream,state,record,tap}_{writer,reader}.
std::string qos_profile_name(QosKind kind, bool writer);

/// The QoS an entity ended up with (after any XML override).
struct QosInfo {
  bool reliable = false;
  bool transient_local = false;
  bool keep_all = false;
  int depth = 0;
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
  /// IPv4 addresses of this host's interfaces the participant binds and
  /// announces on (Fast DDS's UDPv4 interface allowlist,
  /// runtime::interface_addresses); empty: every interface.
  std::vector<std::string> interfaces;
  /// UDP socket send and receive buffers [bytes]; 0: the OS default (212992 on
  /// Debian). Larger ones keep discovery bursts and 100 Hz streams of many
  /// participants from overflowing the receive queues (the kernel's UDP
  /// RcvbufErrors), which lost discovery and security handshake messages here.
  std::uint32_t socket_buffer = 4u << 20;
  /// Period [s, wall time] of the participant's periodic discovery
  /// announcements (SPDP) after its start-up burst (20 at 50 ms). Every
  /// announcement reaches every other participant on the host, so N
  /// participants exchange N (N - 1) / period of them a second; a participant
  /// is dropped after 10 periods (at least 5 s) without one.
  double announce_period = 0.5;
  /// How long [s, wall] peers keep this participant without an announcement
  /// before dropping it (its readers' unacknowledged samples with it); 0:
  /// 10 announcement periods, at least 5 s.
  double lease_seconds = 0.0;
  /// The most remote participants this one keeps (Fast DDS's allocation
  /// limits, qos.allocation().participants.maximum); announcements of more are
  /// dropped. It bounds what a flood of fake SPDP announcements costs (memory,
  /// and the announcements this participant sends to each; docs/security.md).
  /// Every participant on the domain counts, the run's and others'. 0: no limit.
  std::uint32_t max_peers = 256;
  /// Discovery Server client (IP:PORT[;IP:PORT...], server i with Fast DDS's
  /// default GUID prefix for id i, as `fast-discovery-server -i i` makes); empty: multicast discovery.
  std::string discovery_server;
  /// DDS Security: the directory deploy/security/make_security.sh wrote, the
  /// host whose bundle to read (DIR/host<security_host>: robot j's host holds
  /// only its own processes' private keys) and the identity to take from it
  /// (DIR/host<j>/<security_identity>: one per process, least privilege);
  /// empty security_dir: unsecured.
  std::string security_dir;
  std::uint32_t security_host = 0;
  std::string security_identity;
  /// Link faults applied to what this participant's readers receive (the
  /// sample is held back or dropped; its stamps are untouched). A reader's link
  /// is its topic: formation/robot<j>/<pose|observations|command> is link
  /// pose|obs|cmd of robot j; the others are named after the topic.
  std::vector<netem::LinkFault> faults;
  double time_scale = 1.0;     ///< simulated seconds per wall second (fault delays are simulated)
  /// Lockstep (runtime::ServiceOptions::lockstep): stream readers RELIABLE
  /// KEEP_ALL, stream writers RELIABLE KEEP_ALL (a write waits while a reader
  /// is 4096 samples behind), and the readers apply no faults (the node does,
  /// in whole steps).
  bool lockstep = false;
  std::uint64_t fault_seed = 1;
  /// The run (runtime::ServiceOptions::run_id): every publisher and subscriber
  /// of the participant is in the run's partition (runtime::run_partition), so
  /// runs on one domain never match, and readers refuse (and count, foreign())
  /// a sample whose Stamp carries another run. 0: the default partition, no check.
  std::uint32_t run = 0;

  std::optional<std::string> validate() const;
};

/// The participant configuration of a service: its options (domain, profiles,
/// transport, link faults, time scale, security), its name and the robot it
/// runs on (0: the leader, host of the estimator and the recorder), whose
/// identity it takes in a secured run.
ParticipantConfig participant_config(const runtime::ServiceOptions& options, const std::string& name,
                                     std::uint32_t robot = 0);

/// The identity of a user tool (Role::kTool) in a secured run: it may write
/// setpoints and its health, and read everything.
inline constexpr const char* kToolIdentity = "tool";

/// The participant of a user tool that joins a run from outside (formation
/// topic, formation play): domain, name, run (0: no partition), UDPv4 only,
/// and the tool identity of host 0's bundle in security_dir (empty: unsecured).
/// Throws std::invalid_argument with validate()'s message.
ParticipantConfig tool_participant_config(int domain, const std::string& name, std::uint32_t run, bool udp_only,
                                          const std::string& security_dir);

/// The security identity of a process of this name: "estimator", "recorder",
/// "vision<j>", "executor<j>", "launcher<j>" (formation run --host j) are
/// their own; any other process is a tool.
std::string identity_of(const std::string& process);

/// The host whose bundle holds an identity: j for vision<j>, executor<j> and launcher<j>, else 0 (the leader's).
std::uint32_t host_of_identity(const std::string& identity);

/// The identities whose material host j's bundle holds: host 0 (the leader's)
/// the estimator, the recorder, the tool, vision0, executor0 and launcher0;
/// host j > 0 vision<j>, executor<j> and launcher<j>.
std::vector<std::string> identities_of_host(std::uint32_t host);

/// Checks DDS Security material for every process of a run of robots 0..robots
/// (host >= 0: only that host's bundle): an error naming the missing file, or nullopt.
std::optional<std::string> check_security_dir(const std::string& dir, std::uint32_t robots, int host = -1);

/// Checks a Fast DDS XML profiles file before anything uses it: an error
/// naming the file if it is missing or Fast DDS cannot load it (Fast DDS's XML
/// parser prints the offending element on stderr), nullopt if it loads.
std::optional<std::string> check_profiles_file(const std::string& path);

/// Checks a Discovery Server list (ParticipantConfig::discovery_server): an error naming it, or nullopt.
std::optional<std::string> check_discovery_server(const std::string& servers);

/// The (link, robot) a topic is for fault injection: formation/robot3/command -> (cmd, 3).
std::pair<std::string, std::uint32_t> link_of(const std::string& topic);

class Participant {
 public:
  explicit Participant(const ParticipantConfig& config);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  struct Impl;
  Impl& impl() { return *impl_; }
  const ParticipantConfig& config() const { return config_; }
  /// What the RTPS guard in front of this participant's UDPv4 receiver
  /// refused (formation/rtps/guard.h); every heartbeat reports the total.
  std::shared_ptr<const rtps::Counters> wire_guard() const;

 private:
  std::unique_ptr<Impl> impl_;
  ParticipantConfig config_;
};

/// Participants (their 12-byte GUID prefixes) that readers matched with a
/// writer belong to.
using GuidPrefix = std::array<std::uint8_t, 12>;
using PeerSet = std::set<GuidPrefix>;
/// A DDS writer's GUID (16 bytes: its participant's prefix, then its entity id).
using Guid = std::array<std::uint8_t, 16>;
/// The participant a writer belongs to.
GuidPrefix prefix_of(const Guid& writer);
/// "01.0f.a3.5c.…|0.0.3.3": a GUID as Fast DDS prints one, for log lines.
std::string to_string(const Guid& writer);

/// An endpoint that discovery announced on a domain (formation topic list).
struct DiscoveredEndpoint {
  bool writer = false;
  std::string topic;
  std::string type;
  Guid guid{};
  std::vector<std::string> partitions;  ///< empty: the default partition
  bool reliable = false;
  bool alive = true;  ///< false: announced, then removed (its participant left)
};

/// Joins config's domain with a participant of its own, holding no endpoint,
/// for `seconds` [wall] and returns every endpoint discovery announced there
/// (every partition: config.run only names this participant). Throws
/// TransportError as Participant does.
std::vector<DiscoveredEndpoint> discover_endpoints(const ParticipantConfig& config, double seconds);

/// Keep-last depth of the control streams' writers [samples per instance]:
/// what a reliable reader (the recorder) may fall behind by and still get
/// every sample, resent from the writer's history: 20 s at 100 Hz. History
/// grows only while a reader has not acknowledged (Fast DDS allocates
/// samples as needed), so it costs nothing while the recorder keeps up.
inline constexpr int kStreamHistory = 2048;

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
  /// The participants of the matched readers (kept by the writer's listener).
  PeerSet matched_peers() const;
  QosInfo qos() const;
  std::uint64_t written() const { return written_; }
  /// Samples DDS refused (the first refusal is reported on stderr).
  std::uint64_t failed() const { return failed_; }

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  std::uint64_t written_ = 0;
  std::uint64_t failed_ = 0;
};

/// Reader of message type T on one topic; on_sample runs on the DDS listener
/// thread for every valid sample (keep it short and thread-safe).
template <class T>
class Reader {
 public:
  using Callback = std::function<void(const T&)>;
  /// Also given the sample's writer (its GUID), for a receiver that must know
  /// who sent it (the executor's command gate).
  using OriginCallback = std::function<void(const T&, const Guid& writer)>;
  Reader(Participant& participant, const std::string& topic, QosKind qos, Callback on_sample, int depth = 1);
  Reader(Participant& participant, const std::string& topic, QosKind qos, OriginCallback on_sample, int depth = 1);
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  int matched() const;
  /// Samples taken from DDS (before any injected fault).
  std::uint64_t received() const;
  /// Samples an injected fault dropped.
  std::uint64_t injected_drops() const;
  /// Samples refused because their Stamp carries another run's id (ParticipantConfig::run).
  std::uint64_t foreign() const;
  /// The participants of the writers matched with this reader now.
  PeerSet matched_writer_peers() const;
  QosInfo qos() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// Fills a message's Stamp: this writer's source id, the next sequence number
/// (from 1), the wall clock now (CLOCK_REALTIME ns) and the data's simulated time.
/// The run's id goes in every stamp (ParticipantConfig::run).
class Stamper {
 public:
  Stamper(std::uint32_t source, std::uint32_t run) : source_(source), run_(run) {}
  void operator()(msg::Stamp& header, double sim_time);
  std::uint64_t last_seq() const { return seq_; }

 private:
  std::uint32_t source_;
  std::uint32_t run_;
  std::uint64_t seq_ = 0;
};

/// Role of a process on the health topic.
enum class Role : std::uint32_t { kExecutor = 1, kVision = 2, kEstimator = 3, kRecorder = 4, kTool = 5 };

/// Health node id: role * 1000 + robot (robot 0 for the estimator and recorder).
std::uint32_t node_id(Role role, std::uint32_t robot);

struct HealthCounters {
  std::uint64_t published = 0;
  std::uint64_t received = 0;
  std::uint64_t rejected = 0;          ///< samples refused (bad values, stale or implausible stamps)
  std::uint64_t missed_deadlines = 0;  ///< cycles that did not have their inputs, or finished late
  std::uint64_t safety_events = 0;     ///< watchdog stops, saturations, followers lost, filter resets
  std::uint64_t foreign = 0;           ///< samples refused as not this run's (another run id, a stranger's command)
  std::uint64_t security_events = 0;   ///< a second command source, a conflict stop, a forged claim
};

/// A process's heartbeat on its own health topic (topics::health: one per
/// process, so that DDS Security permissions let a process report only its
/// own counters; RELIABLE TRANSIENT_LOCAL keep-last 1), read by the recorder
/// and user nodes (and the estimator's by the executors: who commands them).
///
/// Its first publish() also says hello on formation/hello (the same message,
/// RELIABLE TRANSIENT_LOCAL keep-last 1), which the listening heartbeats read
/// (one per participant is enough: formation_group), for two reasons: a node
/// knows which peers are alive (peers_heard), and the hello, published before
/// the run, reaches every participant this node will write to. With Fast DDS's
/// shared-memory transport the first message to a participant opens that
/// participant's port, and the port's health check blocks the writing thread
/// about 1/3 s (measured here: a robot's first pose took 0.34 s, so the
/// cameras and the estimator lost the first 34 steps; eProsima/Fast-DDS#6535).
/// A node therefore waits, during discovery, until reaches() holds for the
/// peers of its data writers, and publishes one heartbeat before the epoch; so
/// a participant that reads the services' data reads hello too (the recorder
/// does), or their warm-up waits for it until the run's start limit.
///
/// Hello is written once per process, so nothing flows on it during the run.
/// The services used to listen to formation/health itself: N nodes each
/// publishing twice a second to a reader in each of N participants, N^2
/// traffic (with reliable listeners their acknowledgements took four fifths of
/// a grouped process's CPU at q = 256; docs/scaling.md). A process restarted
/// mid-run gets every peer's hello (transient local), and its own reaches them.
class Heartbeat {
 public:
  /// listen: also read the others' hellos (peers_heard; and the reader that
  /// lets other nodes' hellos open their transport to this participant).
  Heartbeat(Participant& participant, Role role, std::uint32_t robot, bool listen = true);
  ~Heartbeat();
  /// Publishes the counters as of simulated time t; the first call also says hello.
  void publish(double t, const HealthCounters& counters);
  /// True when every participant in peers has a hello reader matched with
  /// this heartbeat's hello writer (so the hello opens the transport to each).
  bool reaches(const PeerSet& peers) const;
  /// Distinct nodes (other than this one) whose hello this node has received (0 without listen).
  std::size_t peers_heard() const;
  /// Readers matched with the health writer (the recorder's, user nodes'; not the services').
  int health_readers() const;

 private:
  std::uint32_t node_;
  Role role_;
  std::shared_ptr<const rtps::Counters> wire_;  ///< the participant's guard (Participant::wire_guard)
  Stamper stamp_;
  std::unique_ptr<Writer<msg::Health>> writer_;
  std::unique_ptr<Writer<msg::Health>> hello_writer_;
  bool said_hello_ = false;
  struct Peers;
  std::unique_ptr<Peers> peers_;
  std::unique_ptr<Reader<msg::Health>> hello_reader_;
};

/// The union of the matched peers of several writers (for Heartbeat::reaches).
template <class... W>
PeerSet peers_of(const W&... writers) {
  PeerSet all;
  (all.merge(writers.matched_peers()), ...);
  return all;
}

/// Topic names (deploy/TOPICS.md). Each robot's pose, view-angles and commands
/// are its own topics, so a process subscribes only to the robots it needs
/// (no per-sample filtering; scales with q) and DDS Security permissions can
/// name them (follower j writes only its own pose and observations, reads only
/// its own commands).
namespace topics {
std::string pose(std::uint32_t robot);          ///< formation/robot<j>/pose
std::string observations(std::uint32_t robot);  ///< formation/robot<j>/observations
std::string command(std::uint32_t robot);       ///< formation/robot<j>/command
inline constexpr const char* kLeaderInput = "formation/leader_input";
inline constexpr const char* kEstimate = "formation/estimate";
inline constexpr const char* kSetpoint = "formation/setpoint";
/// formation/health/<process>: estimator, recorder, vision<j>, executor<j>;
/// every user tool (Role::kTool) shares formation/health/tool.
std::string health(Role role, std::uint32_t robot);
inline constexpr const char* kHello = "formation/hello";
}  // namespace topics

}  // namespace formation::transport
