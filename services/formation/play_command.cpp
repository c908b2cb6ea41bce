// formation play FILE: republishes a run record on DDS in its own timing, the
// samples' simulated time (as `ros2 bag play` does in recorded time), so that the live view, Foxglove or any node sees a past
// run as if it were live. Each sample keeps its recorded stamps; its run id
// is the record's, or --run-id's.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <stdexcept>
#include <thread>
#include <vector>

#include "commands.h"
#include "formation/runtime/runtime.h"
#include "record.pb.h"
#include "record_analysis.h"
#ifdef FORMATION_HAS_TRANSPORT
#include "formation/record/convert.h"
#include "formation/transport/transport.h"
#endif

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

struct PlayArgs {
  std::string file, run_id, security;
  double rate = 1.0;   ///< simulated seconds played per wall second
  double wait = 5.0;   ///< [s, wall] longest wait for a reader before playing
  int domain = 0;
  bool udp_only = false;
};

#ifdef FORMATION_HAS_TRANSPORT

/// The writers of one run's topics, made as the record needs them.
class Writers {
 public:
  explicit Writers(transport::Participant& p) : p_(p) {}

  template <class T>
  transport::Writer<T>& get(const std::string& topic) {
    auto& slot = writers_[topic];
    if (!slot) slot = std::make_shared<Holder<T>>(p_, topic);
    return static_cast<Holder<T>&>(*slot).w;
  }

  /// Whether any writer has a matched reader.
  bool any_reader() const {
    for (const auto& [topic, h] : writers_)
      if (h->matched() > 0) return true;
    return false;
  }

 private:
  struct Base {
    virtual ~Base() = default;
    virtual int matched() const = 0;
  };
  template <class T>
  struct Holder : Base {
    Holder(transport::Participant& p, const std::string& topic) : w(p, topic, kind(topic)) {}
    static transport::QosKind kind(const std::string& topic) {
      return topic == transport::topics::kSetpoint ? transport::QosKind::kState : transport::QosKind::kStream;
    }
    int matched() const override { return w.matched(); }
    transport::Writer<T> w;
  };
  transport::Participant& p_;
  std::map<std::string, std::shared_ptr<Base>> writers_;
};

