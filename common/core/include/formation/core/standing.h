#pragma once
// A follower's standing with the estimator/controller (beyond the paper, which
// has no faults; docs/model-notes.md, "A follower lost, and back"): tracked
// (the law drives it), lost (its camera, the leader's or its executor fell
// silent: it is told to stop while its filter keeps predicting), or settling
// (back from lost, its filter re-initialised with the range unobserved: it
// stands until the leader's motion has made the range observable, or a limit
// has passed). Steps are control periods; the caller owns the filter and acts
// on the changes this reports.

#include <cstddef>
#include <optional>

#include "formation/core/ekf.h"

namespace formation::core {

class FollowerStanding {
 public:
  enum class Change {
    kNone,
    kLost,            ///< fell silent: stop it
    kBack,            ///< heard again with a fresh measurement: re-initialise its filter from it; it settles
    kSettled,         ///< its range is known well enough (range_settled): the law takes it
    kSettleTimedOut,  ///< settle_steps have passed unsettled: the law takes it anyway
  };

  /// settle_steps: the longest a follower back from lost stands [control
  /// steps]; settle_range_sd in (0, 1]: range_settled's bound.
  FollowerStanding(std::size_t settle_steps, double settle_range_sd);

  /// At step k, before the filter's update: whether the follower is silent,
  /// and whether a fresh measurement of it is in. Reports kLost or kBack (or kNone).
  Change on_cycle(std::size_t k, bool silent, bool measurement_in);
  /// After the filter's update at step k: reports kSettled or kSettleTimedOut
  /// when its settling ends (or kNone).
  Change on_filtered(std::size_t k, const FollowerEkf& filter);
  /// Lost until heard again (an estimator restarted mid-run knows nothing of now).
  void set_lost() { lost_ = true; }

  bool lost() const { return lost_; }
  bool settling() const { return settle_until_.has_value(); }
  /// Whether the law drives it: neither lost nor settling.
  bool driven() const { return !lost_ && !settle_until_; }

 private:
  std::size_t settle_steps_;
  double settle_range_sd_;
  bool lost_ = false;
  std::optional<std::size_t> settle_until_;  ///< settling: the last step it stands
};

}  // namespace formation::core
