// formation record info: what a run's record.pb holds.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "commands.h"
#include "formation/view/channels.h"
#include "record_analysis.h"

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

/// One source's samples of one kind: their seqs and simulated times.
struct StreamStats {
  std::uint64_t n = 0, min_seq = UINT64_MAX, max_seq = 0;
  double last_t = -INFINITY, max_gap = 0;  ///< [s, simulated]
  /// Seqs between the first and the last that the record lacks (each source numbers its samples 1, 2, ...).
  std::uint64_t missing() const { return n == 0 || max_seq - min_seq + 1 < n ? 0 : max_seq - min_seq + 1 - n; }
};

struct KindStats {
  std::uint64_t samples = 0;
  std::set<std::uint32_t> sources;
  std::map<std::uint32_t, StreamStats> streams;
  std::set<std::string> writers;              ///< participants (the GUID's first 12 bytes)
  double first = INFINITY, last = -INFINITY;  ///< sim time [s]
};

int record_info(const std::string& path, bool json) {
  pb::RecordHeader header;
  bool has_header = false, has_end = false;
  std::uint64_t foreign = 0, entries = 0;
  std::map<std::string, KindStats> kinds;
  std::map<std::string, pb::HealthRec> health;  // newest heartbeat per health topic
  const bool clean = for_each_entry(path, [&](const pb::RecordEntry& e) {
    ++entries;
    if (e.has_header()) {
      header = e.header();
      has_header = true;
    }
    if (e.has_end()) {
      has_end = true;
      foreign = e.end().foreign();
    }
    if (const auto sample = view::entry_sample(e)) {
      const pb::Stamp* s = sample->stamp;
      KindStats& k = kinds[sample->kind];
      ++k.samples;
      k.sources.insert(s->source());
      StreamStats& st = k.streams[s->source()];
      ++st.n;
      st.min_seq = std::min<std::uint64_t>(st.min_seq, s->seq());
      st.max_seq = std::max<std::uint64_t>(st.max_seq, s->seq());
      if (std::isfinite(s->sim_time())) {
        if (std::isfinite(st.last_t)) st.max_gap = std::max(st.max_gap, s->sim_time() - st.last_t);
        st.last_t = std::max(st.last_t, s->sim_time());
      }
      if (!e.writer().empty()) k.writers.insert(e.writer().substr(0, 12));
      if (std::isfinite(s->sim_time())) {
        k.first = std::min(k.first, s->sim_time());
        k.last = std::max(k.last, s->sim_time());
      }
    }
    if (e.has_health()) {
      pb::HealthRec& h = health[e.health().topic().empty() ? "?" : e.health().topic()];
      if (e.health().stamp().stamp_ns() >= h.stamp().stamp_ns()) h = e.health();
    }
  });
  if (entries == 0 && !clean) throw std::runtime_error(path + ": not a record (its first entry cannot be read)");
  nlohmann::json j;
  j["file"] = path;
  j["entries"] = entries;
  j["complete"] = clean && has_end;
  j["truncated"] = !clean;
  if (has_header)
    j["header"] = {{"scenario", header.scenario_name()},
                   {"run_id", header.run_id()},
                   {"followers", header.followers()},
                   {"time_scale", header.time_scale()},
                   {"processes", header.processes_size()}};
  j["foreign"] = foreign;
  auto missing = [](const KindStats& k) {
    std::uint64_t m = 0;
    for (const auto& [src, st] : k.streams) m += st.missing();
    return m;
  };
  auto max_gap = [](const KindStats& k) {
    double g = 0;
    for (const auto& [src, st] : k.streams) g = std::max(g, st.max_gap);
    return g;
  };
  // Lossless is the streams' property: health and setpoints are state (keep-last 1,
  // a newer sample replaces one not yet delivered), their missing seqs are no loss.
  auto is_state = [](const std::string& kind) { return kind == "health" || kind == "setpoint"; };
  std::uint64_t missing_all = 0;
  double first = INFINITY, last = -INFINITY;
  for (const auto& [name, k] : kinds) {
    if (!is_state(name)) missing_all += missing(k);
    first = std::min(first, k.first);
    last = std::max(last, k.last);
  }
  j["lossless"] = missing_all == 0;
  j["duration"] = last >= first ? nlohmann::json(last - first) : nlohmann::json();
  for (const auto& [name, k] : kinds) {
    const double span = k.last - k.first;
    j["kinds"][name] = {{"samples", k.samples},
                        {"missing", missing(k)},
                        {"max_gap", max_gap(k)},
                        {"sources", k.sources.size()},
                        {"writers", k.writers.size()},
                        {"first_t", std::isfinite(k.first) ? nlohmann::json(k.first) : nlohmann::json()},
                        {"last_t", std::isfinite(k.last) ? nlohmann::json(k.last) : nlohmann::json()},
                        {"per_sim_second", span > 0 ? nlohmann::json(k.samples / span) : nlohmann::json()}};
  }
  for (const auto& [topic, h] : health)
    j["health"][topic] = {{"t", h.stamp().sim_time()},
                          {"published", h.published()},
                          {"received", h.received()},
                          {"rejected", h.rejected()},
                          {"missed_deadlines", h.missed_deadlines()},
                          {"foreign", h.foreign()},
                          {"security_events", h.security_events()},
                          {"wire_refused", h.wire_refused()}};
  if (json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s: %llu entries, %s\n", path.c_str(), static_cast<unsigned long long>(entries),
              !clean    ? "TRUNCATED (its last entry cut short: a recorder killed mid-write)"
              : has_end ? "complete (the recorder's end marker is there)"
                        : "no end marker (the recorder did not finish)");
  if (has_header)
    std::printf("run %s of %s: %u follower(s), time scale %g, %d processes\n",
                header.run_id().empty() ? "(no id)" : header.run_id().c_str(), header.scenario_name().c_str(),
                header.followers(), header.time_scale(), header.processes_size());
  else
    std::printf("no header (not written by formation_recorder?)\n");
  if (last >= first) std::printf("duration %.2f s simulated, [%.2f, %.2f]\n", last - first, first, last);
  std::printf("%-13s %9s %8s %8s %10s %10s %12s %9s %9s\n", "kind", "samples", "sources", "writers", "first t",
              "last t", "per sim s", "missing", "max gap");
  for (const auto& [name, k] : kinds)
    std::printf("%-13s %9llu %8zu %8zu %10.2f %10.2f %12.1f %9llu %9.3f\n", name.c_str(),
                static_cast<unsigned long long>(k.samples), k.sources.size(), k.writers.size(),
                std::isfinite(k.first) ? k.first : NAN, std::isfinite(k.last) ? k.last : NAN,
                k.last > k.first ? k.samples / (k.last - k.first) : NAN, static_cast<unsigned long long>(missing(k)),
                max_gap(k));
  std::printf(missing_all == 0
                  ? "lossless: every stream's samples are all there (no seq missing; health and setpoints are state, "
                    "keep-last 1)\n"
                  : "NOT lossless: %llu stream sample(s) missing (seqs a source published that the record lacks)\n",
              static_cast<unsigned long long>(missing_all));
  if (!health.empty()) {
    std::printf("%-32s %8s %10s %10s %9s %7s %8s\n", "last heartbeat", "t", "published", "received", "rejected",
                "missed", "foreign");
    for (const auto& [topic, h] : health)
      std::printf("%-32s %8.2f %10llu %10llu %9llu %7llu %8llu\n", topic.c_str(), h.stamp().sim_time(),
                  static_cast<unsigned long long>(h.published()), static_cast<unsigned long long>(h.received()),
                  static_cast<unsigned long long>(h.rejected()), static_cast<unsigned long long>(h.missed_deadlines()),
                  static_cast<unsigned long long>(h.foreign()));
  }
  if (foreign)
    std::printf("samples of other runs refused by the recorder: %llu\n", static_cast<unsigned long long>(foreign));
  return 0;
}

}  // namespace

Command add_record_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("record", "Inspect a run's record.pb: info (formation export converts one)");
  cmd->require_subcommand(1);
  struct Args {
    std::string file;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  auto* info = cmd->add_subcommand("info",
                                   "What a record holds: its run, each kind of sample (count, sources, "
                                   "writers, time span, rate), the last heartbeat of each process");
  info->add_option("file", a->file, "A record.pb (formation run --out DIR writes DIR/record.pb)")->required();
  info->add_flag("--json", a->json, "As JSON");
  return {cmd, [a, info]() {
            if (!std::filesystem::is_regular_file(a->file)) throw std::runtime_error(a->file + ": no such record");
            if (info->parsed()) return record_info(a->file, a->json);
            return 1;
          }};
}

}  // namespace formation::cli
