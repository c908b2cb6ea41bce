#pragma once
// `formation run`'s figures from its record (DIR/record.pb, written by
// formation_recorder): the states rows (as `formation sim` writes them), the
// latencies and control-loop hops, the samples per topic and source, and each
// process's heartbeats.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "formation/core/model.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/run_data.h"
#include "record.pb.h"

namespace formation::cli {

/// Rebuilds states rows and latency figures from a record file.
struct RecordAnalysis {
  std::vector<sim::StepRow> rows;
  nlohmann::json latency;  ///< per topic: p50/p99 [ms] from source stamp to the recorder
  nlohmann::json hops;     ///< per hop of the control loop: p50/p99 [ms] between the stamps of one step
  std::map<std::string, std::uint64_t> counts;
  std::map<std::string, std::map<std::uint32_t, std::uint64_t>> by_source;  ///< topic -> source -> samples
  std::map<std::string, std::map<std::uint32_t, std::vector<std::uint64_t>>> seqs;  ///< topic -> source -> seq
  std::map<std::string, proto::HealthRec> health;  ///< each process's last heartbeat, by name
  /// Each process's missed deadlines over time: (sim time [s], cumulative count), in arrival order.
  std::map<std::string, std::vector<std::pair<double, std::uint64_t>>> missed;
  std::map<std::pair<uint32_t, long>, core::Pose> poses;  ///< true poses by (robot, step)
};

/// Reads the record at path (throws naming it if it cannot be opened; a
/// truncated last entry, a recorder killed mid-write, is ignored with a
/// warning); time_scale: the run's simulated seconds per wall second (for the
/// nominal capture instants).
RecordAnalysis analyse_record(const std::string& path, const scenario::Scenario& sc, double time_scale);

/// DIR/poses.csv: every robot's true pose at every recorded step (robot 0 the leader).
void write_poses_csv(const std::string& path, const std::map<std::pair<uint32_t, long>, core::Pose>& poses, double tc);

/// A process's missed deadlines in each quarter of the run, from its heartbeats
/// (cumulative counts; a restarted process's count starts again from 0).
std::vector<std::uint64_t> missed_by_quarter(const std::vector<std::pair<double, std::uint64_t>>& series,
                                             double duration);

}  // namespace formation::cli
