#include "formation/transport/transport.h"

#include <arpa/inet.h>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/shared_mem/SharedMemTransportDescriptor.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "formationPubSubTypes.h"
#include "guarded_transport.h"

namespace formation::transport {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

void check(ReturnCode_t rc, const std::string& what) {
  if (rc != ReturnCode_t::RETCODE_OK)
    throw TransportError(what + " failed (DDS return code " + std::to_string(rc()) + ")");
}

template <class T>
struct TypeOf;
#define FORMATION_TYPE(T)                              \
  template <>                                          \
  struct TypeOf<msg::T> {                              \
    using PubSub = msg::T##PubSubType;                 \
  };
FORMATION_TYPE(RobotPose)
FORMATION_TYPE(Observations)
FORMATION_TYPE(VelocityCommand)
FORMATION_TYPE(LeaderInput)
FORMATION_TYPE(FollowerEstimate)
FORMATION_TYPE(FormationSetpoint)
FORMATION_TYPE(Health)
FORMATION_TYPE(LauncherStatus)
FORMATION_TYPE(ClockProbe)
#undef FORMATION_TYPE

}  // namespace

std::string qos_profile_name(QosKind kind, bool writer) {
  const char* k = kind == QosKind::kStream  ? "stream"
                  : kind == QosKind::kState ? "state"
                  : kind == QosKind::kTap   ? "tap"
                                            : "record";
  return std::string("formation_") + k + (writer ? "_writer" : "_reader");
}

void Stamper::operator()(msg::Stamp& h, double sim_time) {
  h.source(source_);
  h.seq(++seq_);
  h.stamp_ns(static_cast<std::uint64_t>(runtime::SimClock::wall_ns()));  // this host's clock
  h.sim_time(sim_time);
  h.run(run_);
}

namespace topics {
std::string pose(std::uint32_t robot) { return "formation/robot" + std::to_string(robot) + "/pose"; }
std::string observations(std::uint32_t robot) {
  return "formation/robot" + std::to_string(robot) + "/observations";
}
std::string command(std::uint32_t robot) { return "formation/robot" + std::to_string(robot) + "/command"; }
std::string health(Role role, std::uint32_t robot) {
  return runtime::health_topic(node_id(role, robot));
}
}  // namespace topics

GuidPrefix prefix_of(const Guid& writer) {
  GuidPrefix p;
  std::copy(writer.begin(), writer.begin() + p.size(), p.begin());
  return p;
}

std::string to_string(const Guid& g) {
  std::string s;
  char b[4];
  for (std::size_t i = 0; i < g.size(); ++i) {
    std::snprintf(b, sizeof b, "%02x", g[i]);
    s += (i == 0 ? "" : i == 12 ? "|" : ".") + std::string(b);
  }
  return s;
}

std::uint32_t node_id(Role role, std::uint32_t robot) { return static_cast<std::uint32_t>(role) * 1000 + robot; }

struct Heartbeat::Peers {
  mutable std::mutex mutex;
  std::set<std::uint32_t> heard;
};

Heartbeat::Heartbeat(Participant& participant, Role role, std::uint32_t robot, bool listen)
    : node_(node_id(role, robot)),
      role_(role),
      wire_(participant.wire_guard()),
      stamp_(node_, participant.config().run),
      writer_(std::make_unique<Writer<msg::Health>>(participant, topics::health(role, robot), QosKind::kState, 1)),
      hello_writer_(std::make_unique<Writer<msg::Health>>(participant, topics::kHello, QosKind::kState, 1)),
      peers_(std::make_unique<Peers>()) {
  if (!listen) return;
  hello_reader_ = std::make_unique<Reader<msg::Health>>(
      participant, topics::kHello, QosKind::kState,
      [peers = peers_.get(), self = node_](const msg::Health& h) {
        if (h.node() == self) return;
        std::lock_guard<std::mutex> lock(peers->mutex);
        peers->heard.insert(h.node());
      },
      1);
}

Heartbeat::~Heartbeat() = default;

bool Heartbeat::reaches(const PeerSet& peers) const {
  const PeerSet mine = hello_writer_->matched_peers();
  return std::includes(mine.begin(), mine.end(), peers.begin(), peers.end());
}

std::size_t Heartbeat::peers_heard() const {
  std::lock_guard<std::mutex> lock(peers_->mutex);
  return peers_->heard.size();
}

int Heartbeat::health_readers() const { return writer_->matched(); }

void Heartbeat::publish(double t, const HealthCounters& c) {
  msg::Health h;
  h.node(node_);
  stamp_(h.header(), t);
  h.role(static_cast<std::uint32_t>(role_));
  h.published(c.published);
  h.received(c.received);
  h.rejected(c.rejected);
  h.missed_deadlines(c.missed_deadlines);
  h.safety_events(c.safety_events);
  h.foreign(c.foreign);
  h.security_events(c.security_events);
  h.wire_refused(wire_->refused());
  writer_->write(h);
  if (!said_hello_) said_hello_ = hello_writer_->write(h);
}

