#include "formation/loop/pairing.h"

#include <cassert>

namespace formation::loop {

MeasurementPairing estimator_pairing(bool delay_aware, std::size_t history) {
  return MeasurementPairing(delay_aware ? MeasurementPairing::Rule::kByStep : MeasurementPairing::Rule::kNewest,
                            history);
}

MeasurementPairing::MeasurementPairing(Rule rule, std::size_t history) : rule_(rule), history_(history) {
  assert(history >= 1);
}

template <class V>
void MeasurementPairing::offer(std::size_t step, const V& value, std::optional<V> Halves::*by_step,
                               std::optional<Half>& newest_at, V& newest) {
  if (rule_ == Rule::kByStep) {
    std::optional<V>& slot = parts_[step].*by_step;
    if (slot) {
      ++stale_;
      return;
    }
    slot = value;
    return;
  }
  if (newest_at && step <= newest_at->step) {
    ++stale_;
    return;
  }
  unpaired_ += newest_at && newest_at->fresh;
  newest_at = Half{step, true};
  newest = value;
}

void MeasurementPairing::leader_half(std::size_t step, double psi, double xi) {
  offer(step, std::make_pair(psi, xi), &Halves::leader, leader_at_, leader_);
}

void MeasurementPairing::follower_half(std::size_t step, double eta) {
  offer(step, eta, &Halves::eta, eta_at_, eta_);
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
