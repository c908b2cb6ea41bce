#pragma once
// Command arbitration at a robot (the job of Autoware's vehicle_cmd_gate): which
// writer may command it. Pure rule, no DDS: writers and participants are their
// GUID bytes, times are simulated seconds given by the caller.

#include <array>
#include <cstdint>
#include <optional>
#include <set>

namespace formation::loop {

/// The executor's gate. The run's one legitimate command source is the
/// participant that writes the estimator's health topic (secured, only the
/// estimator's identity may; unsecured, a second claimant is itself an alarm).
/// A claimant is a participant matched on that topic that has written a sample
/// of it (`heard`): an estimator announces itself on it before its first command,
/// and one restarted before it was ready never did (its lease lingers for
/// seconds, matched but silent, and must not leave the robot with two claimants
/// and no source). The gate pins the source when exactly one claims it, and then
/// - passes commands from writers of that participant;
/// - refuses (foreign) any other writer's, and reports the first sample of
///   each new writer as a security event;
/// - when a foreign command comes while the pinned source is commanding
///   (within `hold` of its last command: two sources for one step), stops the
///   robot until the foreign source has been silent for `release` (a conflict);
/// - re-pins to another participant matched on the topic (heard or not: a
///   restarted estimator's first commands may overtake its announcement) once
///   the pinned source has been silent for `hold` and no longer claims (the
///   estimator restarted: a new participant), or, while the old one's lease
///   lasts, once the new one's commands come with the old one silent.
/// Before anything is pinned, a matched participant not yet heard is refused
/// without an alarm (the estimator, its announcement on its way).
class CommandGate {
 public:
  using Writer = std::array<std::uint8_t, 16>;      ///< a DDS writer's GUID
  using Participant = std::array<std::uint8_t, 12>;  ///< its first 12 bytes
  using Claimants = std::set<Participant>;

  /// hold [s, simulated]: how long a source counts as commanding after its
  /// last command (the executor's watchdog timeout, 3 Tc by default); > 0.
  /// release [s, simulated]: how long a conflicting source must be silent
  /// before the robot may move again (longer than a scheduling stall: a
  /// stranger's commands delayed by one must not end the stop); >= hold.
  CommandGate(double hold, double release);

  enum class Outcome {
    kPass,      ///< the run's estimator: apply it
    kForeign,   ///< another writer, or no single claimant yet: refused, counted
  };
  struct Decision {
    Outcome outcome = Outcome::kForeign;
    bool new_source = false;        ///< the first command of a writer not the pinned source's (a security event)
    bool conflict_started = false;  ///< this command started a conflict stop (a security event)
    bool repinned = false;          ///< the pinned source changed (the estimator restarted)
    bool ambiguous = false;         ///< two or more claim the estimator while the pinned one commands (or none is pinned)
  };

  /// Participant p has written the estimator's health topic.
  void heard(const Participant& p) { heard_.insert(p); }

  /// A command from `writer` at simulated time now; matched: the participants
  /// matched on the estimator's health topic now (those of them heard claim it).
  Decision offer(const Writer& writer, const Claimants& matched, double now);

  /// Whether a conflict stop is in force at now (the robot must not move).
  bool stopped(double now) const { return now < stop_until_; }
  /// [s] how long a conflicting source must be silent before the robot may move again.
  double release() const { return release_; }
  std::optional<Participant> pinned() const { return pinned_; }
  std::uint64_t conflicts() const { return conflicts_; }

  static Participant participant_of(const Writer& w);

 private:
  double hold_, release_;
  std::optional<Participant> pinned_;
  double last_pinned_ = -1e300;  ///< [s] the pinned source's last command
  double stop_until_ = -1e300;
  std::set<Writer> seen_;  ///< foreign writers already reported
  std::set<Participant> retired_;  ///< sources replaced by a restart (their lease may linger)
  std::set<Participant> heard_;    ///< participants that have written the estimator's health topic
  bool ambiguous_reported_ = false;
  std::uint64_t conflicts_ = 0;
};

}  // namespace formation::loop
