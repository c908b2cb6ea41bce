#pragma once
// formation_view's node: joins a run (its domain and run id) with best-effort
// readers on every topic (transport::QosKind::kTap: it never holds a writer
// back and no process waits for it), turns each sample into its record form
// (formation/record/convert.h) and hands it to the view's server. It learns the
// followers from the samples (the estimates name them) and reads each new
// robot's topics as it appears, so it needs no scenario. Poses, estimates and
// heartbeats it always reads (the page draws them); commands, view-angles and
// the leader's inputs only while a Foxglove client is subscribed to them
// (taking samples from DDS is most of the view's CPU: tests/bench/view_cpu.py).

#include <memory>
#include <optional>
#include <string>

#include "formation/runtime/runtime.h"
#include "view_server.h"

namespace formation::view_service {

struct ViewConfig {
  runtime::ServiceOptions service;  ///< --run (required), --domain, --udp-only, --security, ...
  ServerConfig server;
  /// Read robots 0..followers from the start (0: learn them from the estimates).
  std::uint32_t followers = 0;
  std::optional<std::string> validate() const;
};

class ViewNode {
 public:
  explicit ViewNode(const ViewConfig& config);
  ~ViewNode();
  /// Serves until SIGINT/SIGTERM.
  int run();

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace formation::view_service
