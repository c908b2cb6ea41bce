#pragma once
// Clocks of separate hosts: a linear map between two clocks, and what a set of
// four-timestamp exchanges (NTP's on-wire method) says of one host's clock
// against the leader's. Pure arithmetic: no clock is read here.

#include <cstdint>
#include <optional>
#include <vector>

namespace formation::runtime {

/// A clock that runs off a base clock: it reads
///   base + offset_ns + drift_ppm 1e-6 (base - reference_ns)   [ns].
/// A host's clock against the true time (an injected error, ClockError), or a
/// host's clock against the run's (the leader's) as measured (the correction).
struct ClockMap {
  std::int64_t offset_ns = 0;
  double drift_ppm = 0.0;
  std::int64_t reference_ns = 0;  ///< base time the drift counts from
  bool none() const { return offset_ns == 0 && drift_ppm == 0.0; }
  /// The reading of this clock at base time `base_ns`.
  std::int64_t apply(std::int64_t base_ns) const;
  /// The base time at which this clock reads `reading_ns` (apply's inverse;
  /// exact when drift_ppm is 0).
  std::int64_t invert(std::int64_t reading_ns) const;
};

/// One four-timestamp exchange: the leader sends at t1 (its clock), the host
/// receives at t2 and replies at t3 (the host's clock), the leader receives the
/// reply at t4 (its clock). [ns]
struct ClockExchange {
  std::int64_t t1 = 0, t2 = 0, t3 = 0, t4 = 0;
  /// The host's clock minus the leader's as this exchange sees it, the delays
  /// each way taken equal: ((t2 - t1) + (t3 - t4)) / 2. Off by at most half
  /// the delay when they are not.
  double offset_ns() const { return 0.5 * (static_cast<double>(t2 - t1) + static_cast<double>(t3 - t4)); }
  /// The network's round trip, the host's turnaround taken out: (t4 - t1) - (t3 - t2).
  double delay_ns() const { return static_cast<double>(t4 - t1) - static_cast<double>(t3 - t2); }
  /// The leader's clock half-way through the exchange.
  std::int64_t midpoint_ns() const { return t1 + (t4 - t1) / 2; }
};

/// What a set of exchanges says of a host's clock against the leader's.
struct ClockEstimate {
  /// The host's clock minus the leader's, offset_ns + drift_ppm 1e-6 (t -
  /// reference_ns) at the leader's time t (as a ClockMap of the leader's clock).
  ClockMap map;
  /// The largest distance of a kept exchange's offset from the fit [ns]: how
  /// far the figure may be off, asymmetric delays aside.
  double spread_ns = 0.0;
  double min_delay_ns = 0.0;  ///< the shortest round trip seen [ns]
  std::size_t exchanges = 0;  ///< exchanges given
  std::size_t kept = 0;       ///< those with the shortest delays, which the figure is from
  bool drift_fitted = false;  ///< the exchanges spanned enough time to fit a drift
  double drift_se_ppm = 0.0;  ///< the fitted drift's standard error [ppm] (0 when not fitted)
  /// The map to correct a host's clock with: the drift only where it is
  /// significant (above 3 standard errors), else the offset alone. A drift
  /// fitted over a few seconds of noisy exchanges can be tens of ppm off, and
  /// applied it would put the clock further off within a minute than none.
  ClockMap correction() const;
};

/// The host's offset (and its drift, when the exchanges span at least
/// min_span_s of the leader's time) from exchanges, or nothing for fewer than
/// 3. Keeps, in each of up to 8 stretches of time, the quarter with the
/// shortest delays (queueing only lengthens a delay, and makes it asymmetric), fits offset against time by least
/// squares on them, then takes the median of their detrended offsets as the offset at the newest kept exchange
/// (reference_ns).
std::optional<ClockEstimate> estimate_clock(const std::vector<ClockExchange>& exchanges, double min_span_s = 2.0);

}  // namespace formation::runtime