namespace {
/// The files of a process's identity in a make_security.sh directory: the
/// host's bundle (DIR/host<j>: the CA certificates, the governance, the host's
/// identities), never the CA keys.
struct SecurityFiles {
  std::string identity_ca, permissions_ca, governance, certificate, private_key, permissions;

  SecurityFiles(const std::string& dir, std::uint32_t host, const std::string& identity) {
    const std::string bundle = dir + "/host" + std::to_string(host);
    const std::string id = bundle + "/" + identity;
    identity_ca = bundle + "/identity_ca.pem";
    permissions_ca = bundle + "/permissions_ca.pem";
    governance = bundle + "/governance.smime";
    certificate = id + "/cert.pem";
    private_key = id + "/key.pem";
    permissions = id + "/permissions.smime";
  }
  /// The first of them that is not a file, if any.
  std::optional<std::string> missing() const {
    for (const std::string* f : {&identity_ca, &permissions_ca, &governance, &certificate, &private_key, &permissions}) {
      std::error_code ec;
      if (!std::filesystem::is_regular_file(*f, ec)) return *f;
    }
    return std::nullopt;
  }
};
}  // namespace

std::optional<std::string> ParticipantConfig::validate() const {
  if (domain < 0 || domain > 232) return "domain must be in [0, 232] (got " + std::to_string(domain) + ")";
  if (name.empty()) return "participant name must not be empty";
  if (!(time_scale > 0.0)) return "time scale must be > 0 (got " + std::to_string(time_scale) + ")";
  if (auto e = runtime::check_announce_period(announce_period)) return e;
  if (!(lease_seconds >= 0.0) || lease_seconds > 3600.0)
    return "lease must be in [0, 3600] s (0: 10 announcement periods; got " + std::to_string(lease_seconds) + ")";
  for (const auto& f : faults)
    if (auto e = f.validate()) return "--inject " + f.to_string() + ": " + *e;
  for (const auto& address : interfaces) {
    in_addr parsed{};
    if (::inet_pton(AF_INET, address.c_str(), &parsed) != 1) return "interface \"" + address + "\" is not an IPv4 address";
  }
  if (!discovery_server.empty())
    if (auto e = check_discovery_server(discovery_server)) return e;
  if (!security_dir.empty())
    if (auto f = SecurityFiles(security_dir, security_host, security_identity).missing())
      return "--security " + security_dir + ": no " + *f + " (identity " + security_identity + " on host " +
             std::to_string(security_host) + ")";
  return std::nullopt;
}

struct Participant::Impl {
  dds::DomainParticipant* participant = nullptr;
  dds::Publisher* publisher = nullptr;
  dds::Subscriber* subscriber = nullptr;
  std::mutex mutex;
  std::map<std::string, dds::Topic*> topics;
  bool lockstep = false;  ///< ParticipantConfig::lockstep
  std::uint32_t run = 0;  ///< ParticipantConfig::run
  /// What the RTPS guard of the participant's UDPv4 transport refused.
  std::shared_ptr<rtps::Counters> wire = std::make_shared<rtps::Counters>();

  template <class T>
  dds::Topic* topic(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = topics.find(name);
    if (it != topics.end()) return it->second;
    dds::TypeSupport type(new typename TypeOf<T>::PubSub());
    if (!participant->find_type(type.get_type_name()))
      check(type.register_type(participant), "register_type " + type.get_type_name());
    dds::Topic* t = participant->create_topic(name, type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    if (!t) throw TransportError("create_topic " + name + " failed");
    topics[name] = t;
    return t;
  }
};

ParticipantConfig participant_config(const runtime::ServiceOptions& o, const std::string& name, std::uint32_t robot) {
  ParticipantConfig c;
  c.security_dir = o.security;
  c.security_host = robot;
  c.security_identity = identity_of(name);
  if (!o.identity.empty()) {
    // Another identity: from the bundle of the host that holds it.
    c.security_identity = o.identity;
    c.security_host = host_of_identity(o.identity);
  }
  c.domain = o.domain;
  c.name = name;
  c.profiles_file = o.profiles;
  c.udp_only = o.udp_only;
  c.interfaces = runtime::interface_addresses(o.interfaces);
  c.socket_buffer = o.socket_buffer;
  c.announce_period = o.announce_period;
  c.discovery_server = o.discovery_server;
  c.time_scale = o.time_scale;
  c.fault_seed = o.inject_seed;
  c.lockstep = o.lockstep;
  c.run = o.run_id();
  for (const auto& spec : o.inject) c.faults.push_back(netem::parse_link_fault(spec));
  return c;
}

ParticipantConfig tool_participant_config(int domain, const std::string& name, std::uint32_t run, bool udp_only,
                                          const std::string& security_dir) {
  ParticipantConfig c;
  c.domain = domain;
  c.name = name;
  c.run = run;
  c.udp_only = udp_only;
  if (!security_dir.empty()) {
    c.security_dir = security_dir;
    c.security_identity = kToolIdentity;
  }
  if (auto e = c.validate()) throw std::invalid_argument(*e);
  return c;
}

std::optional<std::string> check_profiles_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return "profiles file " + path + ": no such file";
  if (dds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(path) != ReturnCode_t::RETCODE_OK)
    return "profiles file " + path + ": not a valid Fast DDS XML profiles file (see the XML parser's message above)";
  return std::nullopt;
}

