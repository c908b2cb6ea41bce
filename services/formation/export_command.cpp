// formation export FILE --csv DIR --mcap FILE: a run's record.pb as one CSV
// file per kind of sample (a spreadsheet, pandas or a plotting tool reads
// them) and as MCAP (Foxglove, the mcap CLI), on the live view's channels
// with their schemas, so a past run opens in Foxglove as a live one does.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>

#include "commands.h"
#include "formation/mcap/writer.h"
#include "formation/view/channels.h"
#include "formation/view/foxglove.h"
#include "formation/view/scene.h"
#include "formation/view/view_model.h"
#include "record_analysis.h"

namespace formation::cli {
namespace {

namespace pb = ::formation::proto;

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

/// Every sample as CSV, one file per kind, in the record's order.
class CsvExport {
 public:
  explicit CsvExport(const std::string& dir) : dir_((std::filesystem::create_directories(dir), dir)) {}

  void on(const pb::RecordEntry& e) {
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
          obs.row(t, e.observations().stamp())
              << ',' << e.observations().robot() << ',' << e.observations().capture_time() << ',' << a.target() << ','
              << a.angle() << ',' << a.area() << ',' << a.confidence() << ',' << a.seen() << '\n';
        break;
      case pb::RecordEntry::kCommand:
        cmd.row(t, e.command().stamp()) << ',' << e.command().robot() << ',' << e.command().v() << ','
                                        << e.command().omega() << '\n';
        break;
      case pb::RecordEntry::kLeaderInput: {
        const auto& x = e.leader_input();
        lin.row(t, x.stamp()) << ',' << x.v() << ',' << x.omega() << ',' << x.active() << ',' << x.excitation_on()
                              << ',' << x.planned_omega() << ',' << x.planned_x() << ',' << x.planned_y() << ','
                              << x.planned_theta() << ',' << x.cross_track() << '\n';
        break;
      }
      case pb::RecordEntry::kEstimate: {
        const auto& x = e.estimate();
        const auto p = [&](int i) { return x.covariance_size() == 9 ? x.covariance(4 * i) : NAN; };  // the diagonal
        auto& r = est.row(t, x.stamp());
        r << ',' << x.follower() << ',' << x.rho() << ',' << x.psi() << ',' << x.beta() << ',' << p(0) << ',' << p(1)
          << ',' << p(2) << ',' << x.det_j() << ',' << x.eoj_sigma_min() << ',';
        if (x.nees_valid()) r << x.nees();  // empty: no truth to compare with
        r << ',' << x.observable() << ',' << x.measured() << ',' << x.rho_des() << ',' << x.psi_des() << ','
          << x.leader_omega() << ',' << x.lost() << ',' << x.held() << '\n';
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
                             << h.foreign() << ',' << h.security_events() << ',' << h.wire_refused() << '\n';
        break;
      }
      default:
        break;
    }
  }

  void finish() {
    std::printf(
        "wrote %s: pose.csv %llu rows, observations.csv %llu, command.csv %llu, leader_input.csv %llu, "
        "estimate.csv %llu, setpoint.csv %llu, health.csv %llu\n",
        dir_.c_str(), static_cast<unsigned long long>(pose.close()), static_cast<unsigned long long>(obs.close()),
        static_cast<unsigned long long>(cmd.close()), static_cast<unsigned long long>(lin.close()),
        static_cast<unsigned long long>(est.close()), static_cast<unsigned long long>(set.close()),
        static_cast<unsigned long long>(hl.close()));
  }

 private:
  std::string dir_;
  Csv pose{dir_ + "/pose.csv", "robot,x,y,theta,applied_valid,applied_v,applied_omega"};
  Csv obs{dir_ + "/observations.csv", "robot,capture_time,target,angle,area,confidence,seen"};
  Csv cmd{dir_ + "/command.csv", "robot,v,omega"};
  Csv lin{dir_ + "/leader_input.csv",
          "v,omega,active,excitation_on,planned_omega,planned_x,planned_y,planned_theta,cross_track"};
  Csv est{dir_ + "/estimate.csv",
          "follower,rho,psi,beta,p_rho_rho,p_psi_psi,p_beta_beta,det_j,eoj_sigma_min,nees,observable,measured,rho_des,"
          "psi_des,leader_omega,lost,held"};
  Csv set{dir_ + "/setpoint.csv", "follower,rho,psi"};
  Csv hl{dir_ + "/health.csv",
         "node,topic,published,received,rejected,missed_deadlines,safety_events,foreign,"
         "security_events,wire_refused"};
};

/// The record as MCAP: each sample on the view's channel for it (log time:
/// when the recorder received it; publish time: its stamp), and at the view's
/// frame rate its 3D scene on /scene and the robots' frames on /tf, built by
/// the view's own model from the same entries. The run's header is a Metadata
/// record "run" (scenario, run id, followers, time scale, the scenario text).
class McapExport {
 public:
  /// Writes path.part, renamed to path by finish(): a failed export leaves no MCAP.
  McapExport(const std::string& path, mcap::Compression compression)
      : path_(path),
        part_(path + ".part"),
        file_(part_, std::ios::binary | std::ios::trunc),
        writer_(file_, options(compression)) {
    if (!file_) throw std::runtime_error(part_ + ": cannot open for writing");
    for (const auto& c : view::channel_specs()) {
      const std::uint16_t schema =
          writer_.add_schema(c.schema->full_name(), "protobuf", view::foxglove::file_descriptor_set(c.schema));
      channel_[c.id] = writer_.add_channel(schema, c.topic, "protobuf");
    }
  }

