// formation_machine_probe: what the machine itself does to a real-time loop,
// next to a run (scale_sweep.py --probe).
//
// One thread per CPU, pinned to it, SCHED_FIFO at --priority (above the
// control path's --realtime, so nothing of the run's delays it): every
// --period-us it sleeps to an absolute time and then does a fixed piece of
// work calibrated to --work-us. Its wake-up latency is how late the CPU came
// back to it; its work's wall time against the calibrated one is how much
// of that time the CPU was taken away while running (on a VM: the vCPU
// stopped by the host; the thread's own CPU clock runs on through it). A
// sample either way late by --threshold-us or more is a stall.
//
// Writes every sample to --out (CSV: wall_ns,cpu,wake_us,work_us,thread_cpu_us;
// wall_ns is CLOCK_REALTIME, the runs' epoch clock) as it goes, so a probe
// stopped with SIGINT/SIGTERM keeps what it measured, and prints a summary.
//
// --handoff measures instead what one sample between two processes' threads
// costs at the least: a thread wakes another that sleeps in a futex, which
// wakes it back, once every --period-us, for a pair on two CPUs and a pair on
// one (CSV: wall_ns,pair,handoff_us, half the round trip; pair "cross" or
// "same"). Every sample of the run wakes a reader's thread this way (Fast DDS's
// shared-memory ports signal a futex), on whichever CPU the reader sleeps.
#include <linux/futex.h>
#include <pthread.h>
#include <sched.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <future>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

