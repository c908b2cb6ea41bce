// formation sim SCENARIO --trials N --seed S --out DIR

#include <filesystem>
#include <iostream>

#include "commands.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"

namespace formation::cli {

Command add_sim_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("sim", "Run a scenario in one process (Monte Carlo)");
  struct Args {
    std::string scenario;
    std::string out = "out/sim";
    sim::SimOptions options;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("scenario", args->scenario, "Scenario file (.pbtxt)")->required();
  cmd->add_option("--trials", args->options.trials, "Monte Carlo trials")->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "Random seed")->capture_default_str();
  cmd->add_option("--out", args->out, "Output directory")->capture_default_str();
  cmd->add_flag("--control-on-truth", args->options.control_on_truth,
                "Drive the controller with the true state instead of the estimate");
  cmd->add_flag("!--noise", args->options.measurement_noise, "No measurement noise");
  return {cmd, [args]() {
    if (auto err = args->options.validate()) throw std::invalid_argument(*err);
    const scenario::Scenario sc = scenario::load_scenario(args->scenario);
    std::filesystem::create_directories(args->out);
    std::cout << "scenario " << sc.name << ": " << sc.follower_count() << " follower(s), "
              << sc.duration << " s at Tc = " << sc.tc << " s\n";
    const sim::SimResult res = sim::simulate(sc, args->options);
    sim::print_summary(res.summary);
    const std::string dir = args->out;
    sim::write_states_csv(dir + "/states.csv", res.rows);
    sim::write_summary_json(dir + "/summary.json", res.summary, sc.name, sc.tc,
                            "{\"mode\": \"sim\", \"seed\": " + std::to_string(args->options.seed) + "}");
    std::cout << "wrote " << dir << "/states.csv, " << dir << "/summary.json\n";
    return 0;
  }};
}

}  // namespace formation::cli
