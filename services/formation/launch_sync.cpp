#include "launch_sync.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "formation/runtime/runtime.h"

#ifdef FORMATION_HAS_TRANSPORT
#include "formation/transport/transport.h"
#endif

namespace formation::cli {

std::uint64_t file_digest(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot read " + path);
  std::uint64_t h = 14695981039346656037ull;
  for (std::istreambuf_iterator<char> it(f), end; it != end; ++it) {
    h ^= static_cast<unsigned char>(*it);
    h *= 1099511628211ull;
  }
  return h;
}

std::optional<std::string> check_clock_offset(std::size_t host, const runtime::ClockEstimate& e, double tolerance_s,
                                              double max_offset_s) {
  const double offset_ms = e.map.offset_ns * 1e-6;
  char text[640];
  if (std::abs(offset_ms) > max_offset_s * 1e3) {
    std::snprintf(text, sizeof text,
                  "host %zu's clock is %.1f ms %s the leader's (measured by %zu clock exchanges, spread %.2f ms), "
                  "beyond the %.0f ms the run corrects (--clock-max-offset): synchronise the hosts' clocks (chrony, "
                  "or PTP with linuxptp; docs/deploy.md) and start again",
                  host, std::abs(offset_ms), offset_ms > 0 ? "ahead of" : "behind", e.exchanges, e.spread_ns * 1e-6,
                  max_offset_s * 1e3);
    return std::string(text);
  }
  if (e.spread_ns * 1e-9 > tolerance_s) {
    std::snprintf(text, sizeof text,
                  "host %zu's clock (%+.1f ms off the leader's) is not measured to within the tolerance of %.2f ms "
                  "(--clock-tolerance; default a quarter of the control period): its %zu clock exchanges spread "
                  "%.2f ms (shortest round trip %.2f ms), a congested or slow link; synchronise the hosts' clocks "
                  "(chrony, or PTP with linuxptp; docs/deploy.md) and start again",
                  host, offset_ms, tolerance_s * 1e3, e.exchanges, e.spread_ns * 1e-6, e.min_delay_ns * 1e-6);
    return std::string(text);
  }
  return std::nullopt;
}

std::optional<std::uint32_t> choose_run(const std::map<std::uint32_t, LeaderAnnouncement>& announcements,
                                        const std::string& scenario, std::uint64_t digest) {
  std::vector<std::uint32_t> runs;
  for (const auto& [run, a] : announcements) {
    if (a.scenario != scenario || !a.refused.empty()) continue;
    if (a.digest != digest)
      throw std::runtime_error("the leader's host runs another version of scenario " + scenario + " (run " +
                               runtime::run_id_text(run) + "): give every host the same file");
    runs.push_back(run);
  }
  if (runs.size() > 1)
    throw std::runtime_error("runs " + runtime::run_id_text(runs[0]) + " and " + runtime::run_id_text(runs[1]) +
                             " of scenario " + scenario + " are announced on this domain: give --run-id");
  if (runs.empty()) return std::nullopt;
  return runs.front();
}

std::uint32_t await_announcement(const LaunchLink& link, const std::string& scenario, std::uint64_t digest, int domain,
                                 double limit_s) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::duration<double>(limit_s);
  while (std::chrono::steady_clock::now() < give_up && !runtime::stop_requested()) {
    if (auto run = choose_run(link.announcements(), scenario, digest)) return *run;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (runtime::stop_requested())
    throw std::runtime_error("interrupted (SIGINT or SIGTERM) while waiting for the leader's announcement of " +
                             scenario + "; nothing was started");
  throw std::runtime_error("no leader's launcher announced a run of " + scenario + " on DDS domain " +
                           std::to_string(domain) + " within " + std::to_string(static_cast<int>(limit_s)) +
                           " s (start `formation run SCENARIO --host 0` on the leader's host, with the same --domain; "
                           "a firewall must let DDS's UDP ports through: docs/deploy.md)");
}

#ifdef FORMATION_HAS_TRANSPORT

namespace {
// One topic per writer, as the health topics: DDS Security's permissions then
// let only the leader's launcher announce and start the run and probe clocks,
// and launcher j speak only for host j.
constexpr const char* kLeaderTopic = "formation/launch/leader";
constexpr const char* kProbeTopic = "formation/launch/clock_probe";
std::string host_topic(std::size_t j) { return "formation/launch/host" + std::to_string(j); }
std::string reply_topic(std::size_t j) { return "formation/launch/clock_reply" + std::to_string(j); }
}  // namespace

struct LaunchLink::Impl {
  Options options;
  std::unique_ptr<transport::Participant> participant;
  std::unique_ptr<transport::Writer<msg::LauncherStatus>> status_writer;
  std::vector<std::unique_ptr<transport::Reader<msg::LauncherStatus>>> status_readers;
  std::unique_ptr<transport::Writer<msg::ClockProbe>> probe_writer, reply_writer;
  std::unique_ptr<transport::Reader<msg::ClockProbe>> probe_reader;
  std::vector<std::unique_ptr<transport::Reader<msg::ClockProbe>>> reply_readers;
  std::unique_ptr<transport::Stamper> stamper;

