#include "group_node.h"

#include <atomic>
#include <spdlog/spdlog.h>
#include <thread>

namespace formation {

std::optional<std::string> GroupConfig::parse_robots(const std::string& spec, int& first, int& last) {
  const auto dash = spec.find('-');
  try {
    std::size_t used = 0;
    first = std::stoi(spec.substr(0, dash), &used);
    if (used != (dash == std::string::npos ? spec.size() : dash)) throw std::invalid_argument(spec);
    last = first;
    if (dash != std::string::npos) {
      last = std::stoi(spec.substr(dash + 1), &used);
      if (used != spec.size() - dash - 1) throw std::invalid_argument(spec);
    }
  } catch (const std::exception&) {
    return "--robots must be A-B or A, follower ids, or 0 for the leader's host (got " + spec + ")";
  }
  return std::nullopt;
}

std::optional<std::string> GroupConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (first < 0 || last < first || (first == 0 && last != 0))
    return "--robots must name followers 1 <= A <= B, or 0 alone for the leader's host (got " + std::to_string(first) +
           "-" + std::to_string(last) + ")";
  if (!service.security.empty())
    return "--security: a group's participant hosts several robots, and DDS Security identities are per process; "
           "run secured robots as separate services";
  return std::nullopt;  // the rest (--substeps, ...) each node's own config checks
}

GroupNode::GroupNode(const GroupConfig& config)
    : cfg_(runtime::validated(config)),
      participant_(std::make_shared<transport::Participant>(transport::participant_config(
          cfg_.service, "group" + std::to_string(cfg_.first) + "-" + std::to_string(cfg_.last),
          static_cast<std::uint32_t>(cfg_.first)))) {
  for (int j = cfg_.first; j <= cfg_.last; ++j) {
    VisionConfig v;
    v.service = cfg_.service;
    v.service.realtime = 0;  // the group's, once all its nodes are matched (run)
    v.robot = j;
    v.source = cfg_.source;
    v.seed = cfg_.seed;
    // The group's first node listens to heartbeats for the whole participant.
    cameras_.push_back(std::make_unique<VisionNode>(v, participant_, j == cfg_.first));
    ExecutorConfig e;
    e.service = cfg_.service;
    e.service.realtime = 0;
    e.robot = j;
    e.actuation = cfg_.actuation;
    e.substeps = cfg_.substeps;
    e.seed = cfg_.seed;
    if (!cfg_.state_dir.empty()) e.state_file = cfg_.state_dir + "/robot" + std::to_string(j) + ".state";
    executors_.push_back(std::make_unique<ExecutorNode>(e, participant_, false));
    if (!cfg_.estimators && j > 0) continue;
    EstimatorConfig x;
    x.service = cfg_.service;
    x.service.realtime = 0;  // the group's
    x.follower = static_cast<std::size_t>(j);  // 0: the leader's
    x.delay_aware = cfg_.delay_aware;
    x.applied_inputs = cfg_.applied_inputs;
    estimators_.push_back(std::make_unique<EstimatorNode>(x, participant_, false));
  }
}

int GroupNode::run() {
  // Each estimator runs its own loop (its discovery included) in its own
  // thread, beside the cameras' and executors' (run_robots).
  std::atomic<int> failed{0};
  std::vector<std::thread> loops;
  for (std::size_t i = 0; i < estimators_.size(); ++i)
    loops.emplace_back([this, i, &failed] {
      try {
        if (estimators_[i]->run() != 0) ++failed;
      } catch (const std::exception& e) {
        // Robot first + i's: the leader's (robot 0) is "estimator", follower j's "estimator<j>".
        const auto robot = static_cast<std::uint32_t>(cfg_.first) + static_cast<std::uint32_t>(i);
        spdlog::error("{}: error: {}", runtime::node_name(transport::node_id(transport::Role::kEstimator, robot)),
                      e.what());
        ++failed;
      }
    });
  const bool ok = run_robots(failed);
  if (!ok) runtime::request_stop();  // the estimators watch the same stop flag
  for (auto& t : loops) t.join();    // each estimator's last cycle and report, before the exit code
  return ok && failed.load() == 0 ? 0 : 1;
}

bool GroupNode::run_robots(const std::atomic<int>& estimators_failed) {
  // Discovery: every camera and executor at once (each waits for its own
  // matches and the run's start), then one thread steps them all.
  std::atomic<int> failed{0};
  {
    std::vector<std::thread> threads;
    auto spawn = [&](auto* node, std::string name) {
      threads.emplace_back([node, name, &failed] {
        try {
          node->start();
        } catch (const std::exception& e) {
          spdlog::error("{}: error: {}", name, e.what());
          ++failed;
        }
      });
    };
    for (std::size_t i = 0; i < cameras_.size(); ++i) {
      spawn(cameras_[i].get(), "vision" + std::to_string(cfg_.first + static_cast<int>(i)));
      spawn(executors_[i].get(), "executor" + std::to_string(cfg_.first + static_cast<int>(i)));
    }
    for (auto& t : threads) t.join();
  }
  if (failed.load() != 0 || estimators_failed.load() != 0) return false;
  try {
    if (cfg_.service.realtime > 0 && !runtime::stop_requested())
      runtime::enter_realtime("group" + std::to_string(cfg_.first) + "-" + std::to_string(cfg_.last),
                              cfg_.service.realtime);
    step_all();
  } catch (const std::exception& e) {
    spdlog::error("group{}-{}: error: {}", cfg_.first, cfg_.last, e.what());
    return false;
  }
  for (auto& c : cameras_) c->finish();
  for (auto& e : executors_) e->finish();
  return true;
}

void GroupNode::step_all() {
  // One thread steps every robot of the group: a period costs one timer wake-up
  // and one wait for the leader's pose, not two wake-ups per robot (on this
  // machine, thread wake-ups, not the robots' work, are what a node costs).
  // The order within a step is the separate services': poses at t_k, then the
  // frames that draw them, then at t_k + Tc the commands of step k.
  ExecutorNode& lead = *executors_.front();
  const runtime::SimClock& clock = lead.clock();
  const double tc = lead.tc();
  const std::size_t steps = lead.steps();
  const bool ideal = lead.actuation() == Actuation::kIdeal;
  const int n = lead.substeps();
  const std::size_t first = runtime::join_step(clock, tc);  // a restart joins now
  for (auto& e : executors_) e->begin(first);
  for (auto& c : cameras_) c->begin(first);
  for (std::size_t k = first; k <= steps && !runtime::stop_requested(); ++k) {
    const double t = k * tc;
    clock.sleep_until(t);
    for (auto& e : executors_) e->publish_step(k);  // the group's cameras get these in this thread
    if (!ideal && k < steps)
      for (auto& e : executors_) e->apply_substep();
    for (auto& c : cameras_) c->await_poses(k);  // one deadline, t_k + Tc/2, for all
    for (auto& c : cameras_) c->capture(k);
    if (k == steps) break;
    if (ideal) {
      clock.sleep_until(t + tc);
      for (auto& e : executors_) e->apply_step(k);
    } else {
      for (int s = 2; s <= n && !runtime::stop_requested(); ++s) {
        clock.sleep_until(t + (s - 1) * tc / n);
        for (auto& e : executors_) e->apply_substep();
      }
    }
  }
}

}  // namespace formation
