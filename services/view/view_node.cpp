#include "view_node.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <thread>
#include <vector>

#include "formation/record/convert.h"
#include "formation/transport/transport.h"

namespace formation::view_service {
namespace {

namespace pb = ::formation::proto;
namespace tp = transport::topics;
using transport::QosKind;
using transport::Role;

constexpr int kDepth = 64;                 // [samples] per topic waiting for the listener
constexpr std::uint32_t kMaxRobots = 256;  // a follower id beyond this is a stranger's, not read

std::int64_t wall_now_ns() { return runtime::SimClock::wall_ns(); }

}  // namespace

std::optional<std::string> ViewConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (service.run.empty()) return std::string("--run: the run's id is required (formation run prints it)");
  if (auto e = server.validate()) return e;
  if (followers > kMaxRobots) return "--followers must be at most " + std::to_string(kMaxRobots);
  return std::nullopt;
}

struct ViewNode::Impl {
  static ServerConfig with_name(ServerConfig s, const std::string& run) {
    s.name = "formation run " + run;
    return s;
  }

  /// A callback putting a sample of any type into its record entry for the server.
  template <class Set>
  auto entry(Set set) {
    return [this, set](const auto& m) {
      pb::RecordEntry e;
      record::to_record(m, set(e));
      server.ingest(e, wall_now_ns());
    };
  }

  void health_topic(const std::string& topic) {
    health.push_back(std::make_unique<transport::Reader<msg::Health>>(
        participant, topic, QosKind::kTap,
        [this, topic](const msg::Health& m) {
          pb::RecordEntry e;
          record::to_record(m, topic, e.mutable_health());
          server.ingest(e, wall_now_ns());
        },
        8));
  }

  explicit Impl(const ViewConfig& c)
      : cfg(runtime::validated(c)), server(with_name(c.server, c.service.run)),
        participant(transport::participant_config(c.service, "view")) {
    estimates = std::make_unique<transport::Reader<msg::FollowerEstimate>>(
        participant, tp::kEstimate, QosKind::kTap, entry([](pb::RecordEntry& e) { return e.mutable_estimate(); }),
        kDepth);
    // The leader's input, always: the page shows active sensing's excitation and planned path from it.
    leader = std::make_unique<transport::Reader<msg::LeaderInput>>(
        participant, tp::kLeaderInput, QosKind::kTap,
        entry([](pb::RecordEntry& e) { return e.mutable_leader_input(); }), kDepth);
    health_topic(tp::health(Role::kEstimator, 0));
    health_topic(tp::health(Role::kRecorder, 0));
    health_topic(tp::health(Role::kTool, 0));
    add_robots(cfg.followers);
  }

  /// Readers for robots up to `last` (0: the leader).
  void add_robots(std::uint32_t last) {
    last = std::min(last, kMaxRobots);
    while (poses.size() <= last) {
      const auto j = static_cast<std::uint32_t>(poses.size());
      poses.push_back(std::make_unique<transport::Reader<msg::RobotPose>>(
          participant, tp::pose(j), QosKind::kTap, entry([](pb::RecordEntry& e) { return e.mutable_pose(); }), kDepth));
      health_topic(tp::health(Role::kVision, j));
      health_topic(tp::health(Role::kExecutor, j));
      if (j > 0) health_topic(tp::health(Role::kEstimator, j));  // decentralized, its host's estimator
      if (j > 0) spdlog::info("view: reading robot {}'s topics", j);
    }
  }

  /// The streams only Foxglove channels show, read while a client wants them:
  /// each is 100 samples a second per robot to take from DDS, the view's main cost.
  void update_optional_readers() {
    const std::size_t robots = poses.size();
    const bool want_cmds = server.wanted("/formation/command"), want_obs = server.wanted("/formation/observations");
    if (!want_cmds) cmds.clear();
    if (!want_obs) obs.clear();
    for (std::size_t j = cmds.size(); want_cmds && j < robots; ++j)
      cmds.push_back(std::make_unique<transport::Reader<msg::VelocityCommand>>(
          participant, tp::command(static_cast<std::uint32_t>(j)), QosKind::kTap,
          entry([](pb::RecordEntry& e) { return e.mutable_command(); }), kDepth));
    for (std::size_t j = obs.size(); want_obs && j < robots; ++j)
      obs.push_back(std::make_unique<transport::Reader<msg::Observations>>(
          participant, tp::observations(static_cast<std::uint32_t>(j)), QosKind::kTap,
          entry([](pb::RecordEntry& e) { return e.mutable_observations(); }), kDepth));
  }

  int run() {
    const std::string host = cfg.server.bind == "0.0.0.0" ? "HOST" : cfg.server.bind;
    spdlog::info("view: run {} on domain {}: open http://{}:{}/ ; Foxglove: ws://{}:{}", cfg.service.run,
                 cfg.service.domain, host, server.port(), host, server.port());
    if (cfg.server.bind != "127.0.0.1" && cfg.server.bind != "::1")
      spdlog::warn("view: listening on {}: whoever reaches this port sees the whole run", cfg.server.bind);
    std::thread serving([this] { server.run(); });
    while (!runtime::stop_requested()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      // New followers named by the samples: read their topics (here, not in a
      // DDS listener, which must not create entities).
      add_robots(server.max_follower());
      update_optional_readers();
    }
    cmds.clear();
    obs.clear();
    leader.reset();
    server.stop();
    serving.join();
    const ServerStats s = server.stats();
    spdlog::info("view: stopped; {} page frames and {} Foxglove messages sent, {} dropped for slow clients, {} "
                 "clients closed as not reading, {} refused, {} error statuses sent",
                 s.frames_sent, s.messages_sent, s.dropped, s.closed_slow, s.refused, s.errors_sent);
    return 0;
  }

  ViewConfig cfg;
  ViewServer server;
  transport::Participant participant;
  std::unique_ptr<transport::Reader<msg::LeaderInput>> leader;
  std::unique_ptr<transport::Reader<msg::FollowerEstimate>> estimates;
  std::vector<std::unique_ptr<transport::Reader<msg::RobotPose>>> poses;
  std::vector<std::unique_ptr<transport::Reader<msg::Observations>>> obs;
  std::vector<std::unique_ptr<transport::Reader<msg::VelocityCommand>>> cmds;
  std::vector<std::unique_ptr<transport::Reader<msg::Health>>> health;
};

ViewNode::ViewNode(const ViewConfig& config) : impl_(std::make_unique<Impl>(config)) {}
ViewNode::~ViewNode() = default;
int ViewNode::run() { return impl_->run(); }

}  // namespace formation::view_service