std::optional<std::string> check_discovery_server(const std::string& servers) {
  eprosima::fastdds::rtps::RemoteServerList_t list;
  if (servers.empty() || !eprosima::fastdds::rtps::load_environment_server_info(servers, list))
    return "--discovery-server " + servers + ": not a list of IP:PORT separated by ';'";
  return std::nullopt;
}

std::string identity_of(const std::string& process) {
  if (process == "estimator" || process == "recorder") return process;
  // estimator<j>: follower j's own estimator, on its host (decentralized).
  for (const char* role : {"vision", "executor", "launcher", "estimator"}) {
    const std::string r = role;
    if (process.size() > r.size() && process.compare(0, r.size(), r) == 0 &&
        std::all_of(process.begin() + r.size(), process.end(), [](char c) { return c >= '0' && c <= '9'; }))
      return process;
  }
  return kToolIdentity;
}

std::uint32_t host_of_identity(const std::string& identity) {
  // vision<j>, executor<j>, launcher<j> and estimator<j> are robot j's; the estimator's, the recorder's and a
  // tool's the leader's.
  const auto digits = identity.find_first_of("0123456789");
  if (identity_of(identity) != identity || digits == std::string::npos) return 0;
  return static_cast<std::uint32_t>(std::stoul(identity.substr(digits)));
}

std::vector<std::string> identities_of_host(std::uint32_t host) {
  std::vector<std::string> ids;
  if (host == 0) ids = {"estimator", "recorder", kToolIdentity};
  ids.push_back("vision" + std::to_string(host));
  ids.push_back("executor" + std::to_string(host));
  ids.push_back("launcher" + std::to_string(host));
  if (host > 0) ids.push_back("estimator" + std::to_string(host));  // decentralized, its follower's loop
  return ids;
}

std::optional<std::string> check_security_dir(const std::string& dir, std::uint32_t robots, int host) {
  for (std::uint32_t j = 0; j <= robots; ++j) {
    if (host >= 0 && j != static_cast<std::uint32_t>(host)) continue;
    for (const auto& id : identities_of_host(j))
      if (auto f = SecurityFiles(dir, j, id).missing())
        return "--security " + dir + ": no " + *f + " (make it with deploy/security/make_security.sh)";
  }
  return std::nullopt;
}

std::pair<std::string, std::uint32_t> link_of(const std::string& topic) {
  const std::string prefix = "formation/robot";
  if (topic.rfind(prefix, 0) == 0) {
    const auto slash = topic.find('/', prefix.size());
    if (slash != std::string::npos) {
      const auto robot = static_cast<std::uint32_t>(std::stoul(topic.substr(prefix.size(), slash - prefix.size())));
      const std::string kind = topic.substr(slash + 1);
      return {kind == "observations" ? "obs" : kind == "command" ? "cmd" : kind, robot};
    }
  }
  return {topic.substr(topic.rfind('/') + 1), 0};
}