std::int64_t now_ns(clockid_t c) {
  timespec t{};
  clock_gettime(c, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1000000000LL + t.tv_nsec;
}

/// A fixed amount of integer work (xorshift); the result is returned so the
/// compiler keeps it.
std::uint64_t work(long iterations) {
  std::uint64_t x = 88172645463325252ULL;
  for (long i = 0; i < iterations; ++i) {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
  }
  return x;
}

/// Iterations of work() that take work_us on this CPU: the fastest of a few
/// tries (the least disturbed), scaled.
long calibrate(double work_us) {
  const long trial = 20000;
  double best = 1e18;
  volatile std::uint64_t sink = 0;
  for (int i = 0; i < 20; ++i) {
    const std::int64_t a = now_ns(CLOCK_MONOTONIC);
    sink = sink + work(trial);
    best = std::min(best, (now_ns(CLOCK_MONOTONIC) - a) / 1e3);
  }
  return std::max(1L, static_cast<long>(trial * work_us / best));
}

struct Config {
  double duration = 60.0;    ///< [s]; the probe also ends on SIGINT/SIGTERM
  int period_us = 5000;      ///< one sample per CPU every period
  double work_us = 50.0;     ///< the work per sample, calibrated at the start
  double threshold_us = 1000.0;  ///< a sample this much late (wake-up or work) is a stall
  int priority = 99;         ///< SCHED_FIFO; 0: normal scheduling
  bool handoff = false;      ///< measure thread-to-thread wake-ups instead of stalls
  std::string out;

  std::optional<std::string> validate() const {
    if (!(duration > 0.0)) return "--duration must be > 0 s";
    if (period_us < 100) return "--period-us must be >= 100 (got " + std::to_string(period_us) + ")";
    if (!(work_us > 0.0) || work_us >= period_us)
      return "--work-us must be in (0, --period-us) (got " + std::to_string(work_us) + ")";
    if (!(threshold_us > 0.0)) return "--threshold-us must be > 0 (got " + std::to_string(threshold_us) + ")";
    if (priority < 0 || priority > 99) return "--priority must be in [0, 99] (got " + std::to_string(priority) + ")";
    if (out.empty()) return "--out is required";
    return std::nullopt;
  }
};

/// Durations in bins of bin_us, 100000 of them (the last holds the rest: up
/// to 100 ms at 1 us): its memory does not grow with the probe's duration.
class Histogram {
 public:
  explicit Histogram(double bin_us = 1.0) : bin_us_(bin_us) {}
  void add(double us) { ++bins_[static_cast<std::size_t>(std::clamp(us / bin_us_, 0.0, kBins))]; ++n_; }
  /// The smallest bin [us] below which a fraction p of the samples lie.
  double percentile(double p) const {
    long seen = 0;
    for (std::size_t i = 0; i < bins_.size(); ++i)
      if ((seen += bins_[i]) > static_cast<long>(p * static_cast<double>(n_ - 1)))
        return static_cast<double>(i) * bin_us_;
    return kBins * bin_us_;
  }

 private:
  static constexpr double kBins = 100000.0;
  double bin_us_;
  std::vector<long> bins_ = std::vector<long>(static_cast<std::size_t>(kBins) + 1, 0);
  long n_ = 0;
};

/// Ticks every period on CLOCK_MONOTONIC, at absolute times, for a duration
/// (or until SIGINT/SIGTERM).
class Ticker {
 public:
  Ticker(int period_us, double duration_s)
      : period_ns_(period_us * 1000LL),
        next_(now_ns(CLOCK_MONOTONIC)),
        end_(next_ + static_cast<std::int64_t>(duration_s * 1e9)) {}
  /// Sleeps to the next tick; false once the duration is over or a signal came.
  bool wait() {
    if (g_stop.load() || now_ns(CLOCK_MONOTONIC) >= end_) return false;
    next_ += period_ns_;
    const timespec ts{static_cast<time_t>(next_ / 1000000000LL), static_cast<long>(next_ % 1000000000LL)};
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    return true;
  }
  /// The time [ns, CLOCK_MONOTONIC] the last tick was due.
  std::int64_t due() const { return next_; }
  /// After a stall of more than two periods the missed ticks are not made up:
  /// the next one is a period after now.
  void resync(std::int64_t now) {
    if (now - next_ > 2 * period_ns_) next_ = now;
  }

 private:
  std::int64_t period_ns_, next_, end_;
};

/// Pins the calling thread to CPU c and, with priority > 0, makes it SCHED_FIFO: an error, or "".
std::string pin_and_raise(int c, int priority) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(c, &set);
  if (int rc = pthread_setaffinity_np(pthread_self(), sizeof set, &set); rc != 0)
    return "cannot pin to CPU " + std::to_string(c) + ": " + std::strerror(rc);
  if (priority > 0) {
    sched_param sp{};
    sp.sched_priority = priority;
    if (int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); rc != 0)
      return "SCHED_FIFO " + std::to_string(priority) + " refused (" + std::strerror(rc) +
             "): run as root, or with --priority 0";
  }
  return "";
}

/// Two threads that wake each other through one futex word: ping() from the
/// first returns when the second (echo(), its loop) has been woken and has
/// woken it back. The word counts the hand-offs: odd after a ping, even after
/// the echo's answer; -1 stops the echo.
class FutexPair {
  // The futex system call takes the word's address as an int.
  static_assert(sizeof(std::atomic<int>) == sizeof(int) && std::atomic<int>::is_always_lock_free);

 public:
  /// One round trip [ns]: wake the echo, sleep until it answers.
  std::int64_t ping() {
    const std::int64_t a = now_ns(CLOCK_MONOTONIC);
    const int sent = word_.fetch_add(1) + 1;
    wake();
    while (word_.load() == sent) wait(sent);
    return now_ns(CLOCK_MONOTONIC) - a;
  }
  /// The echo's loop, until stop().
  void echo() {
    int seen = 0;
    for (;;) {
      while (word_.load() == seen) wait(seen);
      seen = word_.load();
      if (seen < 0) return;
      if (seen % 2 == 1) {
        seen = word_.fetch_add(1) + 1;
        wake();
      }
    }
  }
  void stop() {
    word_.store(-1);
    wake();
  }

 private:
  void wait(int expected) { syscall(SYS_futex, &word_, FUTEX_WAIT_PRIVATE, expected, nullptr, nullptr, 0); }
  void wake() { syscall(SYS_futex, &word_, FUTEX_WAKE_PRIVATE, 1, nullptr, nullptr, 0); }
  std::atomic<int> word_{0};
};

