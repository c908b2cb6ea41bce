// formation_executor --robot R: applies velocity commands to robot R through a
// driver and publishes its true pose every control period (executor_node.h).

#include "executor_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Motion executor for one robot"};
  formation::ExecutorConfig cfg;
  std::string actuation = "ideal";
  cfg.service.add_to(app);
  app.add_option("--robot", cfg.robot, "Robot id (0 = leader)")->required();
  app.add_option("--seed", cfg.seed, "Seed of the simulated robot's wheel slip (the scenario's plant)")
      ->capture_default_str();
  app.add_option("--actuation", actuation, "ideal (command k over [t_k, t_k+Tc)) | on-arrival")
      ->check(CLI::IsMember({"ideal", "on-arrival"}))
      ->capture_default_str();
  app.add_option("--substeps", cfg.substeps, "Integration steps per period (on-arrival)")->capture_default_str();
  app.add_option("--robot-state", cfg.state_file,
                 "Simulated robot's state file: its pose survives an executor restart");
  CLI11_PARSE(app, argc, argv);
  cfg.actuation = actuation == "ideal" ? formation::Actuation::kIdeal : formation::Actuation::kOnArrival;
  return formation::runtime::run_service("formation_executor", cfg.service, [&] {
    formation::ExecutorNode node(cfg);
    return node.run();
  });
}
