#pragma once
// The run recorder: subscribes to every topic reliably (KEEP_ALL) and writes a
// Protobuf run record (idl/proto/record.proto): a header with the scenario,
// then every sample as received. With best_effort it takes the control streams
// best-effort instead (transport::QosKind::kTap): it then never holds the
// control loop's writers back, and what it misses shows as seq gaps. Entries are written as they arrive and the
// file is flushed at exit, so a crash loses at most what the OS had not written.

#include <memory>
#include <string>
#include <vector>

#include "formation/runtime/runtime.h"

namespace formation {

struct RecorderConfig {
  runtime::ServiceOptions service;
  std::string out;                     ///< record file
  std::vector<std::string> processes;  ///< the run's command lines, for the header
  /// Poses, frames, commands, leader inputs and estimates best-effort (health
  /// and setpoints stay reliable: few, and the summary's accounting rests on them).
  bool best_effort = false;

  std::optional<std::string> validate() const;
};

class RecorderNode {
 public:
  explicit RecorderNode(const RecorderConfig& config);
  ~RecorderNode();
  int run();

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace formation
