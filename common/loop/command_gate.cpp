#include "formation/loop/command_gate.h"

#include <algorithm>
#include <cassert>
#include <iterator>

namespace formation::loop {

CommandGate::CommandGate(double hold, double release) : hold_(hold), release_(release) {
  assert(hold > 0.0 && release >= hold);
}

CommandGate::Participant CommandGate::participant_of(const Writer& w) {
  Participant p{};
  std::copy(w.begin(), w.begin() + p.size(), p.begin());
  return p;
}

CommandGate::Decision CommandGate::offer(const Writer& writer, const Claimants& matched, double now) {
  Decision d;
  Claimants claimants;
  std::set_intersection(matched.begin(), matched.end(), heard_.begin(), heard_.end(),
                        std::inserter(claimants, claimants.end()));
  const bool pinned_silent = now - last_pinned_ > hold_;
  // Two claimants while the pinned source is silent is a restart whose
  // predecessor's lease has not run out yet, not an alarm; nor is a retired
  // source (replaced by a restart) that still shows as a claimant.
  std::size_t live_claimants = 0;
  for (const auto& c : claimants) live_claimants += !retired_.count(c);
  if (live_claimants > 1 && !ambiguous_reported_ && !(pinned_ && pinned_silent))
    d.ambiguous = ambiguous_reported_ = true;
  if (!pinned_ && claimants.size() == 1) pinned_ = *claimants.begin();
  const Participant from = participant_of(writer);
  if (pinned_ && from == *pinned_) {
    last_pinned_ = now;
    d.outcome = Outcome::kPass;
    return d;
  }
  if (pinned_ && pinned_silent && matched.count(from)) {
    // The estimator's participant changed (a restart): its successor is matched
    // on the estimator's health topic (its first commands may overtake its
    // announcement there), and the old one has stopped commanding.
    retired_.insert(*pinned_);
    pinned_ = from;
    last_pinned_ = now;
    d.repinned = true;
    d.outcome = Outcome::kPass;
    return d;
  }
  d.outcome = Outcome::kForeign;
  // Nothing pinned yet and the writer matched on the health topic but not heard
  // on it: the estimator, its announcement not here yet. Refused, no alarm.
  const bool unannounced = !pinned_ && matched.count(from) && !heard_.count(from);
  if (!unannounced) d.new_source = seen_.insert(writer).second;
  if (pinned_ && !pinned_silent) {
    // Two sources for the same steps: nobody can tell which is right; stop.
    d.conflict_started = !stopped(now);
    conflicts_ += d.conflict_started;
    stop_until_ = now + release_;
  }
  return d;
}

}  // namespace formation::loop
