// formation topics|echo|hz: a running formation's topics from outside, as
// `ros2 topic list/echo/hz` are used. The tool joins the run (domain and run id:
// its DDS partition) with best-effort readers, so it never holds the run back.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "commands.h"
#include "formation/runtime/runtime.h"
#ifdef FORMATION_HAS_TRANSPORT
#include "formation/transport/transport.h"
#endif

namespace formation::cli {
namespace {

struct TopicArgs {
  std::string topic;
  std::string run_id;
  int domain = 0;
  bool udp_only = false;
  std::string security;
  std::uint64_t count = 0;     ///< echo: stop after this many samples (0: until interrupted or --duration)
  double duration = 5.0;       ///< [s, wall] hz: the window
  double list_duration = 3.0;  ///< [s, wall] list: how long discovery is listened to
  /// [s, wall] echo: the longest it runs (default: until --count or Ctrl-C, as ros2 topic echo)
  double echo_duration = INFINITY;
};

#ifdef FORMATION_HAS_TRANSPORT

nlohmann::json stamp_json(const msg::Stamp& s) {
  return {{"source", s.source()}, {"seq", s.seq()}, {"stamp_ns", s.stamp_ns()}, {"sim_time", s.sim_time()}};
}
nlohmann::json to_json(const msg::RobotPose& m) {
  return {{"robot", m.robot()},
          {"header", stamp_json(m.header())},
          {"x", m.x()},
          {"y", m.y()},
          {"theta", m.theta()},
          {"applied_valid", m.applied_valid()},
          {"applied_v", m.applied_v()},
          {"applied_omega", m.applied_omega()}};
}
nlohmann::json to_json(const msg::Observations& m) {
  nlohmann::json angles = nlohmann::json::array();
  for (const auto& a : m.angles())
    angles.push_back({{"target", a.target()}, {"angle", a.angle()}, {"area", a.area()}, {"seen", a.seen()}});
  return {
      {"robot", m.robot()}, {"header", stamp_json(m.header())}, {"capture_time", m.capture_time()}, {"angles", angles}};
}
nlohmann::json to_json(const msg::VelocityCommand& m) {
  return {{"robot", m.robot()}, {"header", stamp_json(m.header())}, {"v", m.v()}, {"omega", m.omega()}};
}
nlohmann::json to_json(const msg::LeaderInput& m) {
  return {{"header", stamp_json(m.header())}, {"v", m.v()}, {"omega", m.omega()}};
}
nlohmann::json to_json(const msg::FollowerEstimate& m) {
  return {{"follower", m.follower()},
          {"header", stamp_json(m.header())},
          {"rho", m.rho()},
          {"psi", m.psi()},
          {"beta", m.beta()},
          {"covariance", m.covariance()},
          {"det_j", m.det_j()},
          {"observable", m.observable()},
          {"measured", m.measured()},
          {"lost", m.lost()},
          {"held", m.held()},
          {"nees", m.nees_valid() ? nlohmann::json(m.nees()) : nlohmann::json()}};
}
nlohmann::json to_json(const msg::FormationSetpoint& m) {
  return {{"follower", m.follower()}, {"header", stamp_json(m.header())}, {"rho", m.rho()}, {"psi", m.psi()}};
}
nlohmann::json to_json(const msg::Health& m) {
  return {{"node", m.node()},           {"header", stamp_json(m.header())},
          {"published", m.published()}, {"received", m.received()},
          {"rejected", m.rejected()},   {"missed_deadlines", m.missed_deadlines()},
          {"foreign", m.foreign()},     {"security_events", m.security_events()},
          {"wire_refused", m.wire_refused()}};
}

/// Joins the run and reads `topic` (of type T) with a best-effort reader,
/// calling on(sample) until stop() says so, the duration has passed or
/// SIGINT (both called under one lock). Returns whether a writer ever matched.
template <class T>
bool read_topic(const TopicArgs& a, const std::function<void(const T&)>& on, const std::function<bool()>& stop) {
  const auto run = runtime::parse_run_id(a.run_id);
  if (!run)
    throw std::invalid_argument("--run-id " + a.run_id + ": not a run id (8 hex digits, as formation run prints)");
  transport::Participant participant(
      transport::tool_participant_config(a.domain, "formation-topic", *run, a.udp_only, a.security));
  std::mutex m;
  transport::Reader<T> reader(participant, a.topic, transport::QosKind::kTap,
                              typename transport::Reader<T>::Callback([&](const T& s) {
                                std::lock_guard<std::mutex> lock(m);
                                on(s);
                              }),
                              64);
  bool matched = false;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(a.duration);
  while (!runtime::stop_requested() && std::chrono::steady_clock::now() < end) {
    matched |= reader.matched() > 0;
    {
      std::lock_guard<std::mutex> lock(m);
      if (stop()) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return matched;
}

[[noreturn]] void no_writer(const TopicArgs& a) {
  char within[32];
  std::snprintf(within, sizeof within, "%g", a.duration);
  throw std::runtime_error(a.topic + ": no writer in run " + a.run_id + " on domain " + std::to_string(a.domain) +
                           (runtime::stop_requested() ? std::string(" before it was interrupted")
                                                      : " within " + std::string(within) + " s") +
                           " (is the run on? formation run prints its id)");
}

/// Calls f.template operator()<T>() with the message type of `topic`, or
/// throws naming the topics there are.
template <class F>
int with_type(const std::string& topic, F&& f) {
  auto ends = [&](const char* s) {
    const std::string e(s);
    return topic.size() >= e.size() && topic.compare(topic.size() - e.size(), e.size(), e) == 0;
  };
  if (topic.rfind("formation/robot", 0) == 0 && ends("/pose")) return f(msg::RobotPose{});
  if (topic.rfind("formation/robot", 0) == 0 && ends("/observations")) return f(msg::Observations{});
  if (topic.rfind("formation/robot", 0) == 0 && ends("/command")) return f(msg::VelocityCommand{});
  if (topic == transport::topics::kLeaderInput) return f(msg::LeaderInput{});
  if (topic == transport::topics::kEstimate) return f(msg::FollowerEstimate{});
  if (topic == transport::topics::kSetpoint) return f(msg::FormationSetpoint{});
  if (topic.rfind("formation/health/", 0) == 0) return f(msg::Health{});
  throw std::invalid_argument(topic + ": not a topic of a run (formation/robot<j>/pose|observations|command, " +
                              std::string(transport::topics::kLeaderInput) + ", " + transport::topics::kEstimate +
                              ", " + transport::topics::kSetpoint + ", formation/health/<process>)");
}

int topic_echo(TopicArgs a) {
  a.duration = a.echo_duration;
  std::uint64_t n = 0;
  return with_type(a.topic, [&](auto type) {
    using T = decltype(type);
    const bool matched = read_topic<T>(
        a,
        [&](const T& s) {
          ++n;
          std::cout << to_json(s).dump() << std::endl;
        },
        [&] { return a.count > 0 && n >= a.count; });
    if (!matched) no_writer(a);
    return 0;
  });
}

int topic_hz(const TopicArgs& a) {
  struct Source {
    std::uint64_t n = 0;
    double first_sim = NAN, last_sim = NAN;
  };
  std::map<std::uint32_t, Source> sources;
  std::vector<double> arrivals;  // [s, wall]
  const auto t0 = std::chrono::steady_clock::now();
  return with_type(a.topic, [&](auto type) {
    using T = decltype(type);
    const bool matched = read_topic<T>(
        a,
        [&](const T& s) {
          arrivals.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
          Source& src = sources[s.header().source()];
          if (src.n++ == 0) src.first_sim = s.header().sim_time();
          src.last_sim = s.header().sim_time();
        },
        [] { return false; });
    if (!matched) no_writer(a);
    if (arrivals.size() < 2) {
      std::printf("%s: %zu sample(s) in %.1f s\n", a.topic.c_str(), arrivals.size(), a.duration);
      return 0;
    }
    std::vector<double> gaps;
    for (std::size_t i = 1; i < arrivals.size(); ++i) gaps.push_back(arrivals[i] - arrivals[i - 1]);
    double sum = 0, sq = 0, mx = 0, mn = INFINITY;
    for (double g : gaps) {
      sum += g;
      sq += g * g;
      mx = std::max(mx, g);
      mn = std::min(mn, g);
    }
    const double mean = sum / gaps.size();
    std::printf("%s: %zu samples, %.1f per wall second; gap mean %.2f ms, min %.2f, max %.2f, sd %.2f\n",
                a.topic.c_str(), arrivals.size(), (arrivals.size() - 1) / (arrivals.back() - arrivals.front()),
                1e3 * mean, 1e3 * mn, 1e3 * mx, 1e3 * std::sqrt(std::max(0.0, sq / gaps.size() - mean * mean)));
    for (const auto& [id, s] : sources)
      std::printf("  source %u: %llu samples over simulated [%.2f, %.2f] s (%.1f per simulated second)\n", id,
                  static_cast<unsigned long long>(s.n), s.first_sim, s.last_sim,
                  s.last_sim > s.first_sim ? (s.n - 1) / (s.last_sim - s.first_sim) : NAN);
    return 0;
  });
}

/// formation topics: the topics discovery announces on the domain (of
/// one run, its partition, or of all), with their types and how many writers
/// and readers each has.
int topic_list(const TopicArgs& a, bool json) {
  std::optional<std::uint32_t> run;
  if (!a.run_id.empty()) {
    run = runtime::parse_run_id(a.run_id);
    if (!run)
      throw std::invalid_argument("--run-id " + a.run_id + ": not a run id (8 hex digits, as formation run prints)");
  }
  const transport::ParticipantConfig c =
      transport::tool_participant_config(a.domain, "formation-topic-list", run.value_or(0), a.udp_only, a.security);
  const std::string partition = run ? runtime::run_partition(*run) : std::string();
  struct Row {
    std::string type;
    std::set<std::string> partitions;
    int writers = 0, readers = 0, reliable_writers = 0, reliable_readers = 0;
  };
  std::map<std::string, Row> topics;
  for (const auto& e : transport::discover_endpoints(c, a.list_duration)) {
    if (!e.alive) continue;
    if (run && std::find(e.partitions.begin(), e.partitions.end(), partition) == e.partitions.end()) continue;
    Row& r = topics[e.topic];
    r.type = e.type;
    for (const auto& p : e.partitions) r.partitions.insert(p);
    (e.writer ? r.writers : r.readers)++;
    (e.writer ? r.reliable_writers : r.reliable_readers) += e.reliable;
  }
  if (json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& [topic, r] : topics)
      out.push_back({{"topic", topic},
                     {"type", r.type},
                     {"writers", r.writers},
                     {"readers", r.readers},
                     {"reliable_writers", r.reliable_writers},
                     {"reliable_readers", r.reliable_readers},
                     {"partitions", r.partitions}});
    std::cout << out.dump(1) << std::endl;
    return 0;
  }
  std::printf("%zu topic(s) on domain %d%s after %.1f s of discovery\n", topics.size(), a.domain,
              run ? (" in run " + a.run_id + " (partition " + partition + ")").c_str() : " (every partition)",
              a.list_duration);
  std::printf("%-36s %-34s %8s %8s%s\n", "topic", "type", "writers", "readers", run ? "" : "  partitions");
  for (const auto& [topic, r] : topics) {
    std::string parts;
    for (const auto& p : r.partitions) parts += (parts.empty() ? "" : ",") + p;
    std::printf("%-36s %-34s %8d %8d%s\n", topic.c_str(), r.type.c_str(), r.writers, r.readers,
                run ? "" : ("  " + (parts.empty() ? std::string("(default)") : parts)).c_str());
  }
  return 0;
}

#else
// A build without DDS: joining() refuses before any of these would run.
int topic_echo(TopicArgs) { return 1; }
int topic_hz(const TopicArgs&) { return 1; }
int topic_list(const TopicArgs&, bool) { return 1; }
#endif

}  // namespace

namespace {

/// The options every command that joins a run has.
void add_join_options(CLI::App* c, TopicArgs& a, bool run_required) {
  auto* run = c->add_option(
      "--run-id", a.run_id,
      run_required ? "The run's id (formation run prints it)" : "Only this run's topics (its DDS partition)");
  if (run_required) run->required();
  c->add_option("--domain", a.domain, "DDS domain")->check(CLI::Range(0, 232))->capture_default_str();
  c->add_flag("--udp-only", a.udp_only, "UDPv4 only (the run's hosts are other machines)");
  c->add_option("--security", a.security, "DDS Security material (the tool identity of host 0's bundle)");
}

void add_topic_argument(CLI::App* c, TopicArgs& a) {
  c->add_option("topic", a.topic, "e.g. formation/robot1/pose, formation/estimate, formation/health/estimator")
      ->required();
}

/// Runs f with the signal handlers installed, or refuses in a build without DDS.
template <class F>
Action joining(const char* name, F f) {
#ifdef FORMATION_HAS_TRANSPORT
  (void)name;
  return [f]() -> int {
    runtime::install_signal_handlers();
    return f();
  };
#else
  (void)f;
  return [name]() -> int {
    throw std::runtime_error(std::string("formation ") + name + ": built without Fast DDS (FORMATION_BUILD_DDS=OFF)");
  };
#endif
}

}  // namespace

Command add_topics_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("topics",
                                 "The topics on a domain (of one run with --run-id), their types, writers "
                                 "and readers, as discovery announces them (ros2 topic list -v)");
  auto a = std::make_shared<TopicArgs>();
  auto json = std::make_shared<bool>(false);
  add_join_options(cmd, *a, false);
  cmd->add_option("--duration", a->list_duration, "How long to listen to discovery [s, wall]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("--json", *json, "As JSON");
  return {cmd, joining("topics", [a, json] { return topic_list(*a, *json); })};
}

Command add_echo_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("echo",
                                 "A running formation's samples on TOPIC, one JSON line each (joins the run "
                                 "passively, as ros2 topic echo)");
  auto a = std::make_shared<TopicArgs>();
  add_topic_argument(cmd, *a);
  add_join_options(cmd, *a, true);
  cmd->add_option("--count", a->count, "Stop after N samples (0: at --duration or Ctrl-C)")->capture_default_str();
  cmd->add_option("--duration", a->echo_duration, "Stop after S seconds [wall] (default: at --count or Ctrl-C)");
  return {cmd, joining("echo", [a] { return topic_echo(*a); })};
}

Command add_hz_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("hz",
                                 "TOPIC's rates over a window: per wall second (gaps) and per simulated second "
                                 "per source (joins the run passively, as ros2 topic hz)");
  auto a = std::make_shared<TopicArgs>();
  add_topic_argument(cmd, *a);
  add_join_options(cmd, *a, true);
  cmd->add_option("--duration", a->duration, "The window [s, wall]")->check(CLI::PositiveNumber)->capture_default_str();
  return {cmd, joining("hz", [a] { return topic_hz(*a); })};
}

}  // namespace formation::cli
