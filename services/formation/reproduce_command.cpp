// formation reproduce: the paper's Sections V-A and V-B, Monte Carlo in formation
// sim or trial by trial in formation run (--lockstep or on the wall clock), Fig. 4 and Fig. 7, and a
// report checking each claim.

#include <signal.h>
#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "commands.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"
#include "launcher.h"
#include "reproduce.h"

namespace formation::cli {
namespace {

/// Exit code of a reproduction that ran but whose claims did not all hold.
constexpr int kNotReproducedExit = 4;

/// The shipped scenarios: an install's share/formation/scenarios beside
/// bin/, else the source tree this binary was built from.
std::string default_scenarios() {
  const std::filesystem::path installed =
      std::filesystem::path(executable_dir()) / ".." / "share" / "formation" / "scenarios";
  if (std::filesystem::exists(installed / "paper_simulation.pbtxt")) return installed.string();
  return FORMATION_SOURCE_DIR "/deploy/scenarios";
}

struct ReproduceArgs {
  std::string out = "out/reproduce";
  int trials = 15;
  std::uint64_t seed = 1;
  std::string scenarios;
  std::string runtime = "sim";
  /// Section V-B's cameras in lockstep or real time: geometric (the model's angles and
  /// noise) or render (320x240 panoramic frames through the blob detector).
  std::string vision = "geometric";
  int domain = 0;
  bool figures = true;
  /// sim only: sim::SimOptions::paper_state_noise (the paper's z on the true states).
  double paper_state_noise = 0.0;
};

/// A states.csv (sim::StepCsv's states table) as rows, of its own trials or, for
/// one `formation run` (trial 1 of its own), of Monte Carlo trial `trial`; the
/// phase (omega_L) is the scenario's plan, as formation sim's rows have it.
/// The report is judged on these, whatever the runtime: what it says can be
/// derived again from the files. Throws std::runtime_error naming the file
/// and line it cannot read.
std::vector<sim::StepRow> read_states(const std::string& path, const scenario::Scenario& sc,
                                      std::optional<int> trial = std::nullopt) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open");
  std::string line;
  std::getline(f, line);  // header: trial,t,follower,x_l,...,det_j,nees,rho_des,psi_des,omega_l,sd_rho (sim::StepCsv)
  std::vector<sim::StepRow> rows;
  for (std::size_t n = 2; std::getline(f, line); ++n) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');)
      v.push_back(cell.empty() ? std::nan("") : std::strtod(cell.c_str(), nullptr));
    if (v.size() == 20) v.push_back(std::nan(""));  // a row ending in an empty field
    if (v.size() != 21) throw std::runtime_error(path + ":" + std::to_string(n) + ": expected 21 fields");
    sim::StepRow r;
    r.trial = trial ? *trial : static_cast<int>(v[0]) - 1;
    r.t = v[1];
    r.step = static_cast<std::size_t>(std::lround(v[1] / sc.tc));
    r.follower = static_cast<int>(v[2]);
    r.leader = {v[3], v[4], v[5]};
    r.follower_pose = {v[6], v[7], v[8]};
    r.truth = core::State(v[9], v[10], v[11]);
    r.estimate = core::State(v[12], v[13], v[14]);
    r.det_j = v[15];
    r.nees = v[16];
    r.desired = core::Setpoint(v[17], v[18]);
    r.omega_l = sc.leader_input(r.step)(1);  // the plan's, whatever the file says (a run's is the estimator's)
    r.sd_rho = v[20];
    rows.push_back(r);
  }
  return rows;
}

