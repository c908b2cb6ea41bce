#include "formation/loop/active_sensing.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "formation/core/angles.h"
#include "formation/core/observability.h"

namespace formation::loop {
namespace {

/// Steps of a candidate's prediction over the horizon.
constexpr int kPredictionSteps = 10;
/// Excitations tried, evenly over [-max_excitation, max_excitation].
constexpr int kCandidates = 7;
constexpr double kReturnDamping = 0.7;

double relative_range_variance(const core::FollowerEkf& f) {
  const double rho = std::max(f.state()(0), f.params().min_range);
  return f.covariance()(0, 0) / (rho * rho);
}

}  // namespace

std::optional<std::string> ActiveSensingConfig::validate(double tc) const {
  const std::string p = "leader.active_sensing.";
  if (!enabled()) return std::nullopt;
  if (!(det_j_threshold >= 0 && std::isfinite(det_j_threshold))) return p + "det_j_threshold must be >= 0 [1/(m s)]";
  if (!(on_range_sd > 0 && on_range_sd <= 1)) return p + "on_range_sd must be in (0, 1]";
  if (!(off_range_sd > 0 && off_range_sd <= on_range_sd)) return p + "off_range_sd must be in (0, on_range_sd]";
  if (!(max_excitation > 0 && std::isfinite(max_excitation))) return p + "max_excitation must be > 0 [rad/s]";
  if (!(corridor > 0 && std::isfinite(corridor))) return p + "corridor must be > 0 [m]";
  if (!(heading_bound > 0 && heading_bound < core::kPi / 2)) return p + "heading_bound must be in (0, pi/2) [rad]";
  if (!(return_bandwidth > 0 && std::isfinite(return_bandwidth))) return p + "return_bandwidth must be > 0 [rad/s]";
  if (policy == Policy::kWeave && !(weave_period >= 4 * tc && std::isfinite(weave_period)))
    return p + "weave_period must be at least 4 control periods [s]";
  if (policy == Policy::kRecedingHorizon) {
    if (!(replan >= tc && std::isfinite(replan))) return p + "replan must be at least one control period [s]";
    if (!(horizon >= replan && std::isfinite(horizon))) return p + "horizon must be at least replan [s]";
    if (!(deviation_weight >= 0 && std::isfinite(deviation_weight))) return p + "deviation_weight must be >= 0";
  }
  return std::nullopt;
}

double ActiveSensingStats::cross_track_rms() const { return steps ? std::sqrt(cross_track_sq / steps) : 0.0; }
double ActiveSensingStats::path_length_ratio() const {
  // Speed unchanged, a weaving leader covers as much ground but falls behind
  // its plan: the ratio of its path to the planned ground it covered.
  const double covered = planned_length + along_track;
  return covered > 0 ? flown_length / covered : 1.0;
}
double ActiveSensingStats::on_fraction() const { return steps ? static_cast<double>(on_steps) / steps : 0.0; }

ActiveSensing::ActiveSensing(const ActiveSensingConfig& config, double tc, const core::ControllerConfig& ctrl,
                             const core::Pose& start)
    : cfg_(config), tc_(tc), ctrl_(ctrl), planned_(start), flown_(start) {
  assert(!config.validate(tc));
}

double ActiveSensing::cross_track() const {
  return -std::sin(planned_.theta) * (flown_.x - planned_.x) + std::cos(planned_.theta) * (flown_.y - planned_.y);
}

double ActiveSensing::heading_error() const { return core::wrap_angle(flown_.theta - planned_.theta); }

double ActiveSensing::steer_back(double v, double cross, double heading) const {
  // e_theta' = excitation, e_y' ~ v sin(e_theta): a second-order loop on the
  // cross-track, heading as its rate (none of it at a standstill).
  const double wn = cfg_.return_bandwidth;
  double u = -2 * kReturnDamping * wn * heading;
  if (std::abs(v) > 1e-3) u -= wn * wn * cross / v;
  return u;
}

double ActiveSensing::choose(const core::Velocity& planned, const std::vector<FollowerOutlook>& followers) const {
  const double dt = cfg_.horizon / kPredictionSteps, a = cfg_.max_excitation, v = planned(0);
  // How far beyond its limits a command asks a follower (0 within them).
  auto excess = [&](const core::Velocity& u) {
    return std::max({0.0, std::abs(u(0)) / cfg_.follower_limits(0) - 1, std::abs(u(1)) / cfg_.follower_limits(1) - 1});
  };
  struct Candidate {
    double excitation, cost, excess;
    bool inside;
  };
  std::vector<Candidate> candidates;
  for (int c = 0; c < kCandidates; ++c) {
    const double excitation = -a + 2 * a * c / (kCandidates - 1);
    double cross = cross_track(), heading = heading_error(), cost = 0.0, worst = 0.0;
    bool inside = true;
    std::vector<core::FollowerEkf> filters;
    for (const auto& f : followers) {
      if (!f.driven) continue;
      core::EkfParams p = f.filter->params();
      p.tc = dt;  // coarse steps: what matters is the trend of P, not its detail
      filters.emplace_back(p, f.filter->state(), f.filter->covariance());
    }
    for (int n = 0; n < kPredictionSteps; ++n) {
      const double turn = std::clamp(excitation + steer_back(v, cross, heading), -a, a);
      const core::Velocity ul(v, planned(1) + turn);
      std::size_t i = 0;
      for (const auto& f : followers) {
        if (!f.driven) continue;
        core::FollowerEkf& e = filters[i++];
        const core::Velocity uf = ctrl_.command(e.state(), f.desired, core::Setpoint::Zero(), ul);
        worst = std::max(worst, excess(uf));
        e.predict(uf, ul);
        // Its measurement at the predicted state: the covariance update does
        // not depend on the value, only on where the state is.
        e.update(core::Output(e.state()(1), e.state()(2)));
      }
      cross += v * std::sin(heading) * dt;
      heading += turn * dt;
      inside = inside && std::abs(cross) <= cfg_.corridor && std::abs(heading) <= cfg_.heading_bound;
    }
    // The log: a variance halved is worth the same whether it is large or small.
    for (const auto& e : filters) cost += std::log(relative_range_variance(e));
    cost += cfg_.deviation_weight * (cross / cfg_.corridor) * (cross / cfg_.corridor);
    candidates.push_back({excitation, cost, worst, inside});
  }
  // The plan's own demand on the followers (the zero excitation, the middle candidate) bounds the others'.
  const double allowed = candidates[kCandidates / 2].excess;
  double best = 0.0, best_cost = std::numeric_limits<double>::infinity();
  for (const Candidate& c : candidates) {
    if (!c.inside || c.excess > allowed || !(c.cost < best_cost)) continue;
    best_cost = c.cost;
    best = c.excitation;
  }
  return best;  // 0 (only steering back) when every candidate leaves the corridor
}

core::Velocity ActiveSensing::command(const core::Velocity& planned, const std::vector<FollowerOutlook>& followers) {
  // On when the plan leaves a driven follower's range unobservable or its range
  // is uncertain; off when the plan observes all and none is (hysteresis).
  double worst = 0.0;
  bool unobservable = false;
  for (const auto& f : followers) {
    if (!f.driven) continue;
    worst = std::max(worst, std::sqrt(relative_range_variance(*f.filter)));
    const core::State& s = f.filter->state();
    const core::Velocity uf = ctrl_.command(s, f.desired, core::Setpoint::Zero(), planned);
    unobservable = unobservable || std::abs(core::det_jbar(s, uf, planned, ctrl_.config().d)) < cfg_.det_j_threshold;
  }
  const bool was_on = on_;
  on_ = unobservable || (on_ ? worst > cfg_.off_range_sd : worst > cfg_.on_range_sd);
  if (on_ && !was_on) on_steps_ = since_plan_ = 0;
  const double v = planned(0), cross = cross_track(), heading = heading_error();
  double excitation = 0.0;
  if (on_ && std::abs(cross) <= cfg_.corridor && std::abs(heading) <= cfg_.heading_bound) {
    if (cfg_.policy == ActiveSensingConfig::Policy::kWeave) {
      excitation = cfg_.max_excitation * std::cos(core::kTwoPi * on_steps_ * tc_ / cfg_.weave_period);
    } else {
      const auto every = static_cast<std::uint64_t>(std::llround(cfg_.replan / tc_));
      if (since_plan_ % std::max<std::uint64_t>(every, 1) == 0) excitation_ = choose(planned, followers);
      excitation = excitation_;
      ++since_plan_;
    }
  }
  if (on_) ++on_steps_;
  const double turn = std::clamp(excitation + steer_back(v, cross, heading), -cfg_.max_excitation, cfg_.max_excitation);
  const core::Velocity flown(v, planned(1) + turn);
  last_ = {planned, planned_, cross, on_};
  advance(planned, flown);
  stats_.on_steps += on_;
  return flown;
}

void ActiveSensing::hold() {
  last_ = {core::Velocity::Zero(), planned_, cross_track(), false};
  advance(core::Velocity::Zero(), core::Velocity::Zero());
}

void ActiveSensing::advance(const core::Velocity& planned, const core::Velocity& flown) {
  planned_ = core::unicycle_step(planned_, planned, tc_);
  flown_ = core::unicycle_step(flown_, flown, tc_);
  ++stats_.steps;
  const double e = cross_track();
  stats_.cross_track_sq += e * e;
  stats_.along_track =
      std::cos(planned_.theta) * (flown_.x - planned_.x) + std::sin(planned_.theta) * (flown_.y - planned_.y);
  stats_.planned_length += std::abs(planned(0)) * tc_;
  stats_.flown_length += std::abs(flown(0)) * tc_;
}

}  // namespace formation::loop
