// formation_group --robots A-B: the cameras and executors of followers A..B in
// one process (grouped mode: group_node.h), e.g. for q = 256 on 2 cores;
// with --estimators (decentralized) their estimators too; --robots 0: the
// leader's host (its camera, executor and the leader's estimator/controller).

#include "group_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Cameras and motion executors of several followers (or the leader's host) in one process"};
  formation::GroupConfig cfg;
  std::string robots, actuation = "ideal";
  cfg.service.add_to(app);
  app.add_option("--robots", robots,
                 "Followers hosted: A-B (or A); 0: the leader's host, with the leader's estimator/controller")
      ->required();
  app.add_option("--source", cfg.source, "Cameras: geometric | render | video:URI")->capture_default_str();
  app.add_option("--seed", cfg.seed, "Noise seed")->capture_default_str();
  app.add_option("--actuation", actuation, "ideal (command k over [t_k, t_k+Tc)) | on-arrival")
      ->check(CLI::IsMember({"ideal", "on-arrival"}))
      ->capture_default_str();
  app.add_option("--substeps", cfg.substeps, "Integration steps per period (on-arrival)")->capture_default_str();
  app.add_option("--robot-state-dir", cfg.state_dir,
                 "Directory of the simulated robots' state files (robot<j>.state): poses survive a restart");
  app.add_flag("--estimators", cfg.estimators,
               "Decentralized: each follower's estimator/controller in the group too (formation_estimator --follower J)");
  formation::runtime::add_estimator_option(app, cfg.delay_aware);
  formation::runtime::add_inputs_option(app, cfg.applied_inputs);
  CLI11_PARSE(app, argc, argv);
  cfg.actuation = actuation == "ideal" ? formation::Actuation::kIdeal : formation::Actuation::kOnArrival;
  return formation::runtime::run_service("formation_group", cfg.service, [&] {
    if (auto e = formation::GroupConfig::parse_robots(robots, cfg.first, cfg.last)) throw std::invalid_argument(*e);
    formation::GroupNode node(cfg);
    return node.run();
  });
}
