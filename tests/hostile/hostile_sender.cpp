// A hostile host on the robots' network, bounded: for --seconds it sends RTPS
// datagrams of one case to every participant's discovery and user ports of a
// domain on one address, at --rate datagrams a second, then stops and prints
// what it sent as one JSON line. It first listens to the domain's SPDP
// multicast for --listen seconds and learns the participants' GUID prefixes
// (what any host on the network can do), for the spoofed cases.
//
// Cases (tests/hostile/README in docs/security.md's table):
//   random        random bytes, random sizes
//   malformed     a valid RTPS header, submessages with truncated or oversized lengths
//   fragment_qos  a DATA_FRAG whose inline QoS overlaps its fragment fields: one
//                 aborts a Fast DDS 2.9.1 process (fuzz_fastdds_receive_raw's finding)
//   unknown_data  DATA from writers nobody knows
//   unknown_ranges HEARTBEAT and GAP with huge sequence ranges from unknown GUIDs
//   targeted      GAP and HEARTBEAT spoofed from each known participant to each
//                 other (INFO_DST), on the builtin SEDP and participant-message
//                 endpoints, plain and secure, up to sequence number 0x7FFFFFFF00000000
//   acknack       ACKNACK storms spoofed from known participants to their peers' builtin writers
//   spdp_flood    SPDP announcements of thousands of fake participants
//
// Only loopback or the project's own netns addresses are targets (--to).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "formation/rtps/message.h"

namespace {

using formation::rtps::EntityId;
using formation::rtps::GuidPrefix;
using formation::rtps::MessageBuilder;
namespace entity = formation::rtps::entity;
using Clock = std::chrono::steady_clock;

constexpr std::int64_t kHuge = 0x7FFFFFFF00000000;
constexpr int kPortBase = 7400, kDomainGain = 250, kParticipantGain = 2;

struct Options {
  int domain = 0;
  std::string to = "127.0.0.1";
  std::string kase;
  double seconds = 5.0;
  double rate = 4000.0;
  double listen = 3.0;
  int participants = 40;  ///< participant ids probed: ports 7410 + 250 d + 2 p (+1: user)
  unsigned seed = 1;
};

/// GUID prefixes heard on the domain's SPDP multicast (239.255.0.1:7400 + 250 d).
std::vector<GuidPrefix> listen_spdp(const Options& o) {
  const int s = socket(AF_INET, SOCK_DGRAM, 0);
  if (s < 0) throw std::runtime_error("socket failed");
  int one = 1;
  setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  setsockopt(s, SOL_SOCKET, SO_REUSEPORT, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(kPortBase + kDomainGain * o.domain));
  a.sin_addr.s_addr = htonl(INADDR_ANY);
  if (bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) throw std::runtime_error("bind to the SPDP port failed");
  ip_mreq m{};
  inet_pton(AF_INET, "239.255.0.1", &m.imr_multiaddr);
  m.imr_interface.s_addr = htonl(INADDR_ANY);
  if (setsockopt(s, IPPROTO_IP, IP_ADD_MEMBERSHIP, &m, sizeof m) != 0) throw std::runtime_error("IP_ADD_MEMBERSHIP failed");
  timeval tv{0, 100000};
  setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::set<GuidPrefix> heard;
  const auto until = Clock::now() + std::chrono::duration<double>(o.listen);
  std::uint8_t buf[65536];
  while (Clock::now() < until) {
    const ssize_t n = recv(s, buf, sizeof buf, 0);
    if (n < 20 || std::memcmp(buf, "RTPS", 4) != 0) continue;
    GuidPrefix p;
    std::memcpy(p.data(), buf + 8, 12);
    heard.insert(p);
  }
  close(s);
  return {heard.begin(), heard.end()};
}

/// A plausible SPDP participant announcement (ParameterList, PL_CDR_LE) for a fake participant.
std::vector<std::uint8_t> spdp_payload(const GuidPrefix& p, std::uint16_t port) {
  std::vector<std::uint8_t> b{0x00, 0x03, 0x00, 0x00};  // PL_CDR_LE
  auto param = [&](std::uint16_t pid, const std::vector<std::uint8_t>& v) {
    b.push_back(static_cast<std::uint8_t>(pid));
    b.push_back(static_cast<std::uint8_t>(pid >> 8));
    b.push_back(static_cast<std::uint8_t>(v.size()));
    b.push_back(static_cast<std::uint8_t>(v.size() >> 8));
    b.insert(b.end(), v.begin(), v.end());
  };
  std::vector<std::uint8_t> locator{1, 0, 0, 0, static_cast<std::uint8_t>(port), static_cast<std::uint8_t>(port >> 8), 0, 0};
  locator.resize(8 + 12, 0);
  locator.insert(locator.end(), {127, 0, 0, 1});
  std::vector<std::uint8_t> guid(p.begin(), p.end());
  guid.insert(guid.end(), {0x00, 0x00, 0x01, 0xc1});
  param(0x0015, {2, 3, 0, 0});              // PID_PROTOCOL_VERSION
  param(0x0016, {1, 15, 0, 0});             // PID_VENDORID
  param(0x0050, guid);                      // PID_PARTICIPANT_GUID
  param(0x0032, locator);                   // PID_METATRAFFIC_UNICAST_LOCATOR
  param(0x0031, locator);                   // PID_DEFAULT_UNICAST_LOCATOR
  param(0x0002, {20, 0, 0, 0, 0, 0, 0, 0}); // PID_PARTICIPANT_LEASE_DURATION: 20 s
  param(0x0058, {0x3f, 0x0c, 0, 0});        // PID_BUILTIN_ENDPOINT_SET
  param(0x0001, {0, 0, 0, 0});              // PID_SENTINEL
  return b;
}

class Sender {
 public:
  explicit Sender(const Options& o) : o_(o), rng_(o.seed) {
    s_ = socket(AF_INET, SOCK_DGRAM, 0);
    if (s_ < 0) throw std::runtime_error("socket failed");
    int size = 8 << 20;
    setsockopt(s_, SOL_SOCKET, SO_SNDBUF, &size, sizeof size);
    for (int p = 0; p < o.participants; ++p)
      for (int user = 0; user < 2; ++user)
        ports_.push_back(kPortBase + kDomainGain * o.domain + 10 + kParticipantGain * p + user);
    if (inet_pton(AF_INET, o.to.c_str(), &to_) != 1) throw std::invalid_argument("--to " + o.to + ": not an IPv4 address");
  }
  ~Sender() { close(s_); }