struct Totals {
  long samples = 0, stalls = 0;
  double stalled_ms = 0.0, worst_us = 0.0;
  Histogram wake_us, work_us;
};

/// --handoff: one thread on CPU 0 wakes an echo thread on CPU 1 (pair
/// "cross", with two or more CPUs) and one on CPU 0 ("same"), once each per
/// period, every sample to out; prints the percentiles.
void run_handoffs(const Config& cfg, std::FILE* out, int cpus) {
  struct Pair {
    Pair(const char* n, int cpu) : name(n), echo_cpu(cpu) {}
    const char* name;
    int echo_cpu;
    FutexPair futex;
    Histogram handoff_us{0.1};  // a same-CPU hand-off takes about a microsecond
    double cpu_us = 0.0;        ///< the pinging thread's own CPU time in its round trips
    long rounds = 0;
    std::thread echo;
  };
  std::vector<std::unique_ptr<Pair>> pairs;
  if (cpus >= 2) pairs.push_back(std::make_unique<Pair>("cross", 1));
  pairs.push_back(std::make_unique<Pair>("same", 0));
  std::string error;
  for (auto& p : pairs) {
    std::promise<std::string> pinned;
    std::future<std::string> result = pinned.get_future();
    p->echo = std::thread([&cfg, pair = p.get(), &pinned] {
      pinned.set_value(pin_and_raise(pair->echo_cpu, cfg.priority));
      pair->futex.echo();  // pinned or not, it answers until stopped
    });
    if (std::string e = result.get(); !e.empty() && error.empty()) error = e;
  }
  if (error.empty()) error = pin_and_raise(0, cfg.priority);
  if (error.empty()) {
    Ticker tick(cfg.period_us, cfg.duration);
    while (tick.wait()) {
      for (auto& p : pairs) {
        const std::int64_t cpu0 = now_ns(CLOCK_THREAD_CPUTIME_ID);
        const double handoff_us = p->futex.ping() / 2e3;  // a round trip is two hand-offs
        p->cpu_us += (now_ns(CLOCK_THREAD_CPUTIME_ID) - cpu0) / 1e3;
        ++p->rounds;
        p->handoff_us.add(handoff_us);
        std::fprintf(out, "%lld,%s,%.2f\n", static_cast<long long>(now_ns(CLOCK_REALTIME)), p->name, handoff_us);
      }
      tick.resync(now_ns(CLOCK_MONOTONIC));
    }
  }
  for (auto& p : pairs) {
    p->futex.stop();
    p->echo.join();
  }
  if (!error.empty()) throw std::runtime_error(error);
  for (const auto& p : pairs)
    std::printf("%s-CPU hand-off (CPU 0 -> %d): p10 %.1f p50 %.1f p90 %.1f p99 %.1f us; the waking thread's own "
                "CPU per round trip %.1f us (mean of %ld)\n",
                p->name, p->echo_cpu, p->handoff_us.percentile(0.1), p->handoff_us.percentile(0.5),
                p->handoff_us.percentile(0.9), p->handoff_us.percentile(0.99),
                p->rounds ? p->cpu_us / static_cast<double>(p->rounds) : 0.0, p->rounds);
}

}  // namespace

