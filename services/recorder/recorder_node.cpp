#include "recorder_node.h"

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <fstream>
#include <spdlog/spdlog.h>
#include <mutex>

#include "formation/record/convert.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"
#include "record.pb.h"

namespace formation {

namespace pb = ::formation::proto;

std::optional<std::string> RecorderConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (out.empty()) return "--out must name the record file";
  return std::nullopt;
}

namespace {

/// The recorder's participant: a recorder that stalls (a loaded host, a
/// page-cache flush) must lose nothing. UDP only: the kernel's socket buffer
/// holds what comes while it does not read, and the writers resend the rest
/// from their history (transport::kStreamHistory); Fast DDS's shared-memory
/// ports instead mark a reader that stops reading as dead and never send to
/// it again (measured: the recorder stopped for 5 s got no estimate for the
/// rest of the run). A lease of 30 s: its peers keep its unacknowledged
/// samples while it stalls that long. Lockstep keeps the shared memory (its
/// writers keep every sample until acknowledged anyway).
transport::ParticipantConfig recorder_participant(const runtime::ServiceOptions& opt) {
  transport::ParticipantConfig c = transport::participant_config(opt, "recorder");
  if (!opt.lockstep) {
    c.udp_only = true;
    c.lease_seconds = runtime::kRecorderLease;
  }
  return c;
}

}  // namespace

struct RecorderNode::Impl {
  explicit Impl(const RecorderConfig& cfg)
      : sc_(scenario::load_scenario(cfg.service.scenario, cfg.service.architecture)),
        clock_(cfg.service.epoch_ns, cfg.service.time_scale),
        start_dir_(cfg.service.start_dir),
        lockstep_(cfg.service.lockstep),
        file_(cfg.out, std::ios::binary | std::ios::trunc),
        participant_(recorder_participant(cfg.service)) {
    const runtime::ServiceOptions& opt = cfg.service;
    const auto& processes = cfg.processes;
    if (auto e = cfg.validate()) throw std::invalid_argument(*e);
    if (!file_) throw std::runtime_error(cfg.out + ": cannot open for writing");
    pb::RecordEntry e;
    auto* h = e.mutable_header();
    h->set_scenario_name(sc_.name);
    h->set_scenario_text(sc_.text);
    h->set_epoch_ns(opt.epoch_ns);
    h->set_time_scale(opt.time_scale);
    h->set_followers(static_cast<uint32_t>(sc_.follower_count()));
    h->set_run_id(opt.run);
    for (const auto& p : processes) h->add_processes(p);
    write(e);
    using transport::QosKind;
    namespace tp = transport::topics;
    const QosKind streams = cfg.best_effort ? QosKind::kTap : QosKind::kRecord;
    constexpr int kTapDepth = 64;  // [samples] waiting per stream for the listener; it takes each on arrival
    const auto q = static_cast<std::uint32_t>(sc_.follower_count());
    // Each stream: the sample in its record message, appended as it arrives.
    auto entry = [this](auto set) {
      return [this, set](const auto& m, const transport::Guid& w) {
        pb::RecordEntry e;
        record::to_record(m, set(e));
        write(e, w);
      };
    };
    for (std::uint32_t j = 0; j <= q; ++j)
      poses_.push_back(std::make_unique<transport::Reader<msg::RobotPose>>(
          participant_, tp::pose(j), streams,
          entry([](pb::RecordEntry& e) { return e.mutable_pose(); }), kTapDepth));
    for (std::uint32_t j = 0; j <= q; ++j)
      obs_.push_back(std::make_unique<transport::Reader<msg::Observations>>(
          participant_, tp::observations(j), streams,
          entry([](pb::RecordEntry& e) { return e.mutable_observations(); }), kTapDepth));
    for (std::uint32_t j = 0; j <= q; ++j)
      cmds_.push_back(std::make_unique<transport::Reader<msg::VelocityCommand>>(
          participant_, tp::command(j), streams,
          entry([](pb::RecordEntry& e) { return e.mutable_command(); }), kTapDepth));
    leader_ = std::make_unique<transport::Reader<msg::LeaderInput>>(
        participant_, tp::kLeaderInput, streams,
        entry([](pb::RecordEntry& e) { return e.mutable_leader_input(); }), kTapDepth);
    est_ = std::make_unique<transport::Reader<msg::FollowerEstimate>>(
        participant_, tp::kEstimate, streams,
        entry([](pb::RecordEntry& e) { return e.mutable_estimate(); }), kTapDepth);
    setpoints_ = std::make_unique<transport::Reader<msg::FormationSetpoint>>(
        participant_, tp::kSetpoint, QosKind::kRecord, entry([](pb::RecordEntry& e) { return e.mutable_setpoint(); }));
    // Each process's own health topic (a process can report only its own
    // counters when the permissions say so), and the tools' shared one.
    auto health_topic = [this](const std::string& topic) {
      health_.push_back(std::make_unique<transport::Reader<msg::Health>>(participant_, topic, QosKind::kRecord,
        [this, topic](const msg::Health& m, const transport::Guid& w) {
          pb::RecordEntry e;
          record::to_record(m, topic, e.mutable_health());
          write(e, w);
        }));
    };
    using transport::Role;
    health_topic(tp::health(Role::kEstimator, 0));
    health_topic(tp::health(Role::kTool, 0));
    for (std::uint32_t j = 0; j <= q; ++j) {
      health_topic(tp::health(Role::kVision, j));
      health_topic(tp::health(Role::kExecutor, j));
      // Decentralized, each follower's host runs its own estimator.
      if (j > 0 && sc_.architecture == loop::Architecture::kDecentralized)
        health_topic(tp::health(Role::kEstimator, j));
    }
    // Not recorded (a hello is a node's first heartbeat, which is): read so
    // that the nodes' hellos open their transport to this participant and
    // their warm-up does not wait for it (transport::Heartbeat).
    hello_ = std::make_unique<transport::Reader<msg::Health>>(participant_, tp::kHello, QosKind::kState,
                                                              [](const msg::Health&) {}, 1);
  }

