#pragma once
// What every service shares: the run's clock (a common epoch and time scale),
// stop-on-signal, and the common command-line options.

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

namespace formation::runtime {

/// Simulated time of a run: sim = (wall - epoch) * scale, wall = CLOCK_REALTIME
/// so that processes on several hosts agree (given synchronised clocks).
class SimClock {
 public:
  SimClock(std::int64_t epoch_ns, double scale) : epoch_ns_(epoch_ns), scale_(scale) {}
  /// Now in simulated seconds (negative before the epoch).
  double now() const;
  /// Sleeps until simulated time t (returns at once if past).
  void sleep_until(double t) const;
  static std::int64_t wall_ns();
  std::int64_t epoch_ns() const { return epoch_ns_; }
  double scale() const { return scale_; }

 private:
  std::int64_t epoch_ns_;
  double scale_;
};

/// SIGINT/SIGTERM only set a flag; loops poll stop_requested().
void install_signal_handlers();
bool stop_requested();

/// Options every service takes.
struct ServiceOptions {
  std::string scenario;
  int domain = 0;
  std::int64_t epoch_ns = 0;  ///< run start, CLOCK_REALTIME ns; 0: now + 1 s
  double time_scale = 1.0;
  bool udp_only = false;      ///< UDPv4 only (separate hosts)
  std::string profiles;       ///< Fast DDS XML profiles file

  void add_to(CLI::App& app);
  std::optional<std::string> validate() const;
};

/// The service skeleton after option parsing: validates opt, installs the
/// signal handlers, runs body (which builds the node and runs it) and turns any
/// exception into "program: error: ..." on stderr and exit code 1.
int run_service(const char* program, const ServiceOptions& opt, const std::function<int()>& body);

}  // namespace formation::runtime
