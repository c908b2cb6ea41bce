#pragma once
// The newest value per source id (robot), with the simulated time it holds for.
// Services keep the latest pose of every robot and the latest frame of every
// camera on one of these; it enforces the stamp rules of deploy/TOPICS.md.
// Not thread-safe: the owning node guards it with its own mutex.

#include <cmath>
#include <cstdint>
#include <map>
#include <utility>

namespace formation::runtime {

/// Why an offered sample was or was not kept.
enum class Offer {
  kAccepted,
  kStale,        ///< older than (or as old as) the one held: out of order or duplicate
  kImplausible,  ///< non-finite time, or further than the horizon from now
};

template <class T>
class StampedBoard {
 public:
  struct Entry {
    T value;
    double time;  ///< simulated time of the value [s]
  };

  /// horizon: samples stamped more than this from `now` are implausible [s]
  /// (a clock far off, or a forged stamp that would otherwise lock out every
  /// later sample as stale).
  explicit StampedBoard(double horizon) : horizon_(horizon) {}

  /// Keeps value for id if its time t is finite, within the horizon of now and
  /// newer than the one held.
  Offer offer(std::uint32_t id, T value, double t, double now) {
    if (!std::isfinite(t) || std::abs(t - now) > horizon_) return Offer::kImplausible;
    auto it = entries_.find(id);
    if (it != entries_.end() && t <= it->second.time) return Offer::kStale;
    entries_.insert_or_assign(id, Entry{std::move(value), t});
    return Offer::kAccepted;
  }

  /// The entry of id, or nullptr.
  const Entry* find(std::uint32_t id) const {
    auto it = entries_.find(id);
    return it == entries_.end() ? nullptr : &it->second;
  }

  /// The value of id if it holds for t within tol, or nullptr.
  const T* at(std::uint32_t id, double t, double tol) const {
    const Entry* e = find(id);
    return e && std::abs(e->time - t) <= tol ? &e->value : nullptr;
  }

  /// True when every id in [first, last] holds a value stamped at or after t.
  bool all_since(std::uint32_t first, std::uint32_t last, double t) const {
    for (std::uint32_t id = first; id <= last; ++id) {
      const Entry* e = find(id);
      if (!e || e->time < t) return false;
    }
    return true;
  }

  void erase(std::uint32_t id) { entries_.erase(id); }

 private:
  double horizon_;
  std::map<std::uint32_t, Entry> entries_;
};

}  // namespace formation::runtime