  mutable std::mutex mutex;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<std::string>> ready;  ///< (run, host) -> names
  std::map<std::uint32_t, LeaderAnnouncement> announcements;
  std::vector<std::vector<runtime::ClockExchange>> exchanges;  ///< by host
  std::mutex reply_mutex;                                      ///< the reply writer (the listener thread)

  std::atomic<bool> started{false}, stopping{false};
  std::thread prober;

  /// From topic_host's topic: a sample naming another host is refused.
  void on_status(const msg::LauncherStatus& s, std::size_t topic_host) {
    if (s.host() != topic_host) return;
    std::lock_guard<std::mutex> lock(mutex);
    if (s.host() == 0) {
      LeaderAnnouncement a;
      a.run = s.header().run();
      a.scenario = s.scenario();
      a.digest = s.scenario_digest();
      a.epoch_ns = s.epoch_ns();
      a.refused = s.refused();
      const std::size_t n =
          std::min({s.clock_offset_ns().size(), s.clock_drift_ppm().size(), s.clock_reference_ns().size()});
      for (std::size_t j = 0; j < n; ++j)
        a.clocks.push_back({s.clock_offset_ns()[j], s.clock_drift_ppm()[j], s.clock_reference_ns()[j]});
      announcements[a.run] = a;
    } else {
      ready[{s.header().run(), s.host()}] = s.ready();
    }
  }

  // Another host: the leader's probe of this host, answered at once.
  void on_probe(const msg::ClockProbe& p) {
    const std::int64_t t2 = runtime::host_clock_ns();
    if (p.host() != options.host || p.reply()) return;
    msg::ClockProbe r = p;
    r.reply(true);
    r.t2(t2);
    std::lock_guard<std::mutex> lock(reply_mutex);
    r.t3(runtime::host_clock_ns());
    reply_writer->write(r);
  }

  // The leader: a host's reply, the exchange's fourth stamp.
  void on_reply(const msg::ClockProbe& r, std::size_t topic_host) {
    const std::int64_t t4 = runtime::host_clock_ns();
    if (!r.reply() || r.host() != topic_host || r.host() >= exchanges.size()) return;
    std::lock_guard<std::mutex> lock(mutex);
    exchanges[r.host()].push_back({r.t1(), r.t2(), r.t3(), t4});
  }

