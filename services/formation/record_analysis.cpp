#include "record_analysis.h"

#include <limits>

#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/util/delimited_message_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <set>
#include <stdexcept>

#include "formation/runtime/runtime.h"

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, std::floor(q * (v.size() - 1) + 0.5)))];
}

/// The leader's step as its LeaderInput of that step has it (leader.csv);
/// NaN commanded, nothing planned, where the record has none.
loop::LeaderStepInfo leader_step_of(const std::map<long, pb::LeaderInputRec>& inputs, std::size_t step) {
  const auto it = inputs.find(static_cast<long>(step));
  if (it == inputs.end()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return loop::leader_step_info(nullptr, core::Velocity(nan, nan));
  }
  const pb::LeaderInputRec& li = it->second;
  loop::LeaderStepInfo s = loop::leader_step_info(nullptr, core::Velocity(li.v(), li.omega()));
  s.active = li.active();
  s.excitation_on = li.excitation_on();
  s.planned_omega = li.planned_omega();
  s.planned_pose = {li.planned_x(), li.planned_y(), li.planned_theta()};
  s.cross_track = li.cross_track();
  return s;
}

}  // namespace

std::vector<std::uint64_t> missed_by_quarter(const std::vector<std::pair<double, std::uint64_t>>& series,
                                             double duration) {
  std::vector<std::uint64_t> out(4, 0);
  std::uint64_t prev = 0;
  for (const auto& [t, n] : series) {
    const auto q = static_cast<std::size_t>(std::clamp(t / duration * 4.0, 0.0, 3.0));
    out[q] += n >= prev ? n - prev : n;
    prev = n;
  }
  return out;
}

void write_poses_csv(const std::string& path, const std::map<std::pair<uint32_t, long>, core::Pose>& poses, double tc) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << "robot,t,x,y,theta\n";
  char line[160];
  for (const auto& [key, p] : poses) {
    std::snprintf(line, sizeof line, "%u,%.4f,%.6f,%.6f,%.6f\n", key.first, key.second * tc, p.x, p.y, p.theta);
    out << line;
  }
}

std::optional<std::string> owner_of(const std::string& topic, std::uint32_t source) {
  if (topic == "pose") return "executor" + std::to_string(source);
  if (topic == "observations") return "vision" + std::to_string(source);
  if ((topic == "command" || topic == "leader_input" || topic == "estimate") && source == 0) return "estimator";
  // Decentralized, follower j's own estimator stamps its command and estimate with j.
  if (topic == "command" || topic == "estimate") return "estimator" + std::to_string(source);
  return std::nullopt;
}

bool for_each_entry(const std::string& path, const std::function<void(const pb::RecordEntry&)>& f) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open record");
  google::protobuf::io::IstreamInputStream stream(&in);
  pb::RecordEntry e;
  bool clean_eof = false;
  // ParseDelimited merges into the message: clear it, or proto3's unwritten zeros
  // (robot 0, the leader) would keep the previous entry's values.
  while ((e.Clear(), google::protobuf::util::ParseDelimitedFromZeroCopyStream(&e, &stream, &clean_eof))) f(e);
  return clean_eof;
}

