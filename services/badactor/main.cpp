// formation_badactor: publishes invalid samples on every topic (badactor_node.h),
// for the fault tests. Never part of a real deployment.

#include "badactor_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Publishes invalid samples on every topic (fault tests)"};
  formation::BadActorConfig cfg;
  cfg.service.add_to(app);
  app.add_option("--rate", cfg.rate, "Bursts per wall second")->capture_default_str();
  app.add_option("--rogue-robot", cfg.rogue_robot,
                 "Instead: a rogue commander, plausible commands to robot N as the estimator would send them");
  app.add_option("--rogue-from", cfg.rogue_from, "Rogue commands from this simulated time [s]")->capture_default_str();
  app.add_option("--forge-health", cfg.forge_node,
                 "Instead: a forger, heartbeats claiming node N (role * 1000 + robot, e.g. 1001) with rejected = 777");
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_badactor", cfg.service, [&] {
    formation::BadActorNode node(cfg);
    return node.run();
  });
}