  void probe_loop() {
    std::uint64_t n = 0;
    while (!stopping.load()) {
      for (std::uint32_t j = 1; j < options.hosts && !stopping.load(); ++j) {
        msg::ClockProbe p;
        p.host(j);
        p.probe(++n);
        p.reply(false);
        p.t1(runtime::host_clock_ns());
        probe_writer->write(p);
      }
      const auto period = std::chrono::milliseconds(started.load() ? 1000 : 50);
      const auto until = std::chrono::steady_clock::now() + period;
      while (!stopping.load() && std::chrono::steady_clock::now() < until)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  void publish(std::uint32_t run, const std::string& scenario, std::uint64_t digest,
               const std::vector<std::string>& names, std::int64_t epoch, const std::vector<runtime::ClockMap>& clocks,
               const std::string& refused) {
    msg::LauncherStatus s;
    s.host(static_cast<std::uint32_t>(options.host));
    transport::Stamper(static_cast<std::uint32_t>(options.host), run)(s.header(), 0.0);
    s.scenario(scenario);
    s.scenario_digest(digest);
    s.ready(names);
    s.epoch_ns(epoch);
    for (const auto& c : clocks) {
      s.clock_offset_ns().push_back(c.offset_ns);
      s.clock_drift_ppm().push_back(c.drift_ppm);
      s.clock_reference_ns().push_back(c.reference_ns);
    }
    s.refused(refused);
    if (!status_writer->write(s)) throw std::runtime_error("formation run: DDS refused the launcher's status");
  }
};

LaunchLink::LaunchLink(const Options& o) : impl_(std::make_unique<Impl>()) {
  impl_->options = o;
  impl_->exchanges.resize(o.hosts);
  transport::ParticipantConfig c;
  c.domain = o.domain;
  c.name = "formation-launch" + std::to_string(o.host);
  c.udp_only = o.udp_only;
  c.interfaces = o.interfaces;
  c.discovery_server = o.discovery_server;
  c.security_dir = o.security;
  c.security_host = static_cast<std::uint32_t>(o.host);
  c.security_identity = "launcher" + std::to_string(o.host);
  try {
    if (auto e = c.validate()) throw std::invalid_argument(*e);
    impl_->participant = std::make_unique<transport::Participant>(c);
    using transport::QosKind;
    auto& p = *impl_->participant;
    Impl* impl = impl_.get();
    impl_->status_writer = std::make_unique<transport::Writer<msg::LauncherStatus>>(
        p, o.host == 0 ? kLeaderTopic : host_topic(o.host), QosKind::kState, 1);
    if (o.host == 0) {
      // The other hosts' statuses and clock replies, each on its own topic.
      for (std::size_t j = 1; j < o.hosts; ++j) {
        impl_->status_readers.push_back(std::make_unique<transport::Reader<msg::LauncherStatus>>(
            p, host_topic(j), QosKind::kState, [impl, j](const msg::LauncherStatus& s) { impl->on_status(s, j); }, 1));
        impl_->reply_readers.push_back(std::make_unique<transport::Reader<msg::ClockProbe>>(
            p, reply_topic(j), QosKind::kStream, [impl, j](const msg::ClockProbe& r) { impl->on_reply(r, j); }, 1));
      }
      impl_->probe_writer = std::make_unique<transport::Writer<msg::ClockProbe>>(p, kProbeTopic, QosKind::kStream, 1);
      impl_->prober = std::thread([impl] { impl->probe_loop(); });
    } else {
      impl_->status_readers.push_back(std::make_unique<transport::Reader<msg::LauncherStatus>>(
          p, kLeaderTopic, QosKind::kState, [impl](const msg::LauncherStatus& s) { impl->on_status(s, 0); }, 1));
      impl_->reply_writer =
          std::make_unique<transport::Writer<msg::ClockProbe>>(p, reply_topic(o.host), QosKind::kStream, 1);
      impl_->probe_reader = std::make_unique<transport::Reader<msg::ClockProbe>>(
          p, kProbeTopic, QosKind::kStream, [impl](const msg::ClockProbe& r) { impl->on_probe(r); }, 1);
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("the launchers' DDS link: ") + e.what());
  }
}

LaunchLink::~LaunchLink() {
  impl_->stopping.store(true);
  if (impl_->prober.joinable()) impl_->prober.join();
  // Readers before writers: no listener may write a reply into a writer being destroyed.
  impl_->probe_reader.reset();
  impl_->reply_readers.clear();
  impl_->status_readers.clear();
}

void LaunchLink::announce(std::uint32_t run, const std::string& scenario, std::uint64_t digest,
                          const std::vector<std::string>& ready) {
  impl_->publish(run, scenario, digest, ready, 0, {}, "");
}

void LaunchLink::start(std::uint32_t run, const std::string& scenario, std::uint64_t digest, std::int64_t epoch_ns,
                       const std::vector<runtime::ClockMap>& clocks) {
  impl_->started.store(true);
  impl_->publish(run, scenario, digest, {}, epoch_ns, clocks, "");
}

void LaunchLink::refuse(std::uint32_t run, const std::string& scenario, std::uint64_t digest, const std::string& why) {
  impl_->publish(run, scenario, digest, {}, 0, {}, why);
}

std::vector<std::string> LaunchLink::remote_ready(std::uint32_t run) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  std::vector<std::string> names;
  for (const auto& [key, ready] : impl_->ready)
    if (key.first == run) names.insert(names.end(), ready.begin(), ready.end());
  return names;
}

std::vector<runtime::ClockExchange> LaunchLink::exchanges(std::size_t host) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return host < impl_->exchanges.size() ? impl_->exchanges[host] : std::vector<runtime::ClockExchange>{};
}

std::map<std::uint32_t, LeaderAnnouncement> LaunchLink::announcements() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->announcements;
}

#else

struct LaunchLink::Impl {};
LaunchLink::LaunchLink(const Options&) {
  throw std::runtime_error("formation run --host without --start-dir needs the DDS transport, which this build lacks");
}
LaunchLink::~LaunchLink() = default;
void LaunchLink::announce(std::uint32_t, const std::string&, std::uint64_t, const std::vector<std::string>&) {}
void LaunchLink::start(std::uint32_t, const std::string&, std::uint64_t, std::int64_t,
                       const std::vector<runtime::ClockMap>&) {}
void LaunchLink::refuse(std::uint32_t, const std::string&, std::uint64_t, const std::string&) {}
std::vector<std::string> LaunchLink::remote_ready(std::uint32_t) const { return {}; }
std::vector<runtime::ClockExchange> LaunchLink::exchanges(std::size_t) const { return {}; }
std::map<std::uint32_t, LeaderAnnouncement> LaunchLink::announcements() const { return {}; }

#endif

}  // namespace formation::cli