  void on(const pb::RecordEntry& e) {
    if (e.has_header()) {
      const pb::RecordHeader& h = e.header();
      writer_.add_metadata("run", {{"scenario", h.scenario_name()},
                                   {"run_id", h.run_id()},
                                   {"followers", std::to_string(h.followers())},
                                   {"time_scale", std::to_string(h.time_scale())},
                                   {"scenario_text", h.scenario_text()}});
    }
    const auto s = view::channel_sample(e);
    if (!s) return;
    const auto stamp = static_cast<std::uint64_t>(s->stamp->stamp_ns());
    const std::uint64_t log = e.receive_ns() > 0 ? static_cast<std::uint64_t>(e.receive_ns()) : stamp;
    const auto seq = static_cast<std::uint32_t>(s->stamp->seq());
    write(s->channel, seq, log, stamp, *s->sample);
    model_.ingest(e, static_cast<std::int64_t>(log));
    if (log >= next_scene_) {  // the view's frame: its scene and the robots' frames
      next_scene_ = log + kScenePeriodNs;
      const auto t = static_cast<std::int64_t>(log);
      write(view::kSceneChannel, frames_, log, log, view::scene_update(model_, t));
      write(view::kTfChannel, frames_++, log, log, view::transforms_of(model_, t));
    }
  }

  ~McapExport() {
    if (!finished_) {
      std::error_code ec;
      std::filesystem::remove(part_, ec);
    }
  }

  void finish() {
    const mcap::Statistics st = writer_.close();
    file_.close();
    if (!file_) throw std::runtime_error(part_ + ": write failed");
    std::filesystem::rename(part_, path_);
    finished_ = true;
    std::printf("wrote %s: %llu messages on %zu channels in %u chunks, %.1f MB\n", path_.c_str(),
                static_cast<unsigned long long>(st.messages), st.per_channel.size(), st.chunks, st.bytes / 1e6);
  }

 private:
  static constexpr std::uint64_t kScenePeriodNs = 40'000'000;  // the view's 25 frames per second

  static mcap::WriterOptions options(mcap::Compression c) {
    mcap::WriterOptions o;
    o.library = "formation export";
    o.compression = c;
    return o;
  }
  void write(view::ChannelId c, std::uint32_t seq, std::uint64_t log, std::uint64_t pub,
             const google::protobuf::Message& m) {
    writer_.write(channel_[c], seq, log, pub, m.SerializeAsString());
  }

  std::string path_, part_;
  std::ofstream file_;
  mcap::Writer writer_;
  bool finished_ = false;
  std::uint16_t channel_[view::kChannelEnd] = {};
  view::ViewModel model_;
  std::uint64_t next_scene_ = 0;
  std::uint32_t frames_ = 0;
};

struct ExportArgs {
  std::string file, csv, mcap;
  std::string compression = "zstd";
};

int run_export(const ExportArgs& a) {
  if (!std::filesystem::is_regular_file(a.file)) throw std::runtime_error(a.file + ": no such record");
  if (a.csv.empty() && a.mcap.empty())
    throw std::invalid_argument("formation export: say --csv DIR, --mcap FILE or both");
  std::unique_ptr<CsvExport> csv;
  std::unique_ptr<McapExport> mc;
  if (!a.csv.empty()) csv = std::make_unique<CsvExport>(a.csv);
  if (!a.mcap.empty())
    mc = std::make_unique<McapExport>(a.mcap,
                                      a.compression == "none" ? mcap::Compression::kNone : mcap::Compression::kZstd);
  std::uint64_t entries = 0;
  const bool clean = for_each_entry(a.file, [&](const pb::RecordEntry& e) {
    ++entries;
    if (csv) csv->on(e);
    if (mc) mc->on(e);
  });
  if (entries == 0 && !clean) throw std::runtime_error(a.file + ": not a record (its first entry cannot be read)");
  if (csv) csv->finish();
  if (mc) mc->finish();
  if (!clean)
    std::fprintf(stderr, "warning: %s ends with a truncated entry (every entry before it exported)\n", a.file.c_str());
  return 0;
}

}  // namespace

Command add_export_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("export",
                                 "A run record as CSV (one file per kind of sample) and/or MCAP (the live "
                                 "view's channels and schemas: opens in Foxglove)");
  auto a = std::make_shared<ExportArgs>();
  cmd->add_option("file", a->file, "A record.pb (formation run --out DIR writes DIR/record.pb)")->required();
  cmd->add_option("--csv", a->csv,
                  "Directory for pose.csv, observations.csv, command.csv, leader_input.csv, "
                  "estimate.csv, setpoint.csv, health.csv");
  cmd->add_option("--mcap", a->mcap, "MCAP file to write");
  cmd->add_option("--compression", a->compression, "The MCAP chunks' compression")
      ->check(CLI::IsMember({"zstd", "none"}))
      ->capture_default_str();
  return {cmd, [a]() { return run_export(*a); }};
}

}  // namespace formation::cli
