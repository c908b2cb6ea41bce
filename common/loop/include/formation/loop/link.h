#pragma once
// One robot's instance of a faulty (or perfect) link in simulated time, as
// `formation sim` applies it and as the receiving nodes of a lockstep run do:
// a sample sent at t is handed over at once (perfect), or at the delivery
// time its keyed draws give (netem::LinkModel), or lost. What is due by a
// cycle's deadline is that cycle's (netem::DelayLine::pop_due).

#include <cstdint>
#include <optional>
#include <vector>

#include "formation/netem/netem.h"

namespace formation::loop {

struct LinkCounts {
  std::uint64_t sent = 0;
  std::uint64_t dropped = 0;
};

class Link {
 public:
  Link() = default;
  /// The first of faults for (link, robot), keyed by (seed, trial, robot); none: a perfect link.
  Link(const std::vector<netem::LinkFault>& faults, const char* link, std::uint32_t robot, std::uint64_t seed,
       std::uint32_t trial = 0) {
    if (const auto* f = netem::find_fault(faults, link, robot)) model_.emplace(*f, seed, robot, trial);
  }

  /// Bit set in the key of a receiver's own instance (received_by), so its
  /// draws are apart from the receiving robot's own link of the same name.
  static constexpr std::uint32_t kReceivedKey = 1u << 24;
  /// A receiver's own instance of a link another robot sends on: the first of
  /// faults for (link, sender), its draws keyed by (seed, trial, receiver): the
  /// leader camera's frames as each follower's host receives them, decentralized.
  static Link received_by(const std::vector<netem::LinkFault>& faults, const char* link, std::uint32_t sender,
                          std::uint32_t receiver, std::uint64_t seed, std::uint32_t trial) {
    Link l;
    if (const auto* f = netem::find_fault(faults, link, sender))
      l.model_.emplace(*f, seed, receiver | kReceivedKey, trial);
    return l;
  }

  /// A sample sent at simulated time t: handle(sample, t) at once on a perfect
  /// link; else in flight on `line` until its delivery time (or lost).
  template <class T, class F>
  void send(double t, const T& sample, netem::DelayLine<T>& line, F&& handle) {
    if (!model_) {
      handle(sample, t);
    } else if (const auto at = model_->deliver_time(t)) {
      line.push(*at, sample);
    }
  }
  bool faulty() const { return model_.has_value(); }
  void count(LinkCounts& c) const {
    if (!model_) return;
    c.sent += model_->sent();
    c.dropped += model_->dropped();
  }

 private:
  std::optional<netem::LinkModel> model_;
};

}  // namespace formation::loop
