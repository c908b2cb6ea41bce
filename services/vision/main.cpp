// formation_vision --robot R: the camera of robot R (vision_node.h).

#include "vision_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Vision service for one robot"};
  formation::VisionConfig cfg;
  cfg.service.add_to(app);
  app.add_option("--robot", cfg.robot, "Robot id (0 = leader)")->required();
  app.add_option("--source", cfg.source, "geometric | render | video:URI")->capture_default_str();
  app.add_option("--seed", cfg.seed, "Noise seed")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_vision", cfg.service, [&] {
    formation::VisionNode node(cfg);
    return node.run();
  });
}
