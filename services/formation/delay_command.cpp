// formation delay-sweep SCENARIO --links eta,cmd --delays 0,20,50,100,200,400ms
//   --trials N --out DIR: the cost of breaking the paper's no-delay assumption
// (Sec. II-C), naive against delay-aware estimation, in the in-process
// simulator (Monte Carlo), into DIR/delay.json and DIR/delay.png.

#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.h"
#include "formation/netem/netem.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"

namespace formation::cli {
namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

/// "0,20,50,100ms": the unit written on the last value applies to bare ones. Seconds.
std::vector<double> parse_delays(const std::string& list) {
  std::vector<std::string> items = split(list);
  if (items.empty()) throw std::invalid_argument("--delays must list at least one delay (got \"" + list + "\")");
  std::string unit;
  for (auto it = items.back().rbegin(); it != items.back().rend() && std::isalpha(static_cast<unsigned char>(*it)); ++it)
    unit.insert(unit.begin(), *it);
  std::vector<double> out;
  for (auto& v : items) {
    const bool bare = !std::isalpha(static_cast<unsigned char>(v.back()));
    out.push_back(netem::parse_link_fault("cmd:delay=" + v + (bare ? unit : "")).delay);
  }
  return out;
}

}  // namespace

Command add_delay_sweep_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("delay-sweep", "Formation and estimation error versus link delay, naive vs delay-aware");
  struct Args {
    std::string scenario, out = "out/delay", links, delays = "0,20,50,100,200,400ms";
    std::string architecture;
    std::string jitter = "0ms";
    double drop = 0.0;
    int trials = 10;
    std::uint64_t seed = 1;
    std::size_t history = 100;
    bool applied_inputs = true;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("scenario", a->scenario, "Scenario file (.pbtxt)")->required();
  cmd->add_option("--links", a->links,
                  "Links to delay, one item at a time, an item's links (joined by +) together: obs, xi, eta, cmd, "
                  "leader_input; default eta,cmd centralized, xi,leader_input decentralized");
  add_architecture_option(*cmd, a->architecture);
  cmd->add_option("--delays", a->delays, "Delays, e.g. 0,20,50,100ms")->capture_default_str();
  cmd->add_option("--jitter", a->jitter, "Uniform jitter added to each delay, e.g. 10ms")->capture_default_str();
  cmd->add_option("--drop", a->drop, "Loss probability on the delayed link")->capture_default_str();
  cmd->add_option("--trials", a->trials, "Monte Carlo trials per point")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Seed")->capture_default_str();
  cmd->add_option("--history", a->history, "Delay-aware history [steps]")->capture_default_str();
  runtime::add_inputs_option(*cmd, a->applied_inputs);
  cmd->add_option("--out", a->out, "Output directory")->capture_default_str();
  return {cmd, [a]() {
            scenario::Scenario sc = scenario::load_scenario(a->scenario);
            if (!a->architecture.empty()) sc.architecture = *loop::parse_architecture(a->architecture);
            const bool decentralized = sc.architecture == loop::Architecture::kDecentralized;
            const std::vector<double> delays = parse_delays(a->delays);
            const std::vector<std::string> links = split(!a->links.empty() ? a->links
                                                         : decentralized   ? "xi,leader_input"
                                                                           : "eta,cmd");
            if (links.empty()) throw std::invalid_argument("--links must name at least one link");
            std::filesystem::create_directories(a->out);
            nlohmann::json rows = nlohmann::json::array();
            std::printf("%s\n", loop::to_string(sc.architecture));
            std::printf("%-5s %9s  %-12s %14s %16s %13s %8s\n", "link", "delay_ms", "estimator", "|rho-rho_des|",
                        "|rho_hat-rho|", "NEES in band", "dropped");
            for (const auto& link : links) {
              for (double delay : delays) {
                double naive_error = 0.0;
                for (const auto kind : {sim::EstimatorKind::kNaive, sim::EstimatorKind::kDelayAware}) {
                  sim::SimOptions o;
                  o.trials = a->trials;
                  o.seed = a->seed;
                  o.estimator = kind;
                  o.history_steps = a->history;
                  o.applied_inputs = a->applied_inputs;
                  o.keep_rows = false;  // the summary is all a point needs
                  std::stringstream together(link);
                  for (std::string one; std::getline(together, one, '+');) {
                    std::ostringstream spec;
                    spec << one << ":delay=" << delay << "s:jitter=" << a->jitter << ":drop=" << a->drop;
                    o.faults.push_back(netem::parse_link_fault(spec.str()));
                  }
                  if (auto e = o.validate()) throw std::invalid_argument(*e);
                  const sim::SimResult r = sim::simulate(sc, o);
                  const sim::PhaseStats& c = r.summary.curved;
                  const bool naive = kind == sim::EstimatorKind::kNaive;
                  if (naive) naive_error = c.rho_error_mean_abs;
                  rows.push_back({{"architecture", loop::to_string(sc.architecture)},
                                  {"link", link},
                                  {"delay_ms", delay * 1e3},
                                  {"estimator", runtime::estimator_name(!naive)},
                                  {"rho_error_mean_abs", c.rho_error_mean_abs},
                                  {"rho_estimate_error_mean_abs", c.rho_estimate_error_mean_abs},
                                  {"nees_in_band_fraction", c.nees_in_band_fraction},
                                  {"dropped", r.links.dropped + r.links.too_old},
                                  {"lost_on_link", r.links.dropped},
                                  {"too_old", r.links.too_old},
                                  {"trials", a->trials}});
                  std::printf("%-5s %9.1f  %-12s %12.4f m %14.4f m %12.1f%% %8llu", link.c_str(), delay * 1e3,
                              runtime::estimator_name(!naive), c.rho_error_mean_abs, c.rho_estimate_error_mean_abs,
                              100.0 * c.nees_in_band_fraction,
                              static_cast<unsigned long long>(r.links.dropped + r.links.too_old));
                  if (!naive && c.rho_error_mean_abs > 0)
                    std::printf("   naive/aware %.1fx", naive_error / c.rho_error_mean_abs);
                  std::printf("\n");
                }
              }
            }
            nlohmann::json doc = {{"scenario", sc.name},
                                  {"architecture", loop::to_string(sc.architecture)},
                                  {"trials", a->trials},
                                  {"seed", a->seed},
                                  {"jitter", a->jitter},
                                  {"drop", a->drop},
                                  {"inputs", runtime::inputs_name(a->applied_inputs)},
                                  {"phase", "curved"},
                                  {"rows", rows}};
            const std::string path = a->out + "/delay.json";
            std::ofstream(path) << rows.dump(2) << "\n";
            std::ofstream(a->out + "/delay_meta.json") << doc.dump(2) << "\n";
            run_python_script("formation_plot_delay.py", {a->out});
            std::cout << "wrote " << path << ", " << a->out << "/delay.png\n";
            return 0;
          }};
}

}  // namespace formation::cli