Participant::Participant(const ParticipantConfig& config) : impl_(std::make_unique<Impl>()), config_(config) {
  if (auto err = config.validate()) throw TransportError(*err);
  impl_->lockstep = config.lockstep;
  auto* factory = dds::DomainParticipantFactory::get_instance();
  if (!config.profiles_file.empty())
    if (auto e = check_profiles_file(config.profiles_file)) throw TransportError(*e);
  if (!config.participant_profile.empty()) {
    impl_->participant = factory->create_participant_with_profile(config.domain, config.participant_profile);
  } else {
    dds::DomainParticipantQos qos;
    check(factory->get_default_participant_qos(qos), "get_default_participant_qos");
    qos.name(config.name);
    // A burst of announcements at start-up, then one every announce_period: a
    // process that starts while the others are busy, or is restarted after a
    // crash, finds its peers within a fraction of a second (the default, one
    // every 3 s after 5, left some runs without a peer at start and made a
    // restarted camera wait seconds). A crashed participant is dropped after
    // 10 periods, at least 5 s.
    auto& discovery = qos.wire_protocol().builtin.discovery_config;
    discovery.initial_announcements.count = 20;
    discovery.initial_announcements.period = eprosima::fastrtps::Duration_t(0, 50000000);
    discovery.leaseDuration_announcementperiod = eprosima::fastrtps::Duration_t(config.announce_period);
    discovery.leaseDuration = eprosima::fastrtps::Duration_t(
        config.lease_seconds > 0 ? config.lease_seconds : runtime::service_lease(config.announce_period));
    if (!config.security_dir.empty()) {
      // The builtin plugins: PKI-DH authentication, access control from the
      // signed governance and this robot's permissions, AES-GCM-GMAC crypto.
      const SecurityFiles f(std::filesystem::absolute(config.security_dir).string(), config.security_host,
                            config.security_identity);
      auto& props = qos.properties().properties();
      auto set = [&](const char* key, const std::string& value) { props.emplace_back(key, value); };
      set("dds.sec.auth.plugin", "builtin.PKI-DH");
      set("dds.sec.auth.builtin.PKI-DH.identity_ca", "file://" + f.identity_ca);
      set("dds.sec.auth.builtin.PKI-DH.identity_certificate", "file://" + f.certificate);
      set("dds.sec.auth.builtin.PKI-DH.private_key", "file://" + f.private_key);
      set("dds.sec.access.plugin", "builtin.Access-Permissions");
      set("dds.sec.access.builtin.Access-Permissions.permissions_ca", "file://" + f.permissions_ca);
      set("dds.sec.access.builtin.Access-Permissions.governance", "file://" + f.governance);
      set("dds.sec.access.builtin.Access-Permissions.permissions", "file://" + f.permissions);
      set("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
    }
    if (!config.discovery_server.empty()) {
      // A client of the server(s): no multicast announcements; the server tells
      // each participant of the others.
      discovery.discoveryProtocol = eprosima::fastrtps::rtps::DiscoveryProtocol_t::CLIENT;
      eprosima::fastdds::rtps::load_environment_server_info(config.discovery_server, discovery.m_DiscoveryServers);
    }
    // Send buffers may grow: Fast DDS sizes its fixed pool by its own threads,
    // and a grouped process writes from one thread per node (formation_group).
    // With the fixed pool 64 node threads of one participant waited for a
    // buffer forever (get_send_buffer), while the one holding a buffer waited
    // for a lock of theirs (intra-process delivery): the group froze (q = 256).
    qos.allocation().send_buffers.dynamic = true;
    if (config.max_peers > 0) qos.allocation().participants.maximum = config.max_peers;
    // Fast DDS's builtin transports, made explicitly so that the UDPv4 one has
    // the RTPS guard in front of its receiver (formation/rtps/guard.h: a
    // spoofed GAP pins Fast DDS 2.9's receive thread); shared memory, as the
    // builtin one, unless udp_only. Only a process of this host can write to
    // shared memory, so it goes unguarded.
    qos.transport().use_builtin_transports = false;
    auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
    udp->interfaceWhiteList = config.interfaces;
    udp->receiveBufferSize = config.socket_buffer;
    udp->sendBufferSize = config.socket_buffer;
    // FORMATION_RTPS_GUARD=0 takes the guard out, to measure against Fast DDS alone (docs/security.md).
    const char* guard = std::getenv("FORMATION_RTPS_GUARD");
    if (guard && std::string(guard) == "0")
      qos.transport().user_transports.push_back(udp);
    else
      qos.transport().user_transports.push_back(
          std::make_shared<GuardedTransportDescriptor>(udp, impl_->wire, rtps::Limits{}));
    if (!config.udp_only) {
      // As Fast DDS sizes its builtin one: twice the socket buffer (Linux
      // doubles it in the kernel), UDP's largest message.
      auto shm = std::make_shared<eprosima::fastdds::rtps::SharedMemTransportDescriptor>();
      if (config.socket_buffer > 0) shm->segment_size(2 * config.socket_buffer);
      shm->max_message_size(udp->max_message_size());
      qos.transport().user_transports.push_back(shm);
    }
    impl_->participant = factory->create_participant(config.domain, qos);
  }
  if (!impl_->participant)
    throw TransportError("create_participant on domain " + std::to_string(config.domain) + " failed");
  // The run's partition: entities of two runs on one domain never match.
  dds::PublisherQos pub_qos = dds::PUBLISHER_QOS_DEFAULT;
  dds::SubscriberQos sub_qos = dds::SUBSCRIBER_QOS_DEFAULT;
  if (config.run != 0) {
    pub_qos.partition().push_back(runtime::run_partition(config.run).c_str());
    sub_qos.partition().push_back(runtime::run_partition(config.run).c_str());
  }
  impl_->run = config.run;
  impl_->publisher = impl_->participant->create_publisher(pub_qos);
  impl_->subscriber = impl_->participant->create_subscriber(sub_qos);
  if (!impl_->publisher || !impl_->subscriber) {
    impl_->participant->delete_contained_entities();
    factory->delete_participant(impl_->participant);
    throw TransportError("create_publisher/create_subscriber failed");
  }
}

std::shared_ptr<const rtps::Counters> Participant::wire_guard() const { return impl_->wire; }

Participant::~Participant() {
  if (!impl_ || !impl_->participant) return;
  // What the guard refused, by kind, in the process's log (its heartbeats carry only the total).
  if (impl_->wire->refused() > 0)
    std::fprintf(stderr, "transport: %s: RTPS guard: %s\n", config_.name.c_str(), rtps::describe(*impl_->wire).c_str());
  // Destructors must not throw: failures here are reported, not raised.
  if (impl_->participant->delete_contained_entities() != ReturnCode_t::RETCODE_OK)
    std::fprintf(stderr, "transport: delete_contained_entities failed\n");
  if (dds::DomainParticipantFactory::get_instance()->delete_participant(impl_->participant) !=
      ReturnCode_t::RETCODE_OK)
    std::fprintf(stderr, "transport: delete_participant failed\n");
}

namespace {

/// Collects discovery's endpoint announcements (on Fast DDS's discovery thread).
class DiscoveryCollector : public dds::DomainParticipantListener {
 public:
  void on_publisher_discovery(dds::DomainParticipant*, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    using S = eprosima::fastrtps::rtps::WriterDiscoveryInfo::DISCOVERY_STATUS;
    note(true, info.info, info.status == S::REMOVED_WRITER);
  }
  void on_subscriber_discovery(dds::DomainParticipant*, eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    using S = eprosima::fastrtps::rtps::ReaderDiscoveryInfo::DISCOVERY_STATUS;
    note(false, info.info, info.status == S::REMOVED_READER);
  }
  std::vector<DiscoveredEndpoint> endpoints() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<DiscoveredEndpoint> out;
    for (auto& [guid, e] : seen_) out.push_back(e);
    return out;
  }

 private:
  template <class Proxy>
  void note(bool writer, const Proxy& p, bool removed) {
    DiscoveredEndpoint e;
    e.writer = writer;
    e.topic = p.topicName().to_string();
    e.type = p.typeName().to_string();
    std::copy(p.guid().guidPrefix.value, p.guid().guidPrefix.value + 12, e.guid.begin());
    std::copy(p.guid().entityId.value, p.guid().entityId.value + 4, e.guid.begin() + 12);
    for (const auto& name : p.m_qos.m_partition.names()) e.partitions.push_back(name);
    e.reliable = p.m_qos.m_reliability.kind == eprosima::fastrtps::RELIABLE_RELIABILITY_QOS;
    e.alive = !removed;
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = seen_.find(e.guid);
    if (it != seen_.end() && removed) {
      it->second.alive = false;  // keep what it announced
      return;
    }
    seen_[e.guid] = e;
  }
  std::mutex mutex_;
  std::map<Guid, DiscoveredEndpoint> seen_;
};

}  // namespace

