#include "formation/loop/command_hold.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace formation::loop {

CommandHold::CommandHold(double v_max, double omega_max, double timeout, double start)
    : v_max_(v_max), omega_max_(omega_max), watchdog_(timeout, start) {
  assert(v_max > 0.0 && omega_max > 0.0);
}

CommandHold::Offer CommandHold::offer(std::size_t step, const core::Velocity& u, double at) {
  if (!std::isfinite(u(0)) || !std::isfinite(u(1)) || !std::isfinite(at)) {
    ++refused_;
    return Offer::kInvalid;
  }
  if ((newest_ && step <= *newest_) || (refuse_before_ && step < *refuse_before_)) {
    ++refused_;
    return newest_ && step == *newest_ ? Offer::kDuplicate : Offer::kStale;
  }
  newest_ = step;
  pending_.emplace_back(step, u);
  ++accepted_;
  watchdog_.arrived(at);
  return Offer::kAccepted;
}

CommandHold::Applied CommandHold::for_step(std::size_t k, double t_end) {
  bool on_time = false, taken = false;
  core::Velocity u = core::Velocity::Zero();
  while (!pending_.empty() && pending_.front().first <= k) {
    on_time = pending_.front().first == k;
    u = pending_.front().second;
    taken = true;
    pending_.pop_front();
  }
  if (taken) {
    const core::Velocity s(std::clamp(u(0), -v_max_, v_max_), std::clamp(u(1), -omega_max_, omega_max_));
    in_force_saturated_ = s != u;
    in_force_ = s;
  }
  Applied a = apply(t_end);
  a.on_time = on_time;
  return a;
}

CommandHold::Applied CommandHold::newest(double t) {
  if (!pending_.empty()) return for_step(pending_.back().first, t);
  return apply(t);
}

CommandHold::Applied CommandHold::apply(double t_end) {
  Applied a;
  a.u = watchdog_.guard(in_force_, t_end);
  a.stopped = watchdog_.stopped();
  a.saturated = !a.stopped && in_force_saturated_;
  saturated_steps_ += a.saturated;
  return a;
}

void CommandHold::restart(std::size_t first, double t) {
  watchdog_.reset(t);
  refuse_before_ = first;
  // A restarted executor has nothing in force and nothing older than its first step.
  in_force_ = core::Velocity::Zero();
  in_force_saturated_ = false;
  while (!pending_.empty() && pending_.front().first < first) pending_.pop_front();
}

}  // namespace formation::loop
