#include "formation/runtime/clock_sync.h"

#include <algorithm>
#include <cmath>

namespace formation::runtime {

std::int64_t ClockMap::apply(std::int64_t base_ns) const {
  if (drift_ppm == 0.0) return base_ns + offset_ns;
  return base_ns + offset_ns + std::llround(drift_ppm * 1e-6 * static_cast<double>(base_ns - reference_ns));
}

std::int64_t ClockMap::invert(std::int64_t reading_ns) const {
  if (drift_ppm == 0.0) return reading_ns - offset_ns;
  // reading - ref = (base - ref)(1 + d) + offset  =>  base = ref + (reading - offset - ref) / (1 + d)
  const double rel = static_cast<double>(reading_ns - offset_ns - reference_ns);
  return reference_ns + std::llround(rel / (1.0 + drift_ppm * 1e-6));
}

ClockMap ClockEstimate::correction() const {
  ClockMap m = map;
  if (!drift_fitted || std::abs(map.drift_ppm) <= 3.0 * drift_se_ppm) m.drift_ppm = 0.0;
  return m;
}

std::optional<ClockEstimate> estimate_clock(const std::vector<ClockExchange>& exchanges, double min_span_s) {
  if (exchanges.size() < 3) return std::nullopt;
  ClockEstimate e;
  e.exchanges = exchanges.size();
  // In time order, in up to 8 stretches of at least 4 exchanges, each's
  // quarter with the shortest delays: kept exchanges span the whole time (the
  // shortest overall may bunch where the hosts were idle, too close to fit a drift).
  std::vector<ClockExchange> by_time = exchanges;
  std::sort(by_time.begin(), by_time.end(),
            [](const ClockExchange& a, const ClockExchange& b) { return a.midpoint_ns() < b.midpoint_ns(); });
  auto by_delay = [](const ClockExchange& a, const ClockExchange& b) { return a.delay_ns() < b.delay_ns(); };
  e.min_delay_ns = std::min_element(by_time.begin(), by_time.end(), by_delay)->delay_ns();
  const std::size_t stretches = std::max<std::size_t>(1, std::min<std::size_t>(8, by_time.size() / 4));
  std::vector<ClockExchange> kept;
  for (std::size_t b = 0; b < stretches; ++b) {
    std::vector<ClockExchange> part(by_time.begin() + b * by_time.size() / stretches,
                                    by_time.begin() + (b + 1) * by_time.size() / stretches);
    std::sort(part.begin(), part.end(), by_delay);
    part.resize(std::max<std::size_t>(stretches == 1 ? 3 : 1, (part.size() + 3) / 4));
    kept.insert(kept.end(), part.begin(), part.end());
  }
  e.kept = kept.size();

  std::int64_t first = kept.front().midpoint_ns(), last = first;
  for (const auto& x : kept) {
    first = std::min(first, x.midpoint_ns());
    last = std::max(last, x.midpoint_ns());
  }
  e.map.reference_ns = last;
  // Times relative to the reference, in seconds: well inside a double's precision.
  auto t_of = [&](const ClockExchange& x) { return static_cast<double>(x.midpoint_ns() - last) * 1e-9; };
  double slope = 0.0;  // [ns/s]: ppb
  if (static_cast<double>(last - first) * 1e-9 >= min_span_s) {
    double mt = 0, mo = 0;
    for (const auto& x : kept) {
      mt += t_of(x);
      mo += x.offset_ns();
    }
    mt /= kept.size();
    mo /= kept.size();
    double stt = 0, sto = 0;
    for (const auto& x : kept) {
      stt += (t_of(x) - mt) * (t_of(x) - mt);
      sto += (t_of(x) - mt) * (x.offset_ns() - mo);
    }
    slope = sto / stt;
    e.drift_fitted = true;
    if (kept.size() > 2) {
      double sse = 0;
      for (const auto& x : kept) {
        const double r = x.offset_ns() - mo - slope * (t_of(x) - mt);
        sse += r * r;
      }
      e.drift_se_ppm = std::sqrt(sse / static_cast<double>(kept.size() - 2) / stt) * 1e-3;
    }
  }
  std::vector<double> detrended;
  for (const auto& x : kept) detrended.push_back(x.offset_ns() - slope * t_of(x));
  std::sort(detrended.begin(), detrended.end());
  const std::size_t n = detrended.size();
  const double median = n % 2 ? detrended[n / 2] : 0.5 * (detrended[n / 2 - 1] + detrended[n / 2]);
  e.map.offset_ns = std::llround(median);
  e.map.drift_ppm = slope * 1e-3;  // ns per s -> ppm
  for (double d : detrended) e.spread_ns = std::max(e.spread_ns, std::abs(d - median));
  return e;
}

}  // namespace formation::runtime
