#include "formation/core/delayed_fusion.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace formation::core {

DelayAwareEkf::DelayAwareEkf(const FollowerEkf& filter, std::size_t history, std::size_t step)
    : f_(filter), first_(step), slots_(history + 1) {
  assert(history >= 1);
  slots_.push_back(Slot{f_.state(), f_.covariance(), std::nullopt});
}

DelayAwareEkf::Fusion DelayAwareEkf::fuse(std::size_t taken_at, const Output& y) {
  const std::size_t now = step();
  if (taken_at > now) return Fusion::kFuture;
  if (taken_at < first_) {
    ++stats_.too_old;
    return Fusion::kTooOld;
  }
  Slot& slot = slots_[taken_at - first_];
  if (slot.y) {
    ++stats_.duplicate;
    return Fusion::kDuplicate;
  }
  if (taken_at == now) {
    // On time: exactly the plain filter's update.
    const bool ok = f_.update(y).status == UpdateStatus::kApplied;
    if (ok) slot.y = y;
    ++stats_.on_time;
    return ok ? Fusion::kFused : Fusion::kSingular;
  }
  // Late: back to the prior of its step, fuse there, and redo every step since.
  slot.y = y;
  const bool ok = replay(taken_at - first_);
  ++stats_.late;
  return ok ? Fusion::kFused : Fusion::kSingular;
}

bool DelayAwareEkf::replay(std::size_t start) {
  f_.reset(slots_[start].prior_s, slots_[start].prior_p);
  bool fused = true;
  for (std::size_t i = start; i < slots_.size(); ++i) {
    Slot& s = slots_[i];
    if (i > start) {
      s.prior_s = f_.state();
      s.prior_p = f_.covariance();
    }
    if (s.y && f_.update(*s.y).status != UpdateStatus::kApplied) {
      s.y.reset();
      if (i == start) fused = false;
    }
    if (i + 1 < slots_.size()) {
      f_.predict(input_matrix(f_.state(), f_.params().d), s.u_f, s.u_l);
      ++stats_.replayed_steps;
    }
  }
  return fused;
}

bool DelayAwareEkf::revise_follower_input(std::size_t from, const Velocity& u_f) {
  return revise_input_from(from, &Slot::u_f, u_f);
}

bool DelayAwareEkf::revise_leader_input(std::size_t from, const Velocity& u_l) {
  return revise_input_from(from, &Slot::u_l, u_l);
}

bool DelayAwareEkf::revise_input_from(std::size_t from, Velocity Slot::*which, const Velocity& u) {
  const std::size_t now = step();
  if (from >= now) return true;  // no time update taken yet from there
  const bool whole = from >= first_;
  const std::size_t start = whole ? from - first_ : 0;
  for (std::size_t i = start; i + 1 < slots_.size(); ++i) slots_[i].*which = u;
  replay(start);
  return whole;
}

DelayAwareEkf::Revision DelayAwareEkf::revise_applied(std::size_t at, const std::optional<Velocity>& u_f,
                                                      const std::optional<Velocity>& u_l, double tol) {
  assert((!u_f || u_f->allFinite()) && (!u_l || u_l->allFinite()) && "reports are checked on receipt");
  if (at >= step()) return Revision::kNotYet;
  if (at < first_) return Revision::kTooOld;
  Slot& slot = slots_[at - first_];
  auto differs = [tol](const std::optional<Velocity>& u, const Velocity& had) {
    return u && ((*u - had).cwiseAbs().array() > tol).any();
  };
  const bool f = differs(u_f, slot.u_f), l = differs(u_l, slot.u_l);
  if (!f && !l) return Revision::kUnchanged;
  if (f) slot.u_f = *u_f;
  if (l) slot.u_l = *u_l;
  replay(at - first_);
  ++stats_.revised;
  return Revision::kRevised;
}

void DelayAwareEkf::reset(const State& s0, const Eigen::Matrix3d& p0, std::size_t step) {
  f_.reset(s0, p0);
  first_ = step;
  slots_.clear();
  slots_.push_back(Slot{f_.state(), f_.covariance(), std::nullopt});
}

Linearization DelayAwareEkf::predict(const InputMatrix& g, const Velocity& u_f, const Velocity& u_l) {
  slots_.back().u_f = u_f;
  slots_.back().u_l = u_l;
  const Linearization lin = f_.predict(g, u_f, u_l);
  first_ += slots_.full();  // the oldest slot makes way
  slots_.push_back(Slot{f_.state(), f_.covariance(), std::nullopt});
  return lin;
}

std::size_t revise_applied(DelayAwareEkf& filter, const std::vector<AppliedReport>& follower,
                           const std::vector<AppliedReport>& leader) {
  std::size_t revised = 0, a = 0, b = 0;
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  while (a < follower.size() || b < leader.size()) {
    const std::size_t m =
        std::min(a < follower.size() ? follower[a].step : kNone, b < leader.size() ? leader[b].step : kNone);
    std::optional<Velocity> uf, ul;
    if (a < follower.size() && follower[a].step == m) uf = follower[a++].u;
    if (b < leader.size() && leader[b].step == m) ul = leader[b++].u;
    revised += filter.revise_applied(m, uf, ul) == DelayAwareEkf::Revision::kRevised;
  }
  return revised;
}

std::size_t action_lag(double delay, double tc) {
  return static_cast<std::size_t>(std::max(0.0, std::ceil(delay / tc - 0.5)));
}

void InputDelay::issue(const Velocity& u) {
  // Only the last lag + 1 commands can still be applied at or after the current step.
  first_ += issued_.full();
  issued_.push_back(u);
}

Velocity InputDelay::applied(std::size_t m) const {
  if (m < lag_) return Velocity::Zero();
  const std::size_t i = m - lag_;
  assert(i >= first_ && "the input of a step long past");
  return i - first_ < issued_.size() ? issued_[i - first_] : issued_.back();
}

State forecast(const State& s, std::size_t k, const InputDelay& follower, const InputDelay& leader, double d, double tc,
               Discretization how) {
  State x = s;
  for (std::size_t m = k; m < k + follower.lag(); ++m)
    x = relative_step(x, follower.applied(m), leader.applied(m), d, tc, how);
  return x;
}

}  // namespace formation::core