RecordAnalysis analyse_record(const std::string& path, const scenario::Scenario& sc, double time_scale) {
  RecordAnalysis a;
  auto& poses = a.poses;  // (robot, step)
  std::vector<pb::EstimateRec> estimates;
  std::map<std::string, std::vector<double>> lat;
  // Source stamps [ns] per (robot, step): the pose, the camera frame, the command.
  std::map<std::pair<uint32_t, long>, std::int64_t> pose_ns, frame_ns, command_ns;
  // Per (robot, step) of a pose: the command it results from, and that command's arrival [ns].
  std::map<std::pair<uint32_t, long>, std::pair<std::int64_t, std::int64_t>> applied;
  std::int64_t epoch_ns = 0;
  std::map<long, pb::LeaderInputRec> leader_inputs;  // by step
  auto step_of = [&](double sim_time) { return std::isfinite(sim_time) ? std::lround(sim_time / sc.tc) : -1L; };
  // Every sample's (topic, source, seq, writer's participant), classified once
  // the health entries have told which participant each process is.
  struct Note {
    std::string topic;
    std::uint32_t source;
    std::uint64_t seq;
    std::string participant;
  };
  std::vector<Note> notes;
  std::map<std::string, std::set<std::string>> participants_of;  // process name -> its participants
  const bool clean_eof = for_each_entry(path, [&](const pb::RecordEntry& e) {
    auto note = [&](const char* topic, const pb::Stamp& s) {
      ++a.counts[topic];
      notes.push_back({topic, s.source(), s.seq(), e.writer().substr(0, 12)});
      lat[topic].push_back((e.receive_ns() - static_cast<std::int64_t>(s.stamp_ns())) * 1e-6);
    };
    switch (e.kind_case()) {
      case pb::RecordEntry::kPose:
        note("pose", e.pose().stamp());
        // Only the robot's executor, with a sane pose and time (fault tests put others on the wire).
        if (e.pose().stamp().source() != e.pose().robot() ||
            !core::is_plausible({e.pose().x(), e.pose().y(), e.pose().theta()}) ||
            !(std::abs(e.pose().stamp().sim_time()) <= sc.duration + 1.0))
          break;
        poses[{e.pose().robot(), std::lround(e.pose().stamp().sim_time() / sc.tc)}] =
            core::Pose{e.pose().x(), e.pose().y(), e.pose().theta()};
        pose_ns[{e.pose().robot(), step_of(e.pose().stamp().sim_time())}] = e.pose().stamp().stamp_ns();
        if (e.pose().applied_command_ns() != 0)
          applied[{e.pose().robot(), step_of(e.pose().stamp().sim_time())}] = {
              static_cast<std::int64_t>(e.pose().applied_command_ns()),
              static_cast<std::int64_t>(e.pose().command_arrival_ns())};
        break;
      case pb::RecordEntry::kObservations:
        note("observations", e.observations().stamp());
        if (e.observations().stamp().source() == e.observations().robot())
          frame_ns.emplace(std::make_pair(e.observations().robot(), step_of(e.observations().capture_time())),
                           e.observations().stamp().stamp_ns());
        break;
      case pb::RecordEntry::kCommand:
        note("command", e.command().stamp());
        // The estimator's: the leader's (source 0), or decentralized the robot's own (source j).
        if (e.command().stamp().source() == 0 || e.command().stamp().source() == e.command().robot())
          command_ns.emplace(std::make_pair(e.command().robot(), step_of(e.command().stamp().sim_time())),
                             e.command().stamp().stamp_ns());
        break;
      case pb::RecordEntry::kLeaderInput:
        note("leader_input", e.leader_input().stamp());
        if (e.leader_input().stamp().source() == 0)  // the leader's own (its estimator or, decentralized, its host)
          leader_inputs[step_of(e.leader_input().stamp().sim_time())] = e.leader_input();
        break;
      case pb::RecordEntry::kEstimate:
        note("estimate", e.estimate().stamp());
        // The leader's estimator's, or decentralized follower j's own.
        if (e.estimate().stamp().source() == 0 || e.estimate().stamp().source() == e.estimate().follower()) {
          estimates.push_back(e.estimate());
          ++a.estimates;
          a.unmeasured += !e.estimate().measured();
        }
        break;
      case pb::RecordEntry::kSetpoint: note("setpoint", e.setpoint().stamp()); break;
      case pb::RecordEntry::kStart: epoch_ns = e.start().epoch_ns(); break;
      case pb::RecordEntry::kEnd: a.recorder_foreign = e.end().foreign(); break;
      case pb::RecordEntry::kHealth: {
        note("health", e.health().stamp());
        // A process's counters count only from its own topic (which, secured,
        // only its identity may write): a claim on another's is a forgery.
        const std::string name = runtime::node_name(e.health().node());
        if (!e.health().topic().empty() && e.health().topic() != runtime::health_topic(e.health().node())) {
          ++a.forged_health[e.health().topic()];
          break;
        }
        if (!e.writer().empty()) participants_of[name].insert(e.writer().substr(0, 12));
        pb::HealthRec& h = a.health[name];
        if (e.health().stamp().stamp_ns() >= h.stamp().stamp_ns()) h = e.health();  // the newest (seq restarts with a process)
        a.missed[name].emplace_back(e.health().stamp().sim_time(), e.health().missed_deadlines());
        break;
      }
      default: break;
    }
  });
  if (!clean_eof) std::cerr << "warning: " << path << " ends with a truncated entry (ignored)\n";
  // A sample counts as its source's when its writer is in a participant that
  // wrote that process's health topic (a process restarted has two); any other
  // is an extra no process of the run published (a forger's).
  for (const auto& n : notes) {
    const std::optional<std::string> owner = owner_of(n.topic, n.source);
    const auto known = owner ? participants_of.find(*owner) : participants_of.end();
    if (known != participants_of.end() && !n.participant.empty() && !known->second.count(n.participant)) {
      ++a.extra[n.topic][n.source];
      continue;
    }
    ++a.by_source[n.topic][n.source];
    a.seqs[n.topic][n.source].push_back(n.seq);
  }
  for (const auto& est : estimates) {
    const long step = std::lround(est.stamp().sim_time() / sc.tc);
    auto l = poses.find({0, step}), f = poses.find({est.follower(), step});
    if (l == poses.end() || f == poses.end()) continue;
    sim::StepRow r;
    r.trial = 0;  // one run: the first trial (0-based; trial 1 in states.csv)
    r.step = static_cast<std::size_t>(step);
    r.t = step * sc.tc;
    r.follower = static_cast<int>(est.follower());
    r.leader = l->second;
    r.follower_pose = f->second;
    r.truth = core::relative_state(r.leader, r.follower_pose, sc.d);
    r.estimate = core::State(est.rho(), est.psi(), est.beta());
    r.det_j = est.det_j();
    r.nees = est.nees_valid() ? est.nees() : std::numeric_limits<double>::quiet_NaN();
    // The plan's (0 while the leader stands held), as formation sim's: with active
    // sensing the estimator's u_L is the plan's plus its excitation.
    // Decentralized the leader never stands held (its host plays the plan) and
    // a follower's u_L may be late: the phase is the plan's.
    r.omega_l = est.leader_omega() == 0.0 && sc.architecture != loop::Architecture::kDecentralized
                    ? 0.0
                    : sc.leader_input(r.step)(1);
    r.desired = core::Setpoint(est.rho_des(), est.psi_des());
    r.sd_rho = est.covariance_size() == 9 ? std::sqrt(std::max(0.0, est.covariance(0)))
                                          : std::numeric_limits<double>::quiet_NaN();
    r.leader_step = leader_step_of(leader_inputs, r.step);
    a.rows.push_back(r);
  }
  std::sort(a.rows.begin(), a.rows.end(), [](const sim::StepRow& x, const sim::StepRow& y) {
    return x.step != y.step ? x.step < y.step : x.follower < y.follower;
  });
  for (auto& [topic, v] : lat)
    a.latency[topic] = {{"p50_ms", percentile(v, 0.5)}, {"p99_ms", percentile(v, 0.99)}, {"samples", v.size()}};
  // Hops of step k: robot j's pose -> camera j's frame (the camera waits for
  // every pose it draws); the later of the leader's and follower j's frames ->
  // follower j's command (the estimator's wait, EKF and controller); pose ->
  // command, the loop up to the executor.
  std::map<std::string, std::vector<double>> hop;
  for (const auto& [key, f] : frame_ns) {
    auto p = pose_ns.find(key);
    if (p != pose_ns.end()) hop["pose_to_frame"].push_back((f - p->second) * 1e-6);
  }
  for (const auto& [key, c] : command_ns) {
    if (key.first == 0) continue;  // the leader's command does not wait for frames
    auto fl = frame_ns.find({0, key.second}), ff = frame_ns.find(key);
    if (fl != frame_ns.end() && ff != frame_ns.end())
      hop["frame_to_command"].push_back((c - std::max(fl->second, ff->second)) * 1e-6);
    auto p = pose_ns.find(key);
    if (p != pose_ns.end()) hop["pose_to_command"].push_back((c - p->second) * 1e-6);
  }
  // End to end, frame k to its command applied (ideal actuation: at the end of
  // period k, when pose k+1 is published), split into the parts: the nominal
  // capture instant t_k -> the frames out (camera) -> command (estimator) ->
  // arrival at the executor (transport) -> applied (the hold until the
  // period's end: a sampling delay, not a cost).
  const double ns_per_sim_s = 1e9 / time_scale;
  for (const auto& [key, c] : command_ns) {
    if (key.first == 0 || epoch_ns == 0) continue;
    auto fl = frame_ns.find({0, key.second}), ff = frame_ns.find(key);
    auto ap = applied.find({key.first, key.second + 1});
    auto pp = pose_ns.find({key.first, key.second + 1});
    if (fl == frame_ns.end() || ff == frame_ns.end() || ap == applied.end() || pp == pose_ns.end() ||
        ap->second.first != c)
      continue;  // late, or another command applied
    const double t_k = static_cast<double>(epoch_ns) + key.second * sc.tc * ns_per_sim_s;
    const double frames = static_cast<double>(std::max(fl->second, ff->second));
    hop["e2e_capture_to_frames"].push_back((frames - t_k) * 1e-6);
    hop["e2e_command_to_executor"].push_back((ap->second.second - c) * 1e-6);
    hop["e2e_hold_until_applied"].push_back((pp->second - ap->second.second) * 1e-6);
    hop["e2e_capture_to_applied"].push_back((pp->second - t_k) * 1e-6);
    hop["e2e_frames_to_arrival"].push_back((ap->second.second - frames) * 1e-6);
  }
  for (auto& [name, v] : hop)
    a.hops[name] = {{"p50_ms", percentile(v, 0.5)}, {"p99_ms", percentile(v, 0.99)}, {"samples", v.size()}};
  return a;
}

