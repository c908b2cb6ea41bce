#pragma once
// Grouped mode: the cameras and motion executors of several followers in one
// process, for large q on few cores. The robots keep their own DDS entities
// (writers, readers and heartbeat per node, the same topics and start
// handshake as the separate services) on one participant per group; the
// cameras and executors are stepped from one thread. Decentralized
// (--estimators), each follower's estimator (formation_estimator --follower j)
// is in the group too, on the same participant, running its own loop in its
// own thread: a follower's host is then one process and one participant.
// Robot 0 (--robots 0) is the leader's host as one process: its camera, its
// executor and the leader's estimator/controller (EstimatorConfig::follower =
// 0: every follower's loop centralized, the plan decentralized).

#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "estimator_node.h"
#include "executor_node.h"
#include "vision_node.h"

namespace formation {

struct GroupConfig {
  runtime::ServiceOptions service;
  /// The robots hosted, first..last: followers (ids >= 1), or 0 alone (the leader's host).
  int first = 1, last = 1;
  std::string source = "geometric";   ///< the cameras' source (VisionConfig::source)
  std::uint64_t seed = 1;             ///< noise seed (VisionConfig::seed, ExecutorConfig::seed)
  Actuation actuation = Actuation::kIdeal;
  int substeps = 5;                   ///< ExecutorConfig::substeps
  /// Directory of the simulated robots' state files (robot<j>.state); empty: none.
  std::string state_dir;
  /// Decentralized: each follower's estimator in the group too (EstimatorConfig::follower = j).
  /// The leader's host (robot 0) always has the leader's estimator.
  bool estimators = false;
  bool delay_aware = false;     ///< the estimators' (EstimatorConfig::delay_aware)
  bool applied_inputs = true;   ///< the estimators' (EstimatorConfig::applied_inputs)

  /// Parses "A-B" (or "A") into first..last; a message naming the value otherwise.
  static std::optional<std::string> parse_robots(const std::string& spec, int& first, int& last);
  std::optional<std::string> validate() const;
};

class GroupNode {
 public:
  /// Creates the participant and every robot's nodes; throws on failure.
  explicit GroupNode(const GroupConfig& config);
  /// Runs every node until the scenario ends or a stop request: their
  /// discovery in parallel, then the cameras' and executors' steps from one
  /// thread, each estimator's loop in its own; returns 0, or 1 when a node
  /// failed (its error on stderr; the others are then stopped).
  int run();

 private:
  /// The cameras and executors: discovery, then step_all; false when one failed
  /// (or an estimator had failed by the end of discovery).
  bool run_robots(const std::atomic<int>& estimators_failed);
  void step_all();

  GroupConfig cfg_;
  std::shared_ptr<transport::Participant> participant_;
  std::vector<std::unique_ptr<VisionNode>> cameras_;
  std::vector<std::unique_ptr<ExecutorNode>> executors_;
  /// The leader's (robot 0), or decentralized each follower's (--estimators); else none.
  std::vector<std::unique_ptr<EstimatorNode>> estimators_;
};

}  // namespace formation
