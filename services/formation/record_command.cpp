// formation record info|export: what a run's record.pb holds, and its samples
// as CSV files a spreadsheet, pandas or a plotting tool reads.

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
#include "record_analysis.h"

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

/// The stamp of an entry's sample and its kind's name, or nullptr for entries
/// that are not samples (header, counts, start, end).
const pb::Stamp* stamp_of(const pb::RecordEntry& e, const char** kind) {
  switch (e.kind_case()) {
    case pb::RecordEntry::kPose: *kind = "pose"; return &e.pose().stamp();
    case pb::RecordEntry::kObservations: *kind = "observations"; return &e.observations().stamp();
    case pb::RecordEntry::kCommand: *kind = "command"; return &e.command().stamp();
    case pb::RecordEntry::kLeaderInput: *kind = "leader_input"; return &e.leader_input().stamp();
    case pb::RecordEntry::kEstimate: *kind = "estimate"; return &e.estimate().stamp();
    case pb::RecordEntry::kSetpoint: *kind = "setpoint"; return &e.setpoint().stamp();
    case pb::RecordEntry::kHealth: *kind = "health"; return &e.health().stamp();
    default: return nullptr;
  }
}

struct KindStats {
  std::uint64_t samples = 0;
  std::set<std::uint32_t> sources;
  std::set<std::string> writers;  ///< participants (the GUID's first 12 bytes)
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
    const char* kind = nullptr;
    if (const pb::Stamp* s = stamp_of(e, &kind)) {
      KindStats& k = kinds[kind];
      ++k.samples;
      k.sources.insert(s->source());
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
  for (const auto& [name, k] : kinds) {
    const double span = k.last - k.first;
    j["kinds"][name] = {{"samples", k.samples},
                        {"sources", k.sources.size()},
                        {"writers", k.writers.size()},
                        {"first_t", std::isfinite(k.first) ? nlohmann::json(k.first) : nlohmann::json()},
                        {"last_t", std::isfinite(k.last) ? nlohmann::json(k.last) : nlohmann::json()},
                        {"per_sim_second", span > 0 ? nlohmann::json(k.samples / span) : nlohmann::json()}};
  }
  for (const auto& [topic, h] : health)
    j["health"][topic] = {{"t", h.stamp().sim_time()},        {"published", h.published()},
                          {"received", h.received()},         {"rejected", h.rejected()},
                          {"missed_deadlines", h.missed_deadlines()}, {"foreign", h.foreign()},
                          {"security_events", h.security_events()}};
  if (json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s: %llu entries, %s\n", path.c_str(), static_cast<unsigned long long>(entries),
              !clean ? "TRUNCATED (its last entry cut short: a recorder killed mid-write)"
              : has_end ? "complete (the recorder's end marker is there)"
                        : "no end marker (the recorder did not finish)");
  if (has_header)
    std::printf("run %s of %s: %u follower(s), time scale %g, %d processes\n",
                header.run_id().empty() ? "(no id)" : header.run_id().c_str(), header.scenario_name().c_str(),
                header.followers(), header.time_scale(), header.processes_size());
  else
    std::printf("no header (not written by formation_recorder?)\n");
  std::printf("%-13s %9s %8s %8s %10s %10s %12s\n", "kind", "samples", "sources", "writers", "first t", "last t",
              "per sim s");
  for (const auto& [name, k] : kinds)
    std::printf("%-13s %9llu %8zu %8zu %10.2f %10.2f %12.1f\n", name.c_str(),
                static_cast<unsigned long long>(k.samples), k.sources.size(), k.writers.size(),
                std::isfinite(k.first) ? k.first : NAN, std::isfinite(k.last) ? k.last : NAN,
                k.last > k.first ? k.samples / (k.last - k.first) : NAN);
  if (!health.empty()) {
    std::printf("%-32s %8s %10s %10s %9s %7s %8s\n", "last heartbeat", "t", "published", "received", "rejected",
                "missed", "foreign");
    for (const auto& [topic, h] : health)
      std::printf("%-32s %8.2f %10llu %10llu %9llu %7llu %8llu\n", topic.c_str(), h.stamp().sim_time(),
                  static_cast<unsigned long long>(h.published()), static_cast<unsigned long long>(h.received()),
                  static_cast<unsigned long long>(h.rejected()), static_cast<unsigned long long>(h.missed_deadlines()),
                  static_cast<unsigned long long>(h.foreign()));
  }
  if (foreign) std::printf("samples of other runs refused by the recorder: %llu\n", static_cast<unsigned long long>(foreign));
  return 0;
}

/// One CSV file with its header; every row is the stamp's fields and then the sample's.
class Csv {
 public:
  Csv(const std::string& path, const std::string& columns) : path_(path), f_(path) {
    if (!f_) throw std::runtime_error(path + ": cannot open for writing");
    f_ << "receive_ns,source,seq,stamp_ns,sim_time," << columns << "\n";
    f_.precision(17);
  }
  std::ostream& row(std::int64_t receive_ns, const pb::Stamp& s) {
    ++rows_;
    return f_ << receive_ns << ',' << s.source() << ',' << s.seq() << ',' << s.stamp_ns() << ',' << s.sim_time();
  }
  std::uint64_t close() {
    f_.close();
    if (!f_) throw std::runtime_error(path_ + ": write failed");
    return rows_;
  }

