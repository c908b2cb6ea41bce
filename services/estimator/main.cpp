// formation_estimator: the estimator/controller, the leader's or (decentralized) a follower's (estimator_node.h).

#include "estimator_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Leader estimator/controller"};
  formation::EstimatorConfig cfg;
  cfg.service.add_to(app);
  app.add_option("--frame-wait", cfg.frame_wait, "Longest wait for a cycle's frames [control periods]")
      ->capture_default_str();
  app.add_option("--settle-range-sd", cfg.settle_range_sd,
                 "Back from lost, the follower stands until its range sd is at most this fraction of the range")
      ->capture_default_str();
  app.add_option("--settle-max", cfg.settle_max, "Back from lost, the longest the follower stands for that [s]")
      ->capture_default_str();
  app.add_option("--observable-threshold", cfg.observable_threshold, "|det Jbar| flagged observable above this")
      ->capture_default_str();
  formation::runtime::add_estimator_option(app, cfg.delay_aware);
  app.add_option("--history", cfg.history, "Delay-aware: steps back a frame may be fused")->capture_default_str();
  formation::runtime::add_inputs_option(app, cfg.applied_inputs);
  app.add_option("--follower", cfg.follower,
                 "Decentralized: run follower J's loop, on its host (its own command and estimate); 0: the leader's "
                 "host (the plan)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_estimator", cfg.service, [&] {
    formation::EstimatorNode node(cfg);
    return node.run();
  });
}