int play(const PlayArgs& a) {
  if (!(a.rate > 0) || a.rate > 1000) throw std::invalid_argument("--rate must be in (0, 1000] (got " + std::to_string(a.rate) + ")");
  std::vector<pb::RecordEntry> entries;
  std::string recorded_run;
  const bool clean = for_each_entry(a.file, [&](const pb::RecordEntry& e) {
    if (e.has_header()) recorded_run = e.header().run_id();
    if (e.has_pose() || e.has_observations() || e.has_command() || e.has_leader_input() || e.has_estimate() ||
        e.has_setpoint() || e.has_health())
      entries.push_back(e);
  });
  if (!clean) std::fprintf(stderr, "formation play: %s ends with a truncated entry: playing what comes before it\n",
                           a.file.c_str());
  if (entries.empty()) throw std::runtime_error(a.file + ": no samples to play");
  const std::string run_text = a.run_id.empty() ? recorded_run : a.run_id;
  const auto run = runtime::parse_run_id(run_text);
  if (!run)
    throw std::invalid_argument(a.run_id.empty() ? a.file + ": the record has no run id: give --run-id"
                                                 : "--run-id " + a.run_id + ": not a run id (8 hex digits)");
  transport::Participant participant(
      transport::tool_participant_config(a.domain, "formation-play", *run, a.udp_only, a.security));
  Writers writers(participant);
  namespace tp = transport::topics;
  // Every writer first, so that the readers there are match before the first sample.
  auto publish = [&](const pb::RecordEntry& e, bool send) {
    const std::uint32_t r = *run;
    auto out = [&](auto& w, const auto& m) {
      if (send) w.write(m);
    };
    switch (e.kind_case()) {
      case pb::RecordEntry::kPose:
        out(writers.get<msg::RobotPose>(tp::pose(e.pose().robot())), record::from_record(e.pose(), r));
        break;
      case pb::RecordEntry::kObservations:
        out(writers.get<msg::Observations>(tp::observations(e.observations().robot())),
            record::from_record(e.observations(), r));
        break;
      case pb::RecordEntry::kCommand:
        out(writers.get<msg::VelocityCommand>(tp::command(e.command().robot())), record::from_record(e.command(), r));
        break;
      case pb::RecordEntry::kLeaderInput:
        out(writers.get<msg::LeaderInput>(tp::kLeaderInput), record::from_record(e.leader_input(), r));
        break;
      case pb::RecordEntry::kEstimate:
        out(writers.get<msg::FollowerEstimate>(tp::kEstimate), record::from_record(e.estimate(), r));
        break;
      case pb::RecordEntry::kSetpoint:
        out(writers.get<msg::FormationSetpoint>(tp::kSetpoint), record::from_record(e.setpoint(), r));
        break;
      case pb::RecordEntry::kHealth:
        if (e.health().topic().rfind("formation/health/", 0) == 0)
          out(writers.get<msg::Health>(e.health().topic()), record::from_record(e.health(), r));
        break;
      default:
        break;
    }
  };
  for (const auto& e : entries) publish(e, false);
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::duration<double>(a.wait);
  while (a.wait > 0 && !writers.any_reader() && std::chrono::steady_clock::now() < give_up && !runtime::stop_requested())
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the other topics' readers match as well
  std::printf("formation play: %s as run %s on domain %d, %zu samples at x%g%s\n", a.file.c_str(), run_text.c_str(),
              a.domain, entries.size(), a.rate, writers.any_reader() ? "" : " (no reader yet)");
  std::fflush(stdout);
  // In simulated time, which a lockstep record has too (its wall timing is the
  // machine's speed); in the recorded order: a sample older than one already
  // played goes at once.
  auto sim_time = [](const pb::RecordEntry& e) {
    switch (e.kind_case()) {
      case pb::RecordEntry::kPose: return e.pose().stamp().sim_time();
      case pb::RecordEntry::kObservations: return e.observations().stamp().sim_time();
      case pb::RecordEntry::kCommand: return e.command().stamp().sim_time();
      case pb::RecordEntry::kLeaderInput: return e.leader_input().stamp().sim_time();
      case pb::RecordEntry::kEstimate: return e.estimate().stamp().sim_time();
      case pb::RecordEntry::kSetpoint: return e.setpoint().stamp().sim_time();
      case pb::RecordEntry::kHealth: return e.health().stamp().sim_time();
      default: return 0.0;
    }
  };
  double first = INFINITY;
  for (const auto& e : entries)
    if (std::isfinite(sim_time(e))) first = std::min(first, sim_time(e));
  const auto start = std::chrono::steady_clock::now();
  std::size_t played = 0;
  for (const auto& e : entries) {
    if (runtime::stop_requested()) break;
    const double t = sim_time(e);
    const double due = std::isfinite(t) ? std::max(0.0, (t - first) / a.rate) : 0.0;
    std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                              std::chrono::duration<double>(due)));
    publish(e, true);
    ++played;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("formation play: played %zu of %zu samples in %.1f s%s\n", played, entries.size(), wall,
              runtime::stop_requested() ? " (interrupted)" : "");
  // Reliable writers: let the last samples reach their readers before the participant goes.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  return 0;
}

#endif

}  // namespace

Command add_play_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("play", "Republish a run record on DDS in its timing (the view, Foxglove or any "
                                         "node sees it as live)");
  auto a = std::make_shared<PlayArgs>();
  cmd->add_option("file", a->file, "A record.pb (formation run --out DIR writes DIR/record.pb)")->required();
  cmd->add_option("--rate", a->rate, "Simulated seconds played per wall second")->capture_default_str();
  cmd->add_option("--run-id", a->run_id, "Publish as this run (default: the record's)");
  cmd->add_option("--domain", a->domain, "DDS domain")->check(CLI::Range(0, 232))->capture_default_str();
  cmd->add_option("--wait", a->wait, "Longest wait for a reader before playing [s, wall]; 0: play at once")
      ->capture_default_str();
  cmd->add_flag("--udp-only", a->udp_only, "UDPv4 only (the readers are on other machines)");
  cmd->add_option("--security", a->security, "DDS Security material (the tool identity of host 0's bundle)");
  return {cmd, [a]() -> int {
#ifdef FORMATION_HAS_TRANSPORT
    runtime::install_signal_handlers();
    return play(*a);
#else
    throw std::runtime_error("formation play: built without Fast DDS (FORMATION_BUILD_DDS=OFF)");
#endif
  }};
}

}  // namespace formation::cli