std::vector<DiscoveredEndpoint> discover_endpoints(const ParticipantConfig& config, double seconds) {
  Participant participant(config);
  DiscoveryCollector collector;
  check(participant.impl().participant->set_listener(&collector, dds::StatusMask::none()), "set_listener (discovery)");
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  check(participant.impl().participant->set_listener(nullptr), "set_listener (none)");
  return collector.endpoints();
}

template <class Q>
QosInfo info_of(const Q& q) {
  QosInfo i;
  i.reliable = q.reliability().kind == dds::RELIABLE_RELIABILITY_QOS;
  i.transient_local = q.durability().kind == dds::TRANSIENT_LOCAL_DURABILITY_QOS;
  i.keep_all = q.history().kind == dds::KEEP_ALL_HISTORY_QOS;
  i.depth = q.history().depth;
  return i;
}

// ---- Writer ----

namespace {
/// A remote entity's GUID from its instance handle (a handle is the GUID).
Guid guid_of(const dds::InstanceHandle_t& handle) {
  Guid g;
  for (std::size_t i = 0; i < g.size(); ++i) g[i] = handle.value[i];
  return g;
}
/// A match or unmatch (change > 0 or < 0) of the remote entity `handle`,
/// counted per participant.
void count_match(std::map<GuidPrefix, int>& per_participant, const dds::InstanceHandle_t& handle, int change) {
  const GuidPrefix prefix = prefix_of(guid_of(handle));
  if (change > 0) {
    ++per_participant[prefix];
  } else if (change < 0) {
    auto it = per_participant.find(prefix);
    if (it != per_participant.end() && --it->second <= 0) per_participant.erase(it);
  }
}
/// The participants counted in it.
PeerSet participants_in(const std::map<GuidPrefix, int>& per_participant) {
  PeerSet out;
  for (const auto& [prefix, n] : per_participant) out.insert(prefix);
  return out;
}
}  // namespace

