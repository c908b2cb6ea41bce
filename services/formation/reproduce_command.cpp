// formation reproduce: the paper's Sections V-A and V-B in formation sim
// (Monte Carlo), Fig. 4 and Fig. 7, and a report checking each claim.

#include <cstdint>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "commands.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"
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
  bool figures = true;
};

/// One section: its scenario in formation sim, its outputs in DIR/NAME.
sim::SimResult run_section(const ReproduceArgs& a, const std::string& scenario, const std::string& name,
                           scenario::Scenario& sc) {
  sc = scenario::load_scenario(a.scenarios + "/" + scenario);
  sim::SimOptions o;
  o.trials = a.trials;
  o.seed = a.seed;
  if (auto e = o.validate()) throw std::invalid_argument(*e);
  const std::string dir = a.out + "/" + name;
  std::filesystem::create_directories(dir);
  std::cout << name << ": " << sc.name << ", " << a.trials << " trials, seed " << a.seed << std::endl;
  sim::SimResult r = sim::simulate(sc, o);
  sim::write_states_csv(dir + "/states.csv", r.rows);
  const nlohmann::json extra = {{"mode", "sim"}, {"seed", a.seed}};
  sim::write_summary_json(dir + "/summary.json", r.summary, sc.name, sc.tc, extra.dump());
  return r;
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
      "reproduce", "The paper's Sections V-A and V-B (formation sim): Fig. 4, Fig. 7 and a report of each claim");
  cmd->add_option("--out", a->out, "Output directory (V-A/, V-B/, fig4.png, fig7.png, report.md, report.json)")
      ->capture_default_str();
  cmd->add_option("--trials", a->trials, "Monte Carlo trials per section (the paper's N = 15)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Seed of every draw")->capture_default_str();
  cmd->add_option("--scenarios", a->scenarios,
                  "Directory with paper_simulation.pbtxt and paper_experiment.pbtxt (default: the shipped ones)");
  cmd->add_flag("!--no-figures", a->figures, "Only the report (no matplotlib)");
  return {cmd, [a]() {
    if (a->scenarios.empty()) a->scenarios = default_scenarios();
    std::filesystem::create_directories(a->out);
    scenario::Scenario sim_sc, exp_sc;
    const sim::SimResult va = run_section(*a, "paper_simulation.pbtxt", "V-A", sim_sc);
    const sim::SimResult vb = run_section(*a, "paper_experiment.pbtxt", "V-B", exp_sc);
    std::vector<Claim> claims = judge_simulation(va.rows, a->trials, sim_sc);
    for (auto& c : judge_experiment(vb.rows, a->trials, exp_sc)) claims.push_back(c);
    const nlohmann::json meta = {
        {"command", "formation reproduce --trials " + std::to_string(a->trials) + " --seed " + std::to_string(a->seed)},
        {"runtime", "sim"},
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
    std::cout << held << " of " << claims.size() << " claims held; wrote " << a->out << "/report.md, report.json"
              << (a->figures ? ", fig4.png, fig7.png" : "") << "\n";
    return held == claims.size() ? 0 : kNotReproducedExit;
  }};
}

}  // namespace formation::cli