int main(int argc, char** argv) {
  Config cfg;
  CLI::App app{"Per-CPU SCHED_FIFO probe of the machine's own stalls (wake-up latency, stolen run time)"};
  app.add_option("--duration", cfg.duration, "Seconds to probe (SIGINT/SIGTERM end it early)")->capture_default_str();
  app.add_option("--period-us", cfg.period_us, "One sample per CPU every this many us")->capture_default_str();
  app.add_option("--work-us", cfg.work_us, "Fixed work per sample [us], calibrated at the start")
      ->capture_default_str();
  app.add_option("--threshold-us", cfg.threshold_us, "A sample this much late (wake-up or work) is a stall")
      ->capture_default_str();
  app.add_option("--priority", cfg.priority, "SCHED_FIFO priority of the probe threads (0: normal)")
      ->capture_default_str();
  app.add_flag("--handoff", cfg.handoff,
               "Measure instead one thread waking another through a futex, on two CPUs and on one (CSV: "
               "wall_ns,pair,handoff_us)");
  app.add_option("--out", cfg.out, "CSV of every sample: wall_ns,cpu,wake_us,work_us,thread_cpu_us")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    if (auto e = cfg.validate()) throw std::invalid_argument(*e);
    std::FILE* out = std::fopen(cfg.out.c_str(), "w");
    if (!out) throw std::runtime_error("cannot write " + cfg.out + ": " + std::strerror(errno));
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    const int cpus = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    if (cfg.handoff) {
      std::fprintf(out, "wall_ns,pair,handoff_us\n");
      try {
        run_handoffs(cfg, out, cpus);
      } catch (...) {
        std::fclose(out);
        throw;
      }
      std::fclose(out);
      return 0;
    }
    std::fprintf(out, "wall_ns,cpu,wake_us,work_us,thread_cpu_us\n");
    std::mutex out_mutex;
    std::vector<Totals> totals(static_cast<std::size_t>(cpus));
    std::vector<std::string> errors(static_cast<std::size_t>(cpus));
    std::vector<std::thread> threads;
    for (int c = 0; c < cpus; ++c)
      threads.emplace_back([&, c] {
        if (std::string e = pin_and_raise(c, cfg.priority); !e.empty()) {
          errors[c] = e;
          return;
        }
        const long iterations = calibrate(cfg.work_us);
        double base_us = 1e18;  // the fastest work seen: the undisturbed time
        Totals& t = totals[c];
        volatile std::uint64_t sink = 0;
        Ticker tick(cfg.period_us, cfg.duration);
        while (tick.wait()) {
          const std::int64_t next = tick.due();
          const std::int64_t woke = now_ns(CLOCK_MONOTONIC), wall = now_ns(CLOCK_REALTIME);
          const std::int64_t cpu0 = now_ns(CLOCK_THREAD_CPUTIME_ID);
          sink = sink + work(iterations);
          const std::int64_t done = now_ns(CLOCK_MONOTONIC), cpu1 = now_ns(CLOCK_THREAD_CPUTIME_ID);
          const double wake_us = (woke - next) / 1e3, work_us = (done - woke) / 1e3;
          base_us = std::min(base_us, work_us);
          ++t.samples;
          t.wake_us.add(wake_us);
          t.work_us.add(work_us);
          const double late_us = std::max(wake_us, work_us - base_us);
          if (late_us >= cfg.threshold_us) {
            ++t.stalls;
            t.stalled_ms += late_us / 1e3;
          }
          t.worst_us = std::max(t.worst_us, late_us);
          {
            std::lock_guard<std::mutex> lock(out_mutex);
            std::fprintf(out, "%lld,%d,%.1f,%.1f,%.1f\n", static_cast<long long>(wall), c, wake_us, work_us,
                         (cpu1 - cpu0) / 1e3);
          }
          tick.resync(done);
        }
      });
    for (auto& th : threads) th.join();
    std::fclose(out);
    for (const auto& e : errors)
      if (!e.empty()) throw std::runtime_error(e);
    for (int c = 0; c < cpus; ++c) {
      const Totals& t = totals[c];
      std::printf("cpu %d: %ld samples, wake-up p50 %.0f p99 %.0f us, work p50 %.0f p99 %.0f us; %ld stalls >= %.0f us "
                  "(%.1f ms in all), worst %.0f us\n",
                  c, t.samples, t.wake_us.percentile(0.5), t.wake_us.percentile(0.99), t.work_us.percentile(0.5),
                  t.work_us.percentile(0.99), t.stalls, cfg.threshold_us, t.stalled_ms, t.worst_us);
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "formation_machine_probe: error: " << e.what() << "\n";
    return 1;
  }
}