const char* to_string(ReasonKind kind) {
  switch (kind) {
    case ReasonKind::kCyclesMissed:
      return "cycles_missed";
    case ReasonKind::kFramesMissed:
      return "frames_missed";
    case ReasonKind::kCommandsLate:
      return "commands_late";
    case ReasonKind::kCommandsRefused:
      return "commands_refused";
    case ReasonKind::kFramesUnfused:
      return "frames_unfused";
    case ReasonKind::kRecordLossy:
      return "record_lossy";
    case ReasonKind::kNegativeHop:
      return "negative_hop";
    case ReasonKind::kForeign:
      return "foreign_samples";
    case ReasonKind::kSecurity:
      return "security_events";
    case ReasonKind::kForgedExtras:
      return "forged_extras";
    case ReasonKind::kForgedHealth:
      return "forged_heartbeats";
    case ReasonKind::kInterrupted:
      return "interrupted";
    case ReasonKind::kHostileTraffic:
      return "hostile_traffic";
    case ReasonKind::kStuckInTeardown:
      return "stuck_in_teardown";
  }
  return "unknown";
}

bool is_deadline(ReasonKind kind) {
  return kind == ReasonKind::kCyclesMissed || kind == ReasonKind::kFramesMissed || kind == ReasonKind::kCommandsLate ||
         kind == ReasonKind::kFramesUnfused;
}