template <class T>
struct Writer<T>::Impl : public dds::DataWriterListener {
  Participant::Impl* p = nullptr;
  dds::DataWriter* writer = nullptr;
  mutable std::mutex mutex;
  std::map<GuidPrefix, int> peers;  ///< participant -> matched readers in it

  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& info) override {
    std::lock_guard<std::mutex> lock(mutex);
    count_match(peers, info.last_subscription_handle, info.current_count_change);
  }
};

namespace {
constexpr int kMaxInstances = 4096;  ///< keys of one topic: followers, or nodes on formation/health

/// Keep-last depth per instance, and room for every instance at that depth.
/// Fast DDS's default caps on top (10 instances, 5000 samples in all) made a
/// keyed writer refuse every write of an eleventh instance: the estimate, one
/// instance per follower, was published for followers 1-10 only.
template <class Q>
void keep_last(Q& qos, int depth) {
  qos.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  qos.history().depth = depth;
  qos.resource_limits().max_samples_per_instance = depth;
  qos.resource_limits().max_instances = kMaxInstances;
  qos.resource_limits().max_samples = depth * kMaxInstances;
}
/// UDPv4 only (hosts modelled on one machine): no data-sharing either. Fast DDS
/// hands a bounded type's samples between processes of one machine through a
/// shared segment whatever the transport, so without this the run is not the
/// separate hosts it models, and a writer notifying a reader killed inside
/// that segment's lock aborts on a Fast DDS thread (boost::interprocess mutex
/// timeout: a decentralized follower's host killed took the leader's estimator with it).
template <class Qos>
void no_data_sharing(Qos& qos) {
  qos.data_sharing().off();
}

/// RELIABLE KEEP_ALL with no limit on what waits (a reader that takes every sample).
void keep_everything(dds::DataReaderQos& qos) {
  qos.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
  qos.history().kind = dds::KEEP_ALL_HISTORY_QOS;
  qos.resource_limits().max_samples = eprosima::fastdds::dds::LENGTH_UNLIMITED;
  qos.resource_limits().max_instances = eprosima::fastdds::dds::LENGTH_UNLIMITED;
  qos.resource_limits().max_samples_per_instance = eprosima::fastdds::dds::LENGTH_UNLIMITED;
}
}  // namespace

template <class T>
Writer<T>::Writer(Participant& participant, const std::string& topic, QosKind kind, int depth)
    : impl_(std::make_unique<Impl>()) {
  impl_->p = &participant.impl();
  dds::Topic* t = impl_->p->template topic<T>(topic);
  dds::DataWriterQos qos;
  check(impl_->p->publisher->get_default_datawriter_qos(qos), "get_default_datawriter_qos");
  qos.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
  keep_last(qos, depth);
  // Streams are volatile: a late joiner must not be handed old samples as new
  // (Fast DDS gives a transient-local writer's history even to best-effort
  // readers). The recorder is waited for instead (ServiceOptions::recorder).
  qos.durability().kind = kind == QosKind::kState ? dds::TRANSIENT_LOCAL_DURABILITY_QOS
                                                  : dds::VOLATILE_DURABILITY_QOS;
  // Never stall the control loop for a slow reader.
  qos.reliability().max_blocking_time = eprosima::fastrtps::Duration_t(0, 1000000);
  if (participant.config().lockstep && kind == QosKind::kStream) {
    // Lockstep: nothing may be lost; the loop may run ahead of a slow reader
    // (the recorder), its samples kept until acknowledged. Data-sharing's
    // preallocated pool cannot hold an unbounded history: off.
    qos.history().kind = dds::KEEP_ALL_HISTORY_QOS;
    qos.resource_limits().max_samples = eprosima::fastdds::dds::LENGTH_UNLIMITED;
    qos.resource_limits().max_samples_per_instance = eprosima::fastdds::dds::LENGTH_UNLIMITED;
    qos.data_sharing().off();
  }
  qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 100000000);
  qos.publish_mode().kind = dds::SYNCHRONOUS_PUBLISH_MODE;
  // An XML profile of the kind's name replaces the built-in QoS (not found: keep it).
  dds::DataWriterQos from_xml;
  if (impl_->p->publisher->get_datawriter_qos_from_profile(qos_profile_name(kind, true), from_xml) ==
      ReturnCode_t::RETCODE_OK)
    qos = from_xml;
  if (participant.config().udp_only) no_data_sharing(qos);
  impl_->writer = impl_->p->publisher->create_datawriter(t, qos, impl_.get(),
                                                        dds::StatusMask::publication_matched());
  if (!impl_->writer) throw TransportError("create_datawriter on " + topic + " failed");
}

