#pragma once
// Pairing the two halves of a follower's measurement y = (psi, beta), beta =
// -xi + eta + pi (Eq. 3): (psi_j, xi_j) from the leader's camera and eta_j from
// follower j's, which come over different links and may come late, out of
// order or not at all. One rule for `formation sim` and the estimator service.

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "formation/core/model.h"

namespace formation::loop {

class MeasurementPairing {
 public:
  enum class Rule {
    /// The paper's: the newest leader half and the newest eta, taken as the
    /// current measurement once both have come since the last one taken
    /// (a half older than the one held is refused).
    kNewest,
    /// Each step's halves paired with each other, whatever their order of
    /// arrival, and handed over with the step they were taken at
    /// (core::DelayAwareEkf fuses them there).
    kByStep,
  };

  /// history: kByStep, how many steps a half waits for its partner.
  explicit MeasurementPairing(Rule rule = Rule::kNewest, std::size_t history = 100);

  /// The leader camera's half taken at control step `step` [rad].
  void leader_half(std::size_t step, double psi, double xi);
  /// Follower j's camera's half taken at `step` [rad].
  void follower_half(std::size_t step, double eta);

  struct Taken {
    std::optional<core::Output> newest;                         ///< kNewest: the pair, if one is due
    std::vector<std::pair<std::size_t, core::Output>> by_step;  ///< kByStep: (step, y) in step order
  };
  /// What is due at the cycle of step k (kByStep: the complete pairs of steps
  /// <= k; a half older than k - history whose partner never came is dropped, counted).
  Taken take(std::size_t k);

  Rule rule() const { return rule_; }
  /// Halves dropped without their partner (kByStep), or replaced by a newer one unused (kNewest).
  std::uint64_t unpaired() const { return unpaired_; }
  /// Halves refused as not newer than the one held (kNewest) or repeating one held (kByStep).
  std::uint64_t stale() const { return stale_; }

 private:
  struct Half {
    std::size_t step;
    bool fresh;  ///< kNewest: came since the last pair taken
  };
  struct Halves {
    std::optional<std::pair<double, double>> leader;  ///< (psi, xi)
    std::optional<double> eta;
  };

  /// One half of either kind: into its step's slot (kByStep), or as the newest (kNewest).
  template <class V>
  void offer(std::size_t step, const V& value, std::optional<V> Halves::*by_step, std::optional<Half>& newest_at,
             V& newest);

  Rule rule_;
  std::size_t history_;
  // kNewest
  std::optional<Half> leader_at_, eta_at_;
  std::pair<double, double> leader_{0.0, 0.0};
  double eta_ = 0.0;
  // kByStep
  std::map<std::size_t, Halves> parts_;
  std::uint64_t unpaired_ = 0, stale_ = 0;
};

/// The pairing a leader's loop takes its measurements with: by step for the
/// delay-aware estimator (it fuses each at its step), else the paper's newest.
MeasurementPairing estimator_pairing(bool delay_aware, std::size_t history);

}  // namespace formation::loop