  /// Sends one datagram to every port; paced to the rate; false once the time is up.
  bool to_every_port(const std::vector<std::uint8_t>& d) {
    for (int port : ports_) {
      if (!send_to(to_, port, d)) return false;
    }
    return true;
  }
  bool to_spdp(const std::vector<std::uint8_t>& d) {
    in_addr group{};
    inet_pton(AF_INET, "239.255.0.1", &group);
    return send_to(group, kPortBase + kDomainGain * o_.domain, d) && to_every_port(d);
  }
  bool over() const { return Clock::now() >= end_; }
  std::mt19937_64& rng() { return rng_; }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t failed() const { return failed_; }

 private:
  bool send_to(in_addr addr, int port, const std::vector<std::uint8_t>& d) {
    if (over()) return false;
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr = addr;
    if (sendto(s_, d.data(), d.size(), 0, reinterpret_cast<sockaddr*>(&a), sizeof a) < 0) ++failed_;
    ++sent_;
    // Paced: the n-th datagram no earlier than n / rate after the start.
    const auto due = start_ + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(sent_ / o_.rate));
    if (due > Clock::now()) std::this_thread::sleep_until(due);
    return true;
  }

  Options o_;
  std::mt19937_64 rng_;
  int s_ = -1;
  in_addr to_{};
  std::vector<int> ports_;
  Clock::time_point start_ = Clock::now();
  Clock::time_point end_ = start_ + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o_.seconds));
  std::uint64_t sent_ = 0, failed_ = 0;
};

GuidPrefix random_prefix(std::mt19937_64& rng) {
  GuidPrefix p;
  for (auto& b : p) b = static_cast<std::uint8_t>(rng());
  p[0] = 0x01;
  p[1] = 0x0f;
  return p;
}

const EntityId kBuiltinPairs[][2] = {
    {entity::kSedpPublicationsReader, entity::kSedpPublicationsWriter},
    {entity::kSedpSubscriptionsReader, entity::kSedpSubscriptionsWriter},
    {entity::kParticipantMessageReader, entity::kParticipantMessageWriter},
    {entity::kSecurePublicationsReader, entity::kSecurePublicationsWriter},
    {entity::kSecureSubscriptionsReader, entity::kSecureSubscriptionsWriter},
    {entity::kSecureParticipantMessageReader, entity::kSecureParticipantMessageWriter},
};

