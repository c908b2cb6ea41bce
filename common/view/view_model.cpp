#include "formation/view/view_model.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "formation/core/nees.h"

namespace formation::view {
namespace {

constexpr double kSameTime = 1e-4;      // [s] two stamps of one control step (both k * Tc)
constexpr std::size_t kRecentPoses = 256;  // per robot: > 2 s at 100 Hz, the longest an estimate waits
constexpr double kGiveUp = 0.5;         // [s, sim] an estimate whose poses never came is charted without truth
constexpr std::size_t kPending = 256;

core::Pose pose_of(const pb::PoseRec& r) { return {r.x(), r.y(), r.theta()}; }

Eigen::Vector2d along(const core::Pose& leader, double rho, double psi) {
  const double a = leader.theta + psi;
  return {leader.x + rho * std::cos(a), leader.y + rho * std::sin(a)};
}

nlohmann::json xy(const Eigen::Vector2d& p) { return {{"x", p.x()}, {"y", p.y()}}; }
nlohmann::json number_or_null(const std::optional<double>& v) {
  return v && std::isfinite(*v) ? nlohmann::json(*v) : nlohmann::json();
}

}  // namespace

Ellipse covariance_ellipse(const Eigen::Vector2d& centre, const Eigen::Matrix2d& cov, double k_sigma) {
  const Eigen::Matrix2d sym = 0.5 * (cov + cov.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(sym);
  // Eigenvalues ascending: the major axis is the second eigenvector.
  const Eigen::Vector2d ev = es.eigenvalues().cwiseMax(0.0);
  const Eigen::Vector2d major = es.eigenvectors().col(1);
  Ellipse e;
  e.centre = centre;
  e.a = k_sigma * std::sqrt(ev(1));
  e.b = k_sigma * std::sqrt(ev(0));
  e.angle = std::atan2(major.y(), major.x());
  return e;
}

Eigen::Matrix2d placement_jacobian(const core::Pose& leader, double rho, double psi) {
  const double a = leader.theta + psi, c = std::cos(a), s = std::sin(a);
  Eigen::Matrix2d j;
  j << c, -rho * s, s, rho * c;
  return j;
}

PlacedEstimate place_estimate(const core::Pose& leader, double rho, double psi, const Eigen::Matrix3d& p) {
  const Eigen::Matrix2d j = placement_jacobian(leader, rho, psi);
  PlacedEstimate out;
  out.marker = along(leader, rho, psi);
  out.covariance = j * p.topLeftCorner<2, 2>() * j.transpose();
  return out;
}

std::optional<std::string> ViewModelOptions::validate() const {
  if (!(trail_step > 0)) return "trail_step must be > 0 s";
  if (!(chart_step > 0)) return "chart_step must be > 0 s";
  if (history == 0) return "history must keep at least one point";
  if (!(alive_within > 0)) return "alive_within must be > 0 s";
  if (trail_points == 0) return "trail_points must be > 0";
  return std::nullopt;
}

ViewModel::ViewModel(ViewModelOptions options) : opt_(options) { assert(!opt_.validate()); }

void ViewModel::ingest(const pb::RecordEntry& e, std::int64_t wall_ns) {
  switch (e.kind_case()) {
    case pb::RecordEntry::kPose:
      on_pose(e.pose());
      break;
    case pb::RecordEntry::kEstimate:
      on_estimate(e.estimate());
      break;
    case pb::RecordEntry::kLeaderInput:
      on_leader_input(e.leader_input());
      break;
    case pb::RecordEntry::kSetpoint:
      max_follower_ = std::max(max_follower_, e.setpoint().follower());
      break;
    case pb::RecordEntry::kHealth: {
      const auto& h = e.health();
      ProcessView& p = processes_[h.topic()];
      p.topic = h.topic();
      p.role = h.role();
      p.t = h.stamp().sim_time();
      p.wall_ns = wall_ns;
      p.published = h.published();
      p.received = h.received();
      p.missed_deadlines = h.missed_deadlines();
      p.safety_events = h.safety_events();
      p.rejected = h.rejected();
      break;
    }
    default:
      break;
  }
}

void ViewModel::on_pose(const pb::PoseRec& r) {
  const double t = r.stamp().sim_time();
  if (!std::isfinite(t) || !core::is_plausible(pose_of(r))) return;  // nothing to draw
  latest_ = std::max(latest_, t);
  if (r.robot() > 0) max_follower_ = std::max(max_follower_, r.robot());
  RobotView v{r.robot(), t, pose_of(r)};
  auto it = robots_.find(r.robot());
  if (it == robots_.end() || it->second.t <= t) robots_[r.robot()] = v;
  auto& ring = recent_[r.robot()];
  ring.push_back(v);
  if (ring.size() > kRecentPoses) ring.pop_front();
  auto last = last_trail_.find(r.robot());
  if (last == last_trail_.end() || t - last->second >= opt_.trail_step - 1e-9 || t < last->second) {
    last_trail_[r.robot()] = t;
    push(HistoryPoint::Kind::kTrail, r.robot(), t, v.pose.x, v.pose.y, v.pose.theta);
    auto& trail = trails_[r.robot()];
    trail.emplace_back(v.pose.x, v.pose.y);
    if (trail.size() > opt_.trail_points) trail.pop_front();
  }
  resolve_pending();
}

void ViewModel::on_leader_input(const pb::LeaderInputRec& r) {
  const double t = r.stamp().sim_time();
  const core::Pose planned{r.planned_x(), r.planned_y(), r.planned_theta()};
  if (!std::isfinite(t) || !std::isfinite(r.v()) || !std::isfinite(r.omega())) return;  // nothing to show
  if (r.active() &&
      !(core::is_plausible(planned) && std::isfinite(r.planned_omega()) && std::isfinite(r.cross_track())))
    return;
  latest_ = std::max(latest_, t);
  if (leader_input_ && leader_input_->t > t) return;  // an older one, late
  leader_input_ =
      LeaderInputView{t, r.v(), r.omega(), r.active(), r.excitation_on(), r.planned_omega(), planned, r.cross_track()};
  if (!r.active()) return;
  if (!last_planned_ || t - *last_planned_ >= opt_.trail_step - 1e-9) {
    last_planned_ = t;
    push(HistoryPoint::Kind::kPlanned, 0, t, planned.x, planned.y, planned.theta);
    planned_trail_.emplace_back(planned.x, planned.y);
    if (planned_trail_.size() > opt_.trail_points) planned_trail_.pop_front();
  }
}

void ViewModel::on_estimate(const pb::EstimateRec& r) {
  const double t = r.stamp().sim_time();
  if (r.follower() == 0 || !std::isfinite(t)) return;
  max_follower_ = std::max(max_follower_, r.follower());
  latest_ = std::max(latest_, t);
  EstimateView e;
  e.follower = r.follower();
  e.t = t;
  e.rho = r.rho();
  e.psi = r.psi();
  e.beta = r.beta();
  if (r.covariance_size() == 9)
    for (int i = 0; i < 9; ++i) e.covariance(i / 3, i % 3) = r.covariance(i);
  e.det_j = r.det_j();
  if (r.nees_valid()) e.nees = r.nees();
  e.observable = r.observable();
  e.lost = r.lost();
  e.held = r.held();
  e.measured = r.measured();
  e.marker_offset = r.marker_offset();
  e.rho_des = r.rho_des();
  e.psi_des = r.psi_des();
  // Placed now if the leader's pose of that step is here; provisionally on the
  // newest leader pose otherwise (resolve_pending places it exactly).
  const core::Pose* leader = pose_at(0, t);
  if (!leader && robots_.count(0)) leader = &robots_.at(0).pose;
  if (leader) {
    e.placed = place_estimate(*leader, e.rho, e.psi, e.covariance);
    e.ellipse = covariance_ellipse(e.placed->marker, e.placed->covariance, 2.0);
    e.slot = along(*leader, e.rho_des, e.psi_des);
  }
  auto it = estimates_.find(e.follower);
  if (it == estimates_.end() || it->second.t <= t) estimates_[e.follower] = e;
  auto& q = pending_[e.follower];
  q.push_back(e);
  if (q.size() > kPending) q.pop_front();
  resolve_pending();
}

const core::Pose* ViewModel::pose_at(std::uint32_t robot, double t) const {
  auto it = recent_.find(robot);
  if (it == recent_.end()) return nullptr;
  for (auto p = it->second.rbegin(); p != it->second.rend(); ++p)
    if (std::abs(p->t - t) < kSameTime) return &p->pose;
  return nullptr;
}

void ViewModel::resolve_pending() {
  const auto newest = [&](std::uint32_t robot) {
    auto it = robots_.find(robot);
    return it == robots_.end() ? -std::numeric_limits<double>::infinity() : it->second.t;
  };
  for (auto& [f, q] : pending_) {
    while (!q.empty()) {
      EstimateView e = q.front();
      const core::Pose* leader = pose_at(0, e.t);
      const core::Pose* follower = pose_at(f, e.t);
      const bool complete = leader && follower;
      // Without its poses after kGiveUp of newer ones, it is charted without truth.
      const bool hopeless = !complete && newest(0) > e.t + kGiveUp && newest(f) > e.t + kGiveUp;
      const bool stale = !complete && latest_ > e.t + 4 * kGiveUp;
      if (!complete && !hopeless && !stale) break;
      q.pop_front();
      if (leader) {
        e.placed = place_estimate(*leader, e.rho, e.psi, e.covariance);
        e.ellipse = covariance_ellipse(e.placed->marker, e.placed->covariance, 2.0);
        e.slot = along(*leader, e.rho_des, e.psi_des);
      }
      if (complete) {
        const core::State s = core::relative_state(*leader, *follower, e.marker_offset);
        e.truth = core::marker_position(*follower, e.marker_offset);
        e.range_error = e.rho - s(0);
      }
      auto cur = estimates_.find(f);
      if (cur != estimates_.end() && std::abs(cur->second.t - e.t) < kSameTime) cur->second = e;
      auto last = last_chart_.find(f);
      if (last == last_chart_.end() || e.t - last->second >= opt_.chart_step - 1e-9 || e.t < last->second) {
        last_chart_[f] = e.t;
        const double nan = std::numeric_limits<double>::quiet_NaN();
        push(HistoryPoint::Kind::kChart, f, e.t, e.det_j, e.nees.value_or(nan), e.range_error.value_or(nan));
      }
    }
  }
}

void ViewModel::push(HistoryPoint::Kind kind, std::uint32_t id, double t, double a, double b, double c) {
  HistoryPoint p;
  p.seq = ++seq_;
  p.kind = kind;
  p.id = id;
  p.t = t;
  p.v[0] = a;
  p.v[1] = b;
  p.v[2] = c;
  history_.push_back(p);
  if (history_.size() > opt_.history) history_.pop_front();
}

const std::deque<Eigen::Vector2d>& ViewModel::trail(std::uint32_t robot) const {
  static const std::deque<Eigen::Vector2d> kNone;
  auto it = trails_.find(robot);
  return it == trails_.end() ? kNone : it->second;
}

bool ViewModel::alive(const ProcessView& p, std::int64_t wall_ns) const {
  return static_cast<double>(wall_ns - p.wall_ns) * 1e-9 <= opt_.alive_within;
}

std::vector<HistoryPoint> ViewModel::history_since(std::uint64_t after, std::size_t max) const {
  std::vector<HistoryPoint> out;
  if (history_.empty() || after >= history_.back().seq) return out;
  // seq is contiguous in the deque: index by difference.
  const std::uint64_t first = history_.front().seq;
  std::size_t i = after < first ? 0 : static_cast<std::size_t>(after - first + 1);
  // At most max, the newest ones (a page that joins late wants the recent past).
  if (history_.size() - i > max) i = history_.size() - max;
  out.assign(history_.begin() + static_cast<std::ptrdiff_t>(i), history_.end());
  return out;
}

std::string ViewModel::frame_json(std::uint64_t* cursor, std::int64_t wall_ns, std::size_t max_history) const {
  nlohmann::json j;
  j["t"] = latest_;
  auto& robots = j["robots"] = nlohmann::json::array();
  for (const auto& [id, r] : robots_)
    robots.push_back({{"id", id}, {"t", r.t}, {"x", r.pose.x}, {"y", r.pose.y}, {"theta", r.pose.theta}});
  auto& est = j["estimates"] = nlohmann::json::array();
  for (const auto& [f, e] : estimates_) {
    nlohmann::json x = {{"follower", f},
                        {"t", e.t},
                        {"rho", e.rho},
                        {"psi", e.psi},
                        {"beta", e.beta},
                        {"sd_rho", std::sqrt(std::max(0.0, e.covariance(0, 0)))},
                        {"det_j", e.det_j},
                        {"nees", number_or_null(e.nees)},
                        {"observable", e.observable},
                        {"lost", e.lost},
                        {"held", e.held},
                        {"range_error", number_or_null(e.range_error)}};
    if (e.placed) x["marker"] = xy(e.placed->marker);
    if (e.ellipse) x["ellipse"] = {{"a", e.ellipse->a}, {"b", e.ellipse->b}, {"angle", e.ellipse->angle}};
    if (e.slot) x["slot"] = xy(*e.slot);
    if (e.truth) x["truth"] = xy(*e.truth);
    est.push_back(x);
  }
  if (leader_input_) {
    const LeaderInputView& l = *leader_input_;
    nlohmann::json li = {{"t", l.t}, {"v", l.v}, {"omega", l.omega}, {"active", l.active}};
    if (l.active) {
      li["excitation_on"] = l.excitation_on;
      li["excitation"] = l.omega - l.planned_omega;  // with the steering back
      li["cross_track"] = l.cross_track;
      li["planned"] = {{"x", l.planned_pose.x}, {"y", l.planned_pose.y}, {"theta", l.planned_pose.theta}};
    }
    j["leader_input"] = li;
  }
  auto& procs = j["processes"] = nlohmann::json::array();
  for (const auto& [topic, p] : processes_)
    procs.push_back({{"topic", topic},
                     {"role", p.role},
                     {"t", p.t},
                     {"alive", alive(p, wall_ns)},
                     {"age", static_cast<double>(wall_ns - p.wall_ns) * 1e-9},
                     {"published", p.published},
                     {"received", p.received},
                     {"missed_deadlines", p.missed_deadlines},
                     {"safety_events", p.safety_events}});
  static const core::NeesBand band = core::nees_band(1, 3);  // a chi-square quantile: once, not per frame
  j["nees_band"] = {band.lo, band.hi};
  auto& hist = j["history"] = nlohmann::json::array();
  const std::uint64_t after = cursor ? *cursor : 0;
  for (const HistoryPoint& p : history_since(after, max_history)) {
    nlohmann::json row = {static_cast<int>(p.kind), p.id, p.t};
    for (double v : p.v) row.push_back(std::isfinite(v) ? nlohmann::json(v) : nlohmann::json());
    hist.push_back(std::move(row));
  }
  if (cursor) *cursor = seq_;
  return j.dump();
}

}  // namespace formation::view
