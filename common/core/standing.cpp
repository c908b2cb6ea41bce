#include "formation/core/standing.h"

#include <cassert>

namespace formation::core {

FollowerStanding::FollowerStanding(std::size_t settle_steps, double settle_range_sd)
    : settle_steps_(settle_steps), settle_range_sd_(settle_range_sd) {
  assert(settle_range_sd > 0.0 && settle_range_sd <= 1.0);
}

FollowerStanding::Change FollowerStanding::on_cycle(std::size_t k, bool silent, bool measurement_in) {
  if (silent && !lost_) {
    lost_ = true;
    settle_until_.reset();
    return Change::kLost;
  }
  if (!silent && lost_ && measurement_in) {
    lost_ = false;
    settle_until_ = k + settle_steps_;
    return Change::kBack;
  }
  return Change::kNone;
}

FollowerStanding::Change FollowerStanding::on_filtered(std::size_t k, const FollowerEkf& filter) {
  if (!settle_until_) return Change::kNone;
  const bool settled = range_settled(filter, settle_range_sd_);
  if (!settled && k < *settle_until_) return Change::kNone;
  settle_until_.reset();
  return settled ? Change::kSettled : Change::kSettleTimedOut;
}

}  // namespace formation::core