void run_case(const Options& o, const std::vector<GuidPrefix>& known, Sender& s) {
  auto& rng = s.rng();
  std::uint32_t count = 1;
  if (o.kase == "random") {
    while (!s.over()) {
      std::vector<std::uint8_t> d(1 + rng() % 1400);
      for (auto& b : d) b = static_cast<std::uint8_t>(rng());
      if (!s.to_every_port(d)) break;
    }
  } else if (o.kase == "malformed") {
    while (!s.over()) {
      MessageBuilder m(random_prefix(rng));
      std::vector<std::uint8_t> body(rng() % 64, 0xee);
      const std::uint8_t ids[] = {0x06, 0x07, 0x08, 0x09, 0x0c, 0x0e, 0x12, 0x13, 0x15, 0x16};
      // The length says more, or less, than the body holds.
      const auto length = static_cast<std::uint16_t>(rng() % 2 ? body.size() + 1 + rng() % 60000 : rng() % 8);
      m.raw(ids[rng() % 10], static_cast<std::uint8_t>(rng() & 0xff), length, body);
      if (!s.to_every_port(m.bytes())) break;
    }
  } else if (o.kase == "unknown_data") {
    while (!s.over()) {
      MessageBuilder m(random_prefix(rng));
      std::vector<std::uint8_t> payload(8 + rng() % 200);
      for (auto& b : payload) b = static_cast<std::uint8_t>(rng());
      payload[0] = 0;
      payload[1] = 1;
      m.data(entity::kUnknown, static_cast<EntityId>(rng() << 8 | 0x02), static_cast<std::int64_t>(1 + rng() % 1000), payload);
      if (!s.to_every_port(m.bytes())) break;
    }
  } else if (o.kase == "unknown_ranges") {
    while (!s.over()) {
      MessageBuilder m(random_prefix(rng));
      const auto& pair = kBuiltinPairs[rng() % 6];
      m.info_dst(random_prefix(rng)).gap(pair[0], pair[1], 1, kHuge).heartbeat(pair[0], pair[1], 1, kHuge, count++);
      if (!s.to_every_port(m.bytes())) break;
    }
  } else if (o.kase == "fragment_qos") {
    // A DATA_FRAG whose inline QoS starts over its own fragment fields
    // (octetsToInlineQos 16, not 28): Fast DDS 2.9.1 frees a pointer inside its
    // receive buffer and the process aborts (tests/fuzz/findings).
    while (!s.over()) {
      MessageBuilder m(random_prefix(rng));
      std::vector<std::uint8_t> body{0, 0, 16, 0, 0, 0, 0, 0, 0, 0, 0x15, 0, 0, 0, 0, 0, 1, 0, 0, 0,
                                     1, 0, 0, 0, 1, 0, 21, 0, 21, 0, 0, 0};
      body.resize(body.size() + 21, 0);
      m.raw(0x16, 0x03, static_cast<std::uint16_t>(body.size()), body);
      if (!s.to_every_port(m.bytes())) break;
    }
  } else if (o.kase == "targeted" || o.kase == "acknack") {
    if (known.size() < 2) throw std::runtime_error("heard " + std::to_string(known.size()) + " participant(s) on SPDP: nothing to spoof");
    while (!s.over()) {
      for (const auto& from : known)
        for (const auto& to : known) {
          if (from == to) continue;
          MessageBuilder m(from);
          m.info_dst(to);
          for (const auto& pair : kBuiltinPairs) {
            if (o.kase == "targeted")
              m.gap(pair[0], pair[1], 1, kHuge).heartbeat(pair[0], pair[1], 1, kHuge, count++);
            else  // the reader of `from` asks `to`'s writer for everything again
              m.acknack(pair[1], pair[0], 1, 256, count++);
          }
          if (!s.to_every_port(m.bytes())) return;
        }
    }
  } else if (o.kase == "spdp_flood") {
    const auto port = static_cast<std::uint16_t>(kPortBase + kDomainGain * o.domain + 9);  // nobody listens there
    while (!s.over()) {
      const GuidPrefix fake = random_prefix(rng);
      MessageBuilder m(fake);
      m.info_ts(1, 0).data(entity::kSpdpReader, entity::kSpdpWriter, 1, spdp_payload(fake, port));
      if (!s.to_spdp(m.bytes())) break;
    }
  } else {
    throw std::invalid_argument("--case " + o.kase + ": not one of random, malformed, fragment_qos, unknown_data, unknown_ranges, targeted, acknack, spdp_flood");
  }
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"formation_hostile: a bounded hostile sender on a DDS domain (tests only)"};
  app.add_option("--domain", o.domain, "DDS domain id")->check(CLI::Range(0, 232));
  app.add_option("--to", o.to, "IPv4 address of the participants (loopback or a testbed namespace's)");
  app.add_option("--case", o.kase, "what to send")->required();
  app.add_option("--seconds", o.seconds, "how long to send")->check(CLI::Range(0.1, 600.0));
  app.add_option("--rate", o.rate, "datagrams per second")->check(CLI::Range(1.0, 100000.0));
  app.add_option("--listen", o.listen, "seconds of SPDP listening first")->check(CLI::Range(0.0, 60.0));
  app.add_option("--participants", o.participants, "participant ids whose ports are sent to")->check(CLI::Range(1, 120));
  app.add_option("--seed", o.seed, "seed of the random cases");
  CLI11_PARSE(app, argc, argv);
  try {
    const auto known = o.listen > 0 ? listen_spdp(o) : std::vector<GuidPrefix>{};
    Sender sender(o);
    // The sending's own span (after the listening), on the clock the run's stamps use.
    const auto epoch_ns = [] {
      return static_cast<long long>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
    };
    const long long start_ns = epoch_ns();
    run_case(o, known, sender);
    const long long end_ns = epoch_ns();
    std::printf("{\"case\": \"%s\", \"participants_heard\": %zu, \"datagrams\": %llu, \"send_errors\": %llu, "
                "\"seconds\": %.1f, \"start_ns\": %lld, \"end_ns\": %lld}\n",
                o.kase.c_str(), known.size(), static_cast<unsigned long long>(sender.sent()),
                static_cast<unsigned long long>(sender.failed()), o.seconds, start_ns, end_ns);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "formation_hostile: %s\n", e.what());
    return 2;
  }
  return 0;
}