  int run() {
    runtime::await_discovery("recorder", clock_, start_dir_, [&]() -> std::optional<std::string> {
      for (std::size_t j = 0; j < poses_.size(); ++j) {
        const std::string robot = " " + std::to_string(j) + ": no writer";
        if (poses_[j]->matched() < 1) return "pose reader" + robot;
        if (obs_[j]->matched() < 1) return "observations reader" + robot;
        if (cmds_[j]->matched() < 1) return "command reader" + robot;
      }
      if (est_->matched() < 1) return std::string("estimate reader: no writer");
      return std::nullopt;
    });
    pb::RecordEntry start;
    start.mutable_start()->set_epoch_ns(clock_.epoch_ns());
    write(start);
    // Until the run is over (plus a margin for the last samples), or a signal.
    // The file is flushed as it goes: a crash (Fast DDS aborting) loses at most 50 ms of entries.
    while (!runtime::stop_requested() && (lockstep_ || clock_.now() < sc_.duration + 5 * sc_.tc)) {
      clock_.sleep_until(clock_.now() + 0.05 * clock_.scale());
      std::lock_guard<std::mutex> lock(mutex_);
      file_.flush();
    }
    // Let the last samples in flight arrive, then stop the readers before closing.
    runtime::SimClock wall(runtime::SimClock::wall_ns(), 1.0);
    wall.sleep_until(0.3);
    pb::RecordEntry last;
    last.mutable_end()->set_foreign(foreign());
    write(last);
    poses_.clear(); obs_.clear(); cmds_.clear(); leader_.reset(); est_.reset(); setpoints_.reset(); health_.clear(); hello_.reset();
    std::lock_guard<std::mutex> lock(mutex_);
    file_.flush();
    spdlog::info("recorder: {} entries, {} samples of another run refused", entries_, last.end().foreign());
    return file_ ? 0 : 1;
  }

  /// Samples its readers refused as another run's.
  std::uint64_t foreign() const {
    std::uint64_t n = leader_->foreign() + est_->foreign() + setpoints_->foreign();
    for (const auto& r : poses_) n += r->foreign();
    for (const auto& r : obs_) n += r->foreign();
    for (const auto& r : cmds_) n += r->foreign();
    for (const auto& r : health_) n += r->foreign();
    return n;
  }

  /// Appends an entry, received now; writer: the sample's (none for the recorder's own entries).
  void write(const pb::RecordEntry& e_in, const std::optional<transport::Guid>& writer = std::nullopt) {
    pb::RecordEntry e = e_in;
    e.set_receive_ns(runtime::SimClock::wall_ns());
    if (writer) e.set_writer(std::string(writer->begin(), writer->end()));
    std::lock_guard<std::mutex> lock(mutex_);
    if (!google::protobuf::util::SerializeDelimitedToOstream(e, &file_))
      spdlog::error("recorder: write failed");
    ++entries_;
  }

  scenario::Scenario sc_;
  runtime::SimClock clock_;
  std::string start_dir_;
  bool lockstep_ = false;  ///< no wall-clock end: the launcher stops it once the loop's writers are gone
  std::mutex mutex_;
  std::ofstream file_;
  std::uint64_t entries_ = 0;
  transport::Participant participant_;
  std::vector<std::unique_ptr<transport::Reader<msg::RobotPose>>> poses_;  ///< by robot
  std::vector<std::unique_ptr<transport::Reader<msg::Observations>>> obs_;
  std::vector<std::unique_ptr<transport::Reader<msg::VelocityCommand>>> cmds_;
  std::unique_ptr<transport::Reader<msg::LeaderInput>> leader_;
  std::unique_ptr<transport::Reader<msg::FollowerEstimate>> est_;
  std::unique_ptr<transport::Reader<msg::FormationSetpoint>> setpoints_;
  std::vector<std::unique_ptr<transport::Reader<msg::Health>>> health_;  ///< one per process's topic
  std::unique_ptr<transport::Reader<msg::Health>> hello_;
};

RecorderNode::RecorderNode(const RecorderConfig& config) : impl_(std::make_unique<Impl>(config)) {}
RecorderNode::~RecorderNode() = default;
int RecorderNode::run() { return impl_->run(); }

}  // namespace formation