std::vector<std::string> Verdict::texts() const {
  std::vector<std::string> out;
  for (const auto& r : reasons) out.push_back(r.text);
  return out;
}

bool Verdict::timing_only() const {
  return !reasons.empty() && std::all_of(reasons.begin(), reasons.end(), [](const Reason& r) { return r.timing; });
}

Verdict judge_run(const VerdictFacts& f) {
  Verdict v;
  const RecordAnalysis& r = *f.record;
  const double steps = static_cast<double>(std::max<std::size_t>(f.steps, 1));
  auto percent = [](double x) {
    char b[32];
    std::snprintf(b, sizeof b, "%.1f %%", 100.0 * x);
    return std::string(b);
  };
  auto health = [&](const std::string& name) -> const proto::HealthRec* {
    auto it = r.health.find(name);
    return it == r.health.end() ? nullptr : &it->second;
  };
  // The leader's estimator, and decentralized each follower's (estimator<j>).
  for (const auto& [name, e] : r.health)
    if (name.rfind("estimator", 0) == 0 && e.missed_deadlines() > 0.01 * steps)
      v.reasons.push_back({ReasonKind::kCyclesMissed, name + " missed " + std::to_string(e.missed_deadlines()) +
                                                          " of " + std::to_string(f.steps) + " cycles (" +
                                                          percent(e.missed_deadlines() / steps) + ", above 1 %)"});
  for (std::size_t j = 0; j <= f.followers; ++j) {
    const std::string cam = "vision" + std::to_string(j), exe = "executor" + std::to_string(j);
    if (const auto* c = health(cam); c && c->published() < 0.99 * steps)
      v.reasons.push_back({ReasonKind::kFramesMissed, cam + " published " + std::to_string(c->published()) + " of " +
                                                          std::to_string(f.steps) + " frames (" +
                                                          percent(c->published() / steps) + ", below 99 %)"});
    if (const auto* x = health(exe); x && x->rejected() + x->missed_deadlines() > 0.01 * steps)
      v.reasons.push_back({x->rejected() > 0 ? ReasonKind::kCommandsRefused : ReasonKind::kCommandsLate,
                           exe + ": " + std::to_string(x->rejected()) + " commands refused and " +
                               std::to_string(x->missed_deadlines()) + " late of " + std::to_string(f.steps) +
                               " steps (" + percent((x->rejected() + x->missed_deadlines()) / steps) + ", above 1 %)"});
  }
  // Follower-steps the filters only predicted: no fresh frame pair fused (lost,
  // late or never waited for, whichever the cause).
  if (r.estimates > 0 && r.unmeasured > 0.01 * r.estimates)
    v.reasons.push_back(
        {ReasonKind::kFramesUnfused, "estimator: " + std::to_string(r.unmeasured) + " of " +
                                         std::to_string(r.estimates) + " follower-steps without a fresh frame pair (" +
                                         percent(static_cast<double>(r.unmeasured) / r.estimates) + ", above 1 %)"});
  if (!f.record_complete)
    v.reasons.push_back({ReasonKind::kRecordLossy, "record not lossless (summary.json: lossless)"});
  if (!f.lockstep)
    for (auto& [name, h] : r.hops.items())
      if (h["p50_ms"].get<double>() < -f.clock_uncertainty_ms)
        v.reasons.push_back({ReasonKind::kNegativeHop,
                             "negative hop " + name + " (p50 " + std::to_string(h["p50_ms"].get<double>()) +
                                 " ms): commands stamped before the frames of their step (not waited for), or the "
                                 "hosts' clocks disagree"});
  std::uint64_t foreign = r.recorder_foreign, security = 0, wire = 0, wire_most = 0;
  std::string wire_worst;
  for (const auto& [name, h] : r.health) {
    foreign += h.foreign();
    security += h.security_events();
    wire += h.wire_refused();
    if (h.wire_refused() > wire_most) {
      wire_most = h.wire_refused();
      wire_worst = name;
    }
  }
  // Datagrams no honest participant sends (formation/rtps/guard.h): someone on
  // the network is attacking the run, whatever the machine's load did.
  if (wire > 0)
    v.reasons.push_back({ReasonKind::kHostileTraffic,
                         std::to_string(wire) + " malformed or spoofed RTPS datagrams refused by the processes' "
                         "transport guard (most at " + wire_worst + ": " + std::to_string(wire_most) +
                         "): hostile traffic on the network (docs/security.md)"});
  if (!f.stopped_in_teardown.empty()) {
    std::string names;
    for (const auto& n : f.stopped_in_teardown) names += (names.empty() ? "" : ", ") + n;
    v.reasons.push_back({ReasonKind::kStuckInTeardown,
                         names + " did not end within 5 s of the others after the run and were stopped "
                                 "(stuck in teardown: a pinned or deadlocked DDS thread; see their logs)"});
  }
  if (foreign > 0)
    v.reasons.push_back({ReasonKind::kForeign, std::to_string(foreign) +
                                                   " samples from outside the run refused (another run's id, "
                                                   "or a command writer that is not the run's estimator)"});
  if (security > 0)
    v.reasons.push_back(
        {ReasonKind::kSecurity, std::to_string(security) + " security events (see the processes' logs)"});
  for (const auto& [topic, sources] : r.extra)
    for (const auto& [source, n] : sources)
      v.reasons.push_back({ReasonKind::kForgedExtras,
                           std::to_string(n) + " " + topic + " samples in the record carry " +
                               owner_of(topic, source).value_or("source " + std::to_string(source)) +
                               "'s source id but no process of the run wrote them (forged extras, not losses)"});
  for (const auto& [topic, n] : r.forged_health)
    v.reasons.push_back({ReasonKind::kForgedHealth,
                         std::to_string(n) + " heartbeats on " + topic + " claimed another process's counters"});
  for (auto& why : v.reasons) why.timing = is_deadline(why.kind) && !f.faults_injected;
  return v;
}

}  // namespace formation::cli