 private:
  std::string path_;
  std::ofstream f_;
  std::uint64_t rows_ = 0;
};

int record_export(const std::string& path, const std::string& dir) {
  std::filesystem::create_directories(dir);
  Csv pose(dir + "/pose.csv", "robot,x,y,theta,applied_valid,applied_v,applied_omega");
  Csv obs(dir + "/observations.csv", "robot,capture_time,target,angle,area,confidence,seen");
  Csv cmd(dir + "/command.csv", "robot,v,omega");
  Csv lin(dir + "/leader_input.csv", "v,omega");
  Csv est(dir + "/estimate.csv",
          "follower,rho,psi,beta,p_rho_rho,p_psi_psi,p_beta_beta,det_j,eoj_sigma_min,nees,observable,measured,rho_des,"
          "psi_des,leader_omega");
  Csv set(dir + "/setpoint.csv", "follower,rho,psi");
  Csv hl(dir + "/health.csv", "node,topic,published,received,rejected,missed_deadlines,safety_events,foreign,"
                              "security_events");
  std::uint64_t entries = 0;
  const bool clean = for_each_entry(path, [&](const pb::RecordEntry& e) {
    ++entries;
    const std::int64_t t = e.receive_ns();
    switch (e.kind_case()) {
      case pb::RecordEntry::kPose: {
        const auto& p = e.pose();
        pose.row(t, p.stamp()) << ',' << p.robot() << ',' << p.x() << ',' << p.y() << ',' << p.theta() << ','
                               << p.applied_valid() << ',' << p.applied_v() << ',' << p.applied_omega() << '\n';
        break;
      }
      case pb::RecordEntry::kObservations:
        // One row per view-angle: a frame of q + 1 blobs is q + 1 rows with its stamp.
        for (const auto& a : e.observations().angles())
          obs.row(t, e.observations().stamp()) << ',' << e.observations().robot() << ','
                                               << e.observations().capture_time() << ',' << a.target() << ','
                                               << a.angle() << ',' << a.area() << ',' << a.confidence() << ','
                                               << a.seen() << '\n';
        break;
      case pb::RecordEntry::kCommand:
        cmd.row(t, e.command().stamp()) << ',' << e.command().robot() << ',' << e.command().v() << ','
                                        << e.command().omega() << '\n';
        break;
      case pb::RecordEntry::kLeaderInput:
        lin.row(t, e.leader_input().stamp()) << ',' << e.leader_input().v() << ',' << e.leader_input().omega() << '\n';
        break;
      case pb::RecordEntry::kEstimate: {
        const auto& x = e.estimate();
        const auto p = [&](int i) { return x.covariance_size() == 9 ? x.covariance(4 * i) : NAN; };  // the diagonal
        auto& r = est.row(t, x.stamp());
        r << ',' << x.follower() << ',' << x.rho() << ',' << x.psi() << ',' << x.beta() << ',' << p(0) << ',' << p(1)
          << ',' << p(2) << ',' << x.det_j() << ',' << x.eoj_sigma_min() << ',';
        if (x.nees_valid()) r << x.nees();  // empty: no truth to compare with
        r << ',' << x.observable() << ',' << x.measured() << ',' << x.rho_des() << ',' << x.psi_des() << ','
          << x.leader_omega() << '\n';
        break;
      }
      case pb::RecordEntry::kSetpoint:
        set.row(t, e.setpoint().stamp()) << ',' << e.setpoint().follower() << ',' << e.setpoint().rho() << ','
                                         << e.setpoint().psi() << '\n';
        break;
      case pb::RecordEntry::kHealth: {
        const auto& h = e.health();
        hl.row(t, h.stamp()) << ',' << h.node() << ',' << h.topic() << ',' << h.published() << ',' << h.received()
                             << ',' << h.rejected() << ',' << h.missed_deadlines() << ',' << h.safety_events() << ','
                             << h.foreign() << ',' << h.security_events() << '\n';
        break;
      }
      default: break;
    }
  });
  if (entries == 0 && !clean) throw std::runtime_error(path + ": not a record (its first entry cannot be read)");
  std::printf("wrote %s: pose.csv %llu rows, observations.csv %llu, command.csv %llu, leader_input.csv %llu, "
              "estimate.csv %llu, setpoint.csv %llu, health.csv %llu\n",
              dir.c_str(), static_cast<unsigned long long>(pose.close()), static_cast<unsigned long long>(obs.close()),
              static_cast<unsigned long long>(cmd.close()), static_cast<unsigned long long>(lin.close()),
              static_cast<unsigned long long>(est.close()), static_cast<unsigned long long>(set.close()),
              static_cast<unsigned long long>(hl.close()));
  if (!clean) std::fprintf(stderr, "warning: %s ends with a truncated entry (every entry before it exported)\n", path.c_str());
  return 0;
}

}  // namespace

Command add_record_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("record", "Inspect a run's record.pb: info, export");
  cmd->require_subcommand(1);
  struct Args {
    std::string file, out;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  auto* info = cmd->add_subcommand("info", "What a record holds: its run, each kind of sample (count, sources, "
                                           "writers, time span, rate), the last heartbeat of each process");
  info->add_option("file", a->file, "A record.pb (formation run --out DIR writes DIR/record.pb)")->required();
  info->add_flag("--json", a->json, "As JSON");
  auto* exp = cmd->add_subcommand("export", "Every sample as CSV, one file per kind (pose, observations, command, "
                                            "leader_input, estimate, setpoint, health)");
  exp->add_option("file", a->file, "A record.pb")->required();
  exp->add_option("--out", a->out, "Output directory")->required();
  return {cmd, [a, info, exp]() {
    if (!std::filesystem::is_regular_file(a->file)) throw std::runtime_error(a->file + ": no such record");
    if (info->parsed()) return record_info(a->file, a->json);
    if (exp->parsed()) return record_export(a->file, a->out);
    return 1;
  }};
}

}  // namespace formation::cli