template <class T>
Writer<T>::~Writer() {
  if (!impl_ || !impl_->writer) return;
  // Reliable readers (the recorder) get the last samples before the writer goes
  // (lockstep: the recorder may be far behind the loop).
  const eprosima::fastrtps::Duration_t ack_wait = impl_->p->lockstep ? eprosima::fastrtps::Duration_t(30, 0)
                                                                    : eprosima::fastrtps::Duration_t(0, 500000000);
  if (impl_->writer->wait_for_acknowledgments(ack_wait) != ReturnCode_t::RETCODE_OK)
    std::fprintf(stderr, "transport: %s: not every sample acknowledged at shutdown\n",
                 impl_->writer->get_topic()->get_name().c_str());
  impl_->writer->set_listener(nullptr);
  if (impl_->p->publisher->delete_datawriter(impl_->writer) != ReturnCode_t::RETCODE_OK)
    std::fprintf(stderr, "transport: delete_datawriter failed\n");
}

template <class T>
bool Writer<T>::write(const T& sample) {
  const ReturnCode_t rc = impl_->writer->write(const_cast<T*>(&sample), eprosima::fastrtps::rtps::c_InstanceHandle_Unknown);
  if (rc == ReturnCode_t::RETCODE_OK) {
    ++written_;
    return true;
  }
  if (failed_++ == 0)
    std::fprintf(stderr, "transport: write on %s refused (DDS return code %d)\n",
                 impl_->writer->get_topic()->get_name().c_str(), static_cast<int>(rc()));
  return false;
}

template <class T>
int Writer<T>::matched() const {
  dds::PublicationMatchedStatus st;
  if (impl_->writer->get_publication_matched_status(st) != ReturnCode_t::RETCODE_OK) return 0;
  return st.current_count;
}

template <class T>
PeerSet Writer<T>::matched_peers() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return participants_in(impl_->peers);
}

template <class T>
QosInfo Writer<T>::qos() const {
  return info_of(impl_->writer->get_qos());
}

// ---- Reader ----

template <class T>
struct Reader<T>::Impl : public dds::DataReaderListener {
  Participant::Impl* p = nullptr;
  dds::DataReader* reader = nullptr;
  OriginCallback callback;
  std::atomic<std::uint64_t> received{0};
  std::atomic<std::uint64_t> dropped{0};
  std::atomic<std::uint64_t> foreign{0};
  mutable std::mutex match_mutex;
  std::map<GuidPrefix, int> writers;  ///< participant -> matched writers in it

  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& info) override {
    std::lock_guard<std::mutex> lock(match_mutex);
    count_match(writers, info.last_publication_handle, info.current_count_change);
  }

  // Injected link fault: samples wait in a delay line, a thread of the reader
  // hands them to the callback when due (wall clock, in seconds of the epoch).
  std::optional<netem::LinkModel> fault;
  double time_scale = 1.0;
  std::mutex mutex;
  std::condition_variable due;
  netem::DelayLine<std::pair<T, Guid>> line;
  bool stopping = false;
  std::thread delivery;

  static double wall_now() {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  }

  void on_data_available(dds::DataReader* r) override {
    T sample;
    dds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      ++received;
      // Another run's sample that reached this partition anyway (a tool that
      // joined it with a stale id, a forger): never handed on.
      if (p->run != 0 && sample.header().run() != p->run) {
        ++foreign;
        continue;
      }
      const Guid writer = guid_of(info.publication_handle);
      if (!fault) {
        callback(sample, writer);
        continue;
      }
      // The link model works in simulated time: scale its delay to the wall clock.
      const double now = wall_now();
      std::lock_guard<std::mutex> lock(mutex);
      const auto at = fault->deliver_time(now * time_scale);
      if (!at) {
        ++dropped;
        continue;
      }
      line.push(*at / time_scale, std::make_pair(sample, writer));
      due.notify_one();
    }
  }

  void stop_delivery() {
    if (!delivery.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mutex);
      stopping = true;
    }
    due.notify_one();
    delivery.join();
  }

  void deliver_loop() {
    std::unique_lock<std::mutex> lock(mutex);
    while (!stopping) {
      const auto next = line.next_due();
      if (!next) {
        due.wait(lock);
        continue;
      }
      const double wait = *next - wall_now();
      if (wait > 0) {
        due.wait_for(lock, std::chrono::duration<double>(wait));
        continue;
      }
      std::vector<std::pair<T, Guid>> ready;
      line.pop_due(wall_now(), [&](std::pair<T, Guid> s, double) { ready.push_back(std::move(s)); });
      lock.unlock();
      for (const auto& [s, w] : ready) callback(s, w);
      lock.lock();
    }
  }
};

