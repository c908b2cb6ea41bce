// The DDS floor: a ping-pong between two processes, over the project's
// transport (common/transport: the same message types and QoS as the control
// loop, no processing in between) or, with --raw, on bare Fast DDS entities
// (transport/raw_floor.h: the floor without the wrapper). One-way latency = round trip / 2, p50 and
// p99, for a velocity command (small) and a leader camera frame of q
// followers' view-angles. Figures, not pass/fail (label bench; driven by
// tests/bench/pingpong.sh, which runs both ends and a `formation run` in the
// same invocation for the project's own hops).
//
// Usage: formation_pingpong --role pong|ping [--raw] [--domain D] [--samples N] [--rate HZ] [--angles K] [--udp-only]
#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>
#include <vector>

#include "formation/runtime/runtime.h"
#include "formation/transport/raw_floor.h"
#include "formation/transport/transport.h"

using namespace formation;

namespace {

std::int64_t now_ns() { return runtime::SimClock::wall_ns(); }

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(p * static_cast<double>(v.size() - 1))];
}

/// Echoes every sample of type T from "bench/ping/<name>" back on "bench/pong/<name>".
template <class T>
struct Echo {
  Echo(transport::Participant& p, const std::string& name)
      : writer(p, "bench/pong/" + name, transport::QosKind::kStream, 64),
        reader(p, "bench/ping/" + name, transport::QosKind::kStream, [this](const T& s) { writer.write(s); }, 64) {}
  transport::Writer<T> writer;
  transport::Reader<T> reader;
};

/// Sends n samples of type T at `rate`, waits for each echo; returns one-way latencies [ms].
template <class T>
std::vector<double> ping(transport::Participant& p, const std::string& name, T sample, int n, double rate) {
  std::mutex m;
  std::condition_variable cv;
  std::uint64_t echoed = 0;
  std::vector<double> one_way;
  transport::Reader<T> reader(p, "bench/pong/" + name, transport::QosKind::kStream,
                              [&](const T& s) {
                                const double rtt = (now_ns() - static_cast<std::int64_t>(s.header().stamp_ns())) * 1e-6;
                                std::lock_guard<std::mutex> lock(m);
                                one_way.push_back(rtt / 2.0);
                                echoed = s.header().seq();
                                cv.notify_one();
                              },
                              64);
  transport::Writer<T> writer(p, "bench/ping/" + name, transport::QosKind::kStream, 64);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while ((writer.matched() < 1 || reader.matched() < 1) && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the echo's own matching, the transports opened
  transport::Stamper stamp(0, 0);
  const auto period = std::chrono::duration<double>(1.0 / rate);
  for (int i = 0; i < n + 20; ++i) {  // the first 20 warm up
    if (i == 20) {
      std::lock_guard<std::mutex> lock(m);
      one_way.clear();
    }
    stamp(sample.header(), 0.0);
    const auto sent = std::chrono::steady_clock::now();
    writer.write(sample);
    std::unique_lock<std::mutex> lock(m);
    cv.wait_for(lock, std::chrono::milliseconds(100), [&] { return echoed >= stamp.last_seq(); });
    lock.unlock();
    std::this_thread::sleep_until(sent + period);
  }
  std::lock_guard<std::mutex> lock(m);
  return one_way;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"DDS floor: ping-pong over the project's transport"};
  std::string role;
  int domain = 80, samples = 2000, angles = 16;
  double rate = 100.0;
  bool udp_only = false, raw = false;
  app.add_option("--role", role, "pong (echo) or ping (measure)")->required()->check(CLI::IsMember({"ping", "pong"}));
  app.add_option("--domain", domain, "DDS domain id")->capture_default_str();
  app.add_option("--samples", samples, "Samples per message type")->capture_default_str();
  app.add_option("--rate", rate, "Samples per second (the control loop's 100 Hz)")->capture_default_str();
  app.add_option("--angles", angles, "View-angles in the camera frame (2 per follower)")->capture_default_str();
  app.add_flag("--udp-only", udp_only, "UDPv4 only, no shared memory");
  app.add_flag("--raw", raw, "Bare Fast DDS entities instead of the project's transport");
  CLI11_PARSE(app, argc, argv);
  auto report = [&](const char* what, const std::vector<double>& a, const std::vector<double>& b) {
    std::printf("one-way latency, round trip / 2, %d samples at %.0f Hz (%s, %s):\n", samples, rate, what,
                udp_only ? "UDPv4" : "default transports");
    std::printf("  command                 p50 %7.3f  p99 %7.3f ms  (%zu echoes)\n", percentile(a, 0.5),
                percentile(a, 0.99), a.size());
    std::printf("  observations (%2d angles) p50 %7.3f  p99 %7.3f ms  (%zu echoes)\n", angles, percentile(b, 0.5),
                percentile(b, 0.99), b.size());
    return a.empty() || b.empty() ? 1 : 0;
  };
  try {
    runtime::install_signal_handlers();
    if (raw) {
      transport::RawPingPongConfig c;
      c.domain = domain;
      c.udp_only = udp_only;
      c.samples = samples;
      c.rate = rate;
      c.angles = angles;
      if (role == "pong") {
        transport::raw_echo(c, [] { return runtime::stop_requested(); });
        return 0;
      }
      const auto r = transport::raw_ping(c);
      return report("bare Fast DDS", r.command_ms, r.frame_ms);
    }
    transport::ParticipantConfig c;
    c.domain = domain;
    c.name = "pingpong-" + role;
    c.udp_only = udp_only;
    transport::Participant participant(c);
    if (role == "pong") {
      Echo<msg::VelocityCommand> commands(participant, "command");
      Echo<msg::Observations> frames(participant, "observations");
      while (!runtime::stop_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      return 0;
    }
    msg::VelocityCommand cmd;
    cmd.robot(1);
    msg::Observations frame;
    frame.robot(0);
    frame.angles().resize(static_cast<std::size_t>(angles));
    const auto a = ping(participant, "command", cmd, samples, rate);
    const auto b = ping(participant, "observations", frame, samples, rate);
    return report("the project's transport", a, b);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "formation_pingpong: error: %s\n", e.what());
    return 1;
  }
}
