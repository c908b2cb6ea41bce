// What a DDS entity costs in resident memory, over the project's transport
// (common/transport: the control streams' QoS): one participant's RSS growth
// per stream writer (keep-last kStreamHistory, as every control-stream writer),
// per stream reader, per remote participant it discovers and matches (each
// with one writer and one reader on this participant's topics, in a child
// process), and per writer once it has written --samples samples (a keep-last
// history keeps them, acknowledged or not, up to its depth). The figures behind "memory per follower" (docs/decentralized.md,
// study 2). Figures, not pass/fail (label bench).
//
// Usage: formation_entity_memory [--domain D] [--count N] [--samples S] [--udp-only]
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "formation.h"
#include "formation/transport/transport.h"

using namespace formation;

namespace {

/// This process's resident set [MiB] (/proc/self/statm).
double rss_mib() {
  std::ifstream f("/proc/self/statm");
  long pages = 0, resident = 0;
  f >> pages >> resident;
  return static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0);
}

transport::ParticipantConfig config(int domain, bool udp_only, const std::string& name) {
  transport::ParticipantConfig c;
  c.domain = domain;
  c.name = name;
  c.udp_only = udp_only;
  return c;
}

std::string topic(const char* kind, int i) { return std::string("bench/memory/") + kind + std::to_string(i); }

/// The child: `count` participants, each writing "w<i>" topics' readers' data and reading the "r<i>" writers',
/// until its parent closes the pipe.
int peers(int domain, bool udp_only, int count, int ready_fd, int stop_fd) {
  std::vector<std::unique_ptr<transport::Participant>> ps;
  std::vector<std::unique_ptr<transport::Writer<msg::VelocityCommand>>> ws;
  std::vector<std::unique_ptr<transport::Reader<msg::VelocityCommand>>> rs;
  for (int i = 0; i < count; ++i) {
    ps.push_back(std::make_unique<transport::Participant>(config(domain, udp_only, "peer" + std::to_string(i))));
    ws.push_back(std::make_unique<transport::Writer<msg::VelocityCommand>>(*ps.back(), topic("r", i),
                                                                           transport::QosKind::kStream, 64));
    rs.push_back(std::make_unique<transport::Reader<msg::VelocityCommand>>(
        *ps.back(), topic("w", i), transport::QosKind::kStream, [](const msg::VelocityCommand&) {}, 8));
  }
  const char byte = 1;
  if (::write(ready_fd, &byte, 1) != 1) return 1;
  char buf;
  while (::read(stop_fd, &buf, 1) > 0) {
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Resident memory per DDS entity (writer, reader, remote participant)"};
  int domain = 97, count = 16, samples = 1000;
  bool udp_only = false;
  app.add_option("--domain", domain, "DDS domain")->capture_default_str();
  app.add_option("--count", count, "Entities of each kind")->check(CLI::Range(1, 256))->capture_default_str();
  app.add_option("--samples", samples, "Samples each writer writes (100 Hz for 10 s: 1000)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  app.add_flag("--udp-only", udp_only, "UDPv4 only (no shared memory), as between separate hosts");
  CLI11_PARSE(app, argc, argv);
  spdlog::set_level(spdlog::level::warn);
  // The child is forked before this process starts Fast DDS (its threads do not survive a fork).
  int ready[2], stop[2];
  if (::pipe(ready) != 0 || ::pipe(stop) != 0) return 1;
  const pid_t child = ::fork();
  if (child == 0) {
    ::close(ready[0]);
    ::close(stop[1]);
    char go;
    if (::read(stop[0], &go, 1) != 1) return 1;  // the parent's go
    return peers(domain, udp_only, count, ready[1], stop[0]);
  }
  ::close(ready[1]);
  ::close(stop[0]);
  const double before = rss_mib();
  transport::Participant p(config(domain, udp_only, "measured"));
  const double participant = rss_mib();
  std::vector<std::unique_ptr<transport::Writer<msg::VelocityCommand>>> ws;
  for (int i = 0; i < count; ++i)
    ws.push_back(std::make_unique<transport::Writer<msg::VelocityCommand>>(p, topic("w", i), transport::QosKind::kStream,
                                                                           transport::kStreamHistory));
  const double writers = rss_mib();
  std::vector<std::unique_ptr<transport::Reader<msg::VelocityCommand>>> rs;
  for (int i = 0; i < count; ++i)
    rs.push_back(std::make_unique<transport::Reader<msg::VelocityCommand>>(
        p, topic("r", i), transport::QosKind::kStream, [](const msg::VelocityCommand&) {}, 8));
  const double readers = rss_mib();
  const char go = 1;
  if (::write(stop[1], &go, 1) != 1) return 1;
  char ok;
  if (::read(ready[0], &ok, 1) != 1) return 1;
  // Every remote writer and reader matched, then a little longer for discovery to settle.
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  auto matched = [&] {
    for (const auto& w : ws)
      if (w->matched() < 1) return false;
    for (const auto& r : rs)
      if (r->matched() < 1) return false;
    return true;
  };
  while (!matched() && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const bool all = matched();
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double remote = rss_mib();
  msg::VelocityCommand c;
  for (int k = 0; k < samples; ++k)
    for (auto& w : ws) w->write(c);
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const double written = rss_mib();
  ::close(stop[1]);
  int status = 0;
  ::waitpid(child, &status, 0);
  std::printf("transport %s, %d of each\n", udp_only ? "UDPv4" : "shared memory + UDPv4", count);
  std::printf("  participant                 %7.3f MiB\n", participant - before);
  std::printf("  per stream writer (KEEP_LAST %d)  %7.3f MiB\n", transport::kStreamHistory, (writers - participant) / count);
  std::printf("  per stream reader (KEEP_LAST 8)  %7.3f MiB\n", (readers - writers) / count);
  std::printf("  per remote participant, its writer and reader matched%s  %7.3f MiB\n", all ? "" : " (NOT ALL MATCHED)",
              (remote - readers) / count);
  std::printf("  per writer after %d samples written and acknowledged  %7.3f MiB\n", samples,
              (written - remote) / count);
  return all ? 0 : 1;
}
