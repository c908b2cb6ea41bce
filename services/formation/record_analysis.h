#pragma once
// `formation run`'s figures from its record (DIR/record.pb, written by
// formation_recorder): the states rows (as `formation sim` writes them), the
// latencies and control-loop hops, the samples per topic and source, and each
// process's heartbeats.

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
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
  /// topic -> source -> samples its process wrote (its writers' participant wrote its health topic)
  std::map<std::string, std::map<std::uint32_t, std::uint64_t>> by_source;
  /// topic -> source -> samples with that source id from writers of no process of the run (forged extras)
  std::map<std::string, std::map<std::uint32_t, std::uint64_t>> extra;
  std::map<std::string, std::map<std::uint32_t, std::vector<std::uint64_t>>> seqs;  ///< topic -> source -> seq
  std::map<std::string, proto::HealthRec> health;  ///< each process's last heartbeat, by name
  /// Each process's missed deadlines over time: (sim time [s], cumulative count), in arrival order.
  std::map<std::string, std::vector<std::pair<double, std::uint64_t>>> missed;
  std::map<std::pair<uint32_t, long>, core::Pose> poses;  ///< true poses by (robot, step)
  /// Heartbeats that claimed another process's node id, by the topic they came on (not in health).
  std::map<std::string, std::uint64_t> forged_health;
  std::uint64_t recorder_foreign = 0;  ///< samples of another run the recorder refused (RecordEnd)
  std::uint64_t estimates = 0;   ///< the estimator's estimates (follower-steps)
  std::uint64_t unmeasured = 0;  ///< of them, predicted only: no fresh frame pair fused (FollowerEstimate::measured)
};

/// What the run's verdict rests on (`formation run`'s summary).
struct VerdictFacts {
  std::size_t steps = 0;      ///< control steps of the scenario
  std::size_t followers = 0;  ///< q
  bool lockstep = false;      ///< no wall-clock hops to check
  bool record_complete = true;
  const RecordAnalysis* record = nullptr;
  /// How far [ms] the hosts' clocks may disagree after correction (their
  /// measurement's spread, half the shortest round trip, the residual at the
  /// end; 0 on one host): a hop negative by no more than this is the clocks'.
  double clock_uncertainty_ms = 0.0;
  /// The run injected link faults or killed processes (--inject, --kill): a
  /// deadline missed may then be the fault's, so no reason counts as timing.
  bool faults_injected = false;
  /// Processes still running 5 s after the others had ended, stopped by the
  /// launcher (SIGINT, SIGTERM, then SIGKILL): stuck in their teardown.
  std::vector<std::string> stopped_in_teardown;
};

/// What one reason of a verdict is about (summary.json: verdict_causes[].kind).
enum class ReasonKind {
  kCyclesMissed,     ///< an estimator missed above 1 % of its cycles
  kFramesMissed,     ///< a camera published below 99 % of its frames
  kCommandsLate,     ///< an executor held late commands above 1 % of its steps, none refused
  kCommandsRefused,  ///< an executor refused commands (and with the late ones, above 1 %)
  kFramesUnfused,    ///< follower-steps without a fresh frame pair above 1 %
  kRecordLossy,      ///< the record is not lossless
  kNegativeHop,      ///< a hop's median below zero beyond the clocks' uncertainty
  kForeign,          ///< samples from outside the run refused
  kSecurity,         ///< security events
  kForgedExtras,     ///< samples under a process's source id it did not write
  kForgedHealth,     ///< heartbeats claiming another process's counters
  kInterrupted,      ///< the run was told to stop (SIGINT or SIGTERM)
  kHostileTraffic,   ///< RTPS datagrams the transport guard refused (malformed, spoofed ranges)
  kStuckInTeardown,  ///< processes that did not end by themselves after the run: stopped
};
/// "cycles_missed", "frames_missed", ...: the kind's name in summary.json.
const char* to_string(ReasonKind kind);
/// Whether the kind is a deadline the machine did not keep (a cycle, a frame
/// or a command late; a step without a fresh frame pair), nothing refused,
/// foreign or insecure: what CPU load alone does, where no fault is injected.
bool is_deadline(ReasonKind kind);

/// One reason of a verdict: its kind, the line a user reads, and whether it
/// says only that the machine did not keep the run's deadlines (a deadline
/// kind in a run without injected faults).
struct Reason {
  ReasonKind kind;
  std::string text;
  bool timing = false;
};

/// A run's verdict: ok, or degraded with every reason, one line each
/// (estimator cycles missed above 1 %, follower-steps without a fresh frame
/// pair above 1 %, a camera's frames below 99 % of the
/// steps, an executor's commands refused or late above 1 %, a record that is
/// not lossless, a negative hop (clocks), samples from outside the run,
/// security events, forged heartbeats).
struct Verdict {
  std::vector<Reason> reasons;
  bool ok() const { return reasons.empty(); }
  /// The reasons' lines, in order (summary.json: verdict_reasons).
  std::vector<std::string> texts() const;
  /// Whether there are reasons and every one is timing.
  bool timing_only() const;
};
Verdict judge_run(const VerdictFacts& facts);

/// The process whose samples (topic "pose", "observations", "command", ...)
/// carry source id `source`: "executor<j>", "vision<j>", "estimator"; nullopt
/// for topics any node may write (setpoints).
std::optional<std::string> owner_of(const std::string& topic, std::uint32_t source);

/// Calls f with every entry of the record at path, in order (a length-
/// delimited stream of RecordEntry). Returns false if the record ends with a
/// truncated entry (a recorder killed mid-write: the entries before it are
/// all given); throws std::runtime_error naming the file if it cannot be opened.
bool for_each_entry(const std::string& path, const std::function<void(const proto::RecordEntry&)>& f);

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
