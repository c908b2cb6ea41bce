#pragma once
// Application-level link emulation: delay, jitter, loss and reordering of the
// samples on one link (a topic, optionally one robot's instance of it), to break
// the paper's no-delay assumption (Sec. II-C) on purpose. This kernel has no
// `tc netem`; the transport applies these at the DDS boundary, and the
// in-process simulator applies the same models, so delay studies run in Monte
// Carlo. No DDS, no clock: times are arguments, in simulated seconds.

#include <cstdint>
#include <limits>
#include <optional>
#include <queue>
#include <string>
#include <vector>

namespace formation::netem {

/// Distribution of the random part of a link's delay.
enum class Jitter {
  kUniform,      ///< uniform on [-jitter, +jitter]
  kNormal,       ///< normal, standard deviation jitter
  kExponential,  ///< exponential, mean jitter (a one-sided tail)
};

/// What one link does to its samples. Delays in simulated seconds; a sample's
/// delay is delay + the jitter draw, never below 0.
struct LinkFault {
  /// Link name: pose, obs (every camera), xi (the leader's camera: xi and psi),
  /// eta (the followers' cameras), cmd, leader_input, estimate, setpoint, health;
  /// or executor, the process at a robot's end of its links:
  /// executor:follower=N:drop=1:from=T:until=T (robot=0: the leader's) takes it down for the window
  /// (its robot standing, its poses and commands lost, then a restart), the
  /// fault `--kill executorN@T+D` makes in real time, for `formation sim` and
  /// `formation run --lockstep`.
  std::string link;
  std::optional<std::uint32_t> robot;  ///< only this robot's instance (robot=N or follower=N)
  double delay = 0.0;                  ///< [s]
  double jitter = 0.0;                 ///< [s], see dist
  Jitter dist = Jitter::kUniform;
  double drop = 0.0;                   ///< probability a sample is lost, [0, 1]
  /// Samples may overtake each other when their delays allow; otherwise a
  /// sample is never delivered before one sent earlier on the link (FIFO).
  bool reorder = false;
  /// The fault acts on the samples sent in [from, until) [s, simulated]; the
  /// link is perfect before and after (e.g. a camera blacked out for a second:
  /// obs:follower=2:drop=1:from=6.5s:until=7.5s).
  double from = 0.0;
  double until = std::numeric_limits<double>::infinity();

  /// Whether this fault applies to `link` for robot (robot 0: the leader).
  bool applies(const std::string& link_name, std::uint32_t robot_id) const;
  std::optional<std::string> validate() const;
  /// The spec string that parses back to this fault.
  std::string to_string() const;
};

/// Parses "LINK[:follower=N|robot=N][:delay=T][:jitter=T][:dist=uniform|normal|exponential]
/// [:drop=P][:reorder][:from=T][:until=T]", T with its unit: 80ms, 0.08s, 500us (a
/// number without one is refused). Throws
/// std::invalid_argument naming the offending field, e.g.
/// "--inject eta:delay=-5ms: delay must be >= 0 (got -0.005 s)".
LinkFault parse_link_fault(const std::string& spec);

/// The links the faults name, checked against the ones a consumer models.
/// Throws std::invalid_argument naming the first unknown link.
void check_links(const std::vector<LinkFault>& faults, const std::vector<std::string>& known, const char* who);

/// One link's fault applied to its stream of samples. Its draws are keyed
/// (core::keyed_noise) by (seed, trial, robot, the link, the sample's number on
/// the link): the n-th sample of a link has the same fate wherever it is sent.
class LinkModel {
 public:
  /// robot: whose instance of the link this is (0: the leader); trial: the Monte Carlo trial.
  LinkModel(const LinkFault& fault, std::uint64_t seed, std::uint32_t robot = 0, std::uint32_t trial = 0);
  /// The next sample, sent at simulated time t: when it is delivered, or nothing if lost.
  std::optional<double> deliver_time(double t);
  const LinkFault& fault() const { return fault_; }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t dropped() const { return dropped_; }

 private:
  LinkFault fault_;
  std::uint64_t seed_;
  std::uint32_t robot_, trial_, link_id_;
  double last_delivery_ = -1e300;
  std::uint64_t sent_ = 0, dropped_ = 0;
};

/// The delay [s] a receiver assumes for a link with this fault (nullptr: none):
/// the fixed part, plus the mean of an exponential jitter.
double nominal_delay(const LinkFault* fault);

/// The first fault in faults that applies to (link, robot), or nullptr.
const LinkFault* find_fault(const std::vector<LinkFault>& faults, const std::string& link, std::uint32_t robot);

/// Whether a fault takes robot's executor down at simulated time t [s].
bool executor_down(const std::vector<LinkFault>& faults, std::uint32_t robot, double t);

/// Robot's executor over control step k (Tc = tc [s]) under executor faults:
/// up, down (its robot stands, what it is sent is lost), or back (the first
/// step up after being down: a restarted process, its command hold afresh).
/// The one rule for `formation sim` and the executor in lockstep.
enum class ExecutorPhase { kUp, kDown, kBack };
ExecutorPhase executor_phase(const std::vector<LinkFault>& faults, std::uint32_t robot, std::size_t k, double tc);

/// Samples in flight, taken out in order of delivery time (ties: in order sent).
template <class T>
class DelayLine {
 public:
  void push(double deliver_at, T sample) { q_.push(Item{deliver_at, next_++, std::move(sample)}); }
  /// Calls f(sample, delivery time) for every sample due by t, in delivery order.
  template <class F>
  void pop_due(double t, F&& f) {
    while (!q_.empty() && q_.top().at <= t) {
      Item it = q_.top();
      q_.pop();
      f(std::move(it.sample), it.at);
    }
  }
  /// Delivery time of the next sample, if any.
  std::optional<double> next_due() const { return q_.empty() ? std::nullopt : std::optional<double>(q_.top().at); }
  std::size_t size() const { return q_.size(); }

 private:
  struct Item {
    double at;
    std::uint64_t order;
    T sample;
    bool operator>(const Item& o) const { return at != o.at ? at > o.at : order > o.order; }
  };
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> q_;
  std::uint64_t next_ = 0;
};

}  // namespace formation::netem
