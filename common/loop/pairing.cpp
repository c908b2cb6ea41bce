#include "formation/loop/pairing.h"

#include <cassert>

namespace formation::loop {

MeasurementPairing::MeasurementPairing(Rule rule, std::size_t history) : rule_(rule), history_(history) {
  assert(history >= 1);
}

void MeasurementPairing::leader_half(std::size_t step, double psi, double xi) {
  if (rule_ == Rule::kByStep) {
    auto& h = parts_[step];
    if (h.leader) {
      ++stale_;
      return;
    }
    h.leader = std::make_pair(psi, xi);
    return;
  }
  if (leader_at_ && step <= leader_at_->step) {
    ++stale_;
    return;
  }
  unpaired_ += leader_at_ && leader_at_->fresh;
  leader_at_ = Half{step, true};
  leader_ = {psi, xi};
}

void MeasurementPairing::follower_half(std::size_t step, double eta) {
  if (rule_ == Rule::kByStep) {
    auto& h = parts_[step];
    if (h.eta) {
      ++stale_;
      return;
    }
    h.eta = eta;
    return;
  }
  if (eta_at_ && step <= eta_at_->step) {
    ++stale_;
    return;
  }
  unpaired_ += eta_at_ && eta_at_->fresh;
  eta_at_ = Half{step, true};
  eta_ = eta;
}

MeasurementPairing::Taken MeasurementPairing::take(std::size_t k) {
  Taken out;
  if (rule_ == Rule::kNewest) {
    if (leader_at_ && eta_at_ && leader_at_->fresh && eta_at_->fresh) {
      out.newest = core::output_from_view_angles(leader_.first, leader_.second, eta_);
      leader_at_->fresh = eta_at_->fresh = false;
    }
    return out;
  }
  for (auto it = parts_.begin(); it != parts_.end();) {
    if (it->first > k) break;  // not the filter's yet
    if (it->second.leader && it->second.eta) {
      const auto& [psi, xi] = *it->second.leader;
      out.by_step.emplace_back(it->first, core::output_from_view_angles(psi, xi, *it->second.eta));
      it = parts_.erase(it);
    } else if (it->first + history_ < k) {
      ++unpaired_;  // the other half never came in time
      it = parts_.erase(it);
    } else {
      ++it;
    }
  }
  return out;
}

}  // namespace formation::loop