template <class T>
Reader<T>::Reader(Participant& participant, const std::string& topic, QosKind kind, Callback cb, int depth)
    : Reader(participant, topic, kind, OriginCallback([cb = std::move(cb)](const T& s, const Guid&) { cb(s); }),
             depth) {}

template <class T>
Reader<T>::Reader(Participant& participant, const std::string& topic, QosKind kind, OriginCallback cb, int depth)
    : impl_(std::make_unique<Impl>()) {
  impl_->p = &participant.impl();
  impl_->callback = std::move(cb);
  const ParticipantConfig& pc = participant.config();
  const auto [link, robot] = link_of(topic);
  // Lockstep: the receiving node applies its faults in whole control steps (loop::Link).
  if (const netem::LinkFault* f = pc.lockstep ? nullptr : netem::find_fault(pc.faults, link, robot)) {
    impl_->fault.emplace(*f, pc.fault_seed * 1000003ULL + std::hash<std::string>{}(topic));
    impl_->time_scale = pc.time_scale;
  }
  dds::Topic* t = impl_->p->template topic<T>(topic);
  dds::DataReaderQos qos;
  check(impl_->p->subscriber->get_default_datareader_qos(qos), "get_default_datareader_qos");
  switch (kind) {
    case QosKind::kStream:
      if (pc.lockstep) {
        keep_everything(qos);  // lockstep: every sample of the loop, in order
        break;
      }
      qos.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
      keep_last(qos, depth);
      break;
    case QosKind::kState:
      qos.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
      qos.durability().kind = dds::TRANSIENT_LOCAL_DURABILITY_QOS;
      keep_last(qos, depth);
      break;
    case QosKind::kRecord:
      keep_everything(qos);  // the listener takes every sample as it arrives; no limit on what waits
      break;
    case QosKind::kTap:
      qos.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
      keep_last(qos, depth);
      break;
  }
  // Payloads allocated as samples arrive and kept for reuse, not allocated_samples
  // (100) of the type's largest size up front: an Observations sample may be 20 KB
  // (512 view-angles), and the estimator reads one camera's topic per follower.
  qos.endpoint().history_memory_policy = eprosima::fastrtps::rtps::DYNAMIC_REUSABLE_MEMORY_MODE;
  dds::DataReaderQos from_xml;
  if (impl_->p->subscriber->get_datareader_qos_from_profile(qos_profile_name(kind, false), from_xml) ==
      ReturnCode_t::RETCODE_OK)
    qos = from_xml;
  if (pc.udp_only) no_data_sharing(qos);
  if (impl_->fault) impl_->delivery = std::thread([impl = impl_.get()] { impl->deliver_loop(); });
  impl_->reader = impl_->p->subscriber->create_datareader(t, qos, impl_.get());
  if (!impl_->reader) {
    impl_->stop_delivery();
    throw TransportError("create_datareader on " + topic + " failed");
  }
}

template <class T>
Reader<T>::~Reader() {
  if (!impl_) return;
  if (impl_->reader) {
    impl_->reader->set_listener(nullptr);
    if (impl_->p->subscriber->delete_datareader(impl_->reader) != ReturnCode_t::RETCODE_OK)
      std::fprintf(stderr, "transport: delete_datareader failed\n");
  }
  impl_->stop_delivery();  // samples still held back by a fault are not delivered
}

template <class T>
int Reader<T>::matched() const {
  dds::SubscriptionMatchedStatus st;
  if (impl_->reader->get_subscription_matched_status(st) != ReturnCode_t::RETCODE_OK) return 0;
  return st.current_count;
}

template <class T>
std::uint64_t Reader<T>::received() const {
  return impl_->received.load();
}

template <class T>
std::uint64_t Reader<T>::injected_drops() const {
  return impl_->dropped.load();
}

template <class T>
std::uint64_t Reader<T>::foreign() const {
  return impl_->foreign.load();
}

template <class T>
PeerSet Reader<T>::matched_writer_peers() const {
  std::lock_guard<std::mutex> lock(impl_->match_mutex);
  return participants_in(impl_->writers);
}

template <class T>
QosInfo Reader<T>::qos() const {
  return info_of(impl_->reader->get_qos());
}

#define FORMATION_INSTANTIATE(T) \
  template class Writer<msg::T>; \
  template class Reader<msg::T>;
FORMATION_INSTANTIATE(RobotPose)
FORMATION_INSTANTIATE(Observations)
FORMATION_INSTANTIATE(VelocityCommand)
FORMATION_INSTANTIATE(LeaderInput)
FORMATION_INSTANTIATE(FollowerEstimate)
FORMATION_INSTANTIATE(FormationSetpoint)
FORMATION_INSTANTIATE(Health)
FORMATION_INSTANTIATE(LauncherStatus)
FORMATION_INSTANTIATE(ClockProbe)
#undef FORMATION_INSTANTIATE

}  // namespace formation::transport