/// Trial i as `formation run [--lockstep] --seed S --trial i`, the processes
/// over Fast DDS: lockstep draws what formation sim's trial i draws
/// (integration.lockstep_equals_sim); realtime the same noise keys on the
/// wall clock, with what timing does to the loop. Throws naming the run and
/// its log when one fails.
std::vector<sim::StepRow> run_trials(const ReproduceArgs& a, const std::string& scenario_path,
                                     const scenario::Scenario& sc, const std::string& dir, const std::string& vision) {
  std::vector<sim::StepRow> rows;
  const bool lockstep = a.runtime == "lockstep";
  for (int i = 0; i < a.trials; ++i) {
    const std::string out = dir + "/" + a.runtime + "/trial" + std::to_string(i + 1);
    std::filesystem::create_directories(out);
    Process p;
    p.name = "run";
    p.argv = {executable_dir() + "/formation", "run", scenario_path, "--seed", std::to_string(a.seed), "--trial",
              std::to_string(i), "--domain", std::to_string(a.domain), "--vision", vision, "--out", out};
    if (lockstep) p.argv.insert(p.argv.begin() + 3, "--lockstep");
    spawn(p, out);
    bool told = false;
    while (poll(p)) {
      // Told to stop: so is the trial's run (it stops its processes and summarises what ran).
      if (runtime::stop_requested() && !told) told = ::kill(p.pid, SIGTERM) == 0;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    const int code = WIFEXITED(p.status) ? WEXITSTATUS(p.status) : -1;
    if (told || runtime::stop_requested())
      throw Interrupted("reproduce interrupted (SIGINT or SIGTERM) in trial " + std::to_string(i + 1) + " of " +
                        std::to_string(a.trials) + " (" + a.runtime + "; its run exited " + std::to_string(code) +
                        ", log " + out + "/run.log); no report written");
    // 3: ended but degraded (its outputs written): in lockstep a verdict on
    // timing says nothing of the loop; in real time it is part of what is
    // reproduced, and said.
    if (code != 0 && code != 3)
      throw std::runtime_error("trial " + std::to_string(i + 1) + ": formation run exited " + std::to_string(code) +
                               " (log " + out + "/run.log)");
    const auto trial = read_states(out + "/states.csv", sc, i);
    rows.insert(rows.end(), trial.begin(), trial.end());
    std::cout << "  trial " << i + 1 << " of " << a.trials << " (" << a.runtime << ") done"
              << (code == 3 && !lockstep ? ": DEGRADED (" + out + "/summary.json: verdict_reasons)" : "") << std::endl;
  }
  return rows;
}

/// One section: its scenario's trials in the runtime asked for, its outputs
/// (states.csv, summary.json) in DIR/NAME. Returns the rows.
std::vector<sim::StepRow> run_section(const ReproduceArgs& a, const std::string& scenario, const std::string& name,
                                      scenario::Scenario& sc, const std::string& vision) {
  const std::string path = a.scenarios + "/" + scenario;
  sc = scenario::load_scenario(path);
  const std::string dir = a.out + "/" + name;
  std::filesystem::create_directories(dir);
  std::cout << name << ": " << sc.name << ", " << a.trials << " trials, seed " << a.seed << ", " << a.runtime
            << (vision == "render" ? ", rendered frames" : "") << std::endl;
  std::vector<sim::StepRow> rows;
  if (a.runtime != "sim") {
    rows = run_trials(a, path, sc, dir, vision);
  } else {
    sim::SimOptions o;
    o.trials = a.trials;
    o.seed = a.seed;
    o.paper_state_noise = a.paper_state_noise;
    if (auto e = o.validate()) throw std::invalid_argument(*e);
    rows = sim::simulate(sc, o).rows;
  }
  sim::write_states_csv(dir + "/states.csv", rows);
  rows = read_states(dir + "/states.csv", sc);
  const nlohmann::json extra = {
      {"mode", a.runtime}, {"seed", a.seed}, {"vision", vision}, {"paper_state_noise", a.paper_state_noise}};
  sim::write_summary_json(dir + "/summary.json", sim::summarize(rows, a.trials, sc.follower_count()), sc.name, sc.tc,
                          extra.dump());
  return rows;
}

/// A scale as the user would type it (0.5, 3, 1e-05), not std::to_string's six decimals.
std::string format_scale(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

/// The planned straight tracts (omega_L = 0) [s], as [[from, to], ...]: the
/// figures' shading, the same phases the summary takes.
nlohmann::json straight_tracts(const scenario::Scenario& sc) {
  nlohmann::json spans = nlohmann::json::array();
  std::optional<double> from;
  for (std::size_t k = 0; k <= sc.steps(); ++k) {
    const double t = static_cast<double>(k) * sc.tc;
    const bool straight = k < sc.steps() && sc.leader_input(k)(1) == 0.0;
    if (straight && !from) from = t;
    if (!straight && from) {
      spans.push_back({*from, t});
      from.reset();
    }
  }
  return spans;
}

}  // namespace

Command add_reproduce_command(CLI::App& app) {
  auto a = std::make_shared<ReproduceArgs>();
  auto* cmd = app.add_subcommand(
      "reproduce",
      "The paper's Sections V-A and V-B (formation sim, lockstep or real-time runs): Fig. 4, Fig. 7 and a report");
  cmd->add_option("--out", a->out, "Output directory (V-A/, V-B/, fig4.png, fig7.png, report.md, report.json)")
      ->capture_default_str();
  cmd->add_option("--trials", a->trials, "Monte Carlo trials per section (the paper's N = 15)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Seed of every draw")->capture_default_str();
  cmd->add_option("--runtime", a->runtime,
                  "sim: formation sim (Monte Carlo in one process); lockstep: each trial as formation run --lockstep "
                  "--trial I, the processes over Fast DDS, drawing what sim draws; realtime: each trial as formation "
                  "run --trial I on the wall clock (40 s + 70 s a trial)")
      ->check(CLI::IsMember({"sim", "lockstep", "realtime"}))
      ->capture_default_str();
  cmd->add_option("--vision", a->vision,
                  "Section V-B's cameras with --runtime lockstep or realtime: geometric, or render (320x240 panoramic frames "
                  "through the blob detector, as the paper's experiment)")
      ->check(CLI::IsMember({"geometric", "render"}))
      ->capture_default_str();
  cmd->add_option("--domain", a->domain, "DDS domain of the lockstep or real-time runs")->check(CLI::Range(0, 232))->capture_default_str();
  cmd->add_option("--scenarios", a->scenarios,
                  "Directory with paper_simulation.pbtxt and paper_experiment.pbtxt (default: the shipped ones)");
  cmd->add_option("--paper-state-noise", a->paper_state_noise,
                  "--runtime sim: the paper's process model (15) taken literally, each follower's true state pushed "
                  "by Tc z, z ~ N(0, SCALE Q) every period (docs/model.md, \"Process noise\"); 0: none")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_flag("!--no-figures", a->figures, "Only the report (no matplotlib)");
  return {cmd, [a]() {
            if (a->paper_state_noise > 0.0 && a->runtime != "sim")
              throw std::invalid_argument(
                  "--paper-state-noise needs --runtime sim (no executor knows its state relative to "
                  "the leader, so only formation sim can push it)");
            if (a->vision == "render" && a->runtime == "sim")
              throw std::invalid_argument(
                  "--vision render needs --runtime lockstep or realtime (formation sim has no cameras to render)");
            if (a->scenarios.empty()) a->scenarios = default_scenarios();
            // Runs as processes: a stop ends the trial's run in order (formation sim stops at once, as it always did).
            if (a->runtime != "sim") runtime::install_signal_handlers();
            std::filesystem::create_directories(a->out);
            scenario::Scenario sim_sc, exp_sc;
            // The paper's simulation had geometric angles; its experiment, cameras.
            const std::vector<sim::StepRow> va = run_section(*a, "paper_simulation.pbtxt", "V-A", sim_sc, "geometric");
            const std::vector<sim::StepRow> vb = run_section(*a, "paper_experiment.pbtxt", "V-B", exp_sc, a->vision);
            std::vector<Claim> claims = judge_simulation(va, a->trials, sim_sc);
            for (auto& c : judge_experiment(vb)) claims.push_back(c);
            const nlohmann::json meta = {
                {"command",
                 "formation reproduce --trials " + std::to_string(a->trials) + " --seed " + std::to_string(a->seed) +
                     " --runtime " + a->runtime + (a->vision == "render" ? " --vision render" : "") +
                     (a->paper_state_noise > 0.0 ? " --paper-state-noise " + format_scale(a->paper_state_noise)
                                                 : std::string())},
                {"paper_state_noise", a->paper_state_noise},
                {"runtime", a->runtime},
                {"vision_v_b", a->vision},
                {"trials", a->trials},
                {"seed", a->seed},
                {"scenarios", {sim_sc.source, exp_sc.source}},
                {"straight_tracts", {{"V-A", straight_tracts(sim_sc)}, {"V-B", straight_tracts(exp_sc)}}}};
            write_report(a->out, claims, meta.dump());
            if (a->figures) run_python_script("formation_reproduce_figures.py", {a->out});
            std::size_t held = 0;
            for (const auto& c : claims) {
              held += c.held;
              std::cout << "  " << c.id << (c.held ? "  held      " : "  NOT HELD  ") << c.measured << "\n";
            }
            std::cout << held << " of " << claims.size() << " claims held; wrote " << a->out
                      << "/report.md, report.json" << (a->figures ? ", fig4.png, fig7.png" : "") << "\n";
            return held == claims.size() ? 0 : kNotReproducedExit;
          }};
}

}  // namespace formation::cli
