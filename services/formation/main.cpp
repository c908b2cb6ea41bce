// formation: run, simulate, evaluate and plot vision-based leader-follower
// formations (Mariottini et al., T-RO 2009). `formation --help` lists commands.

#include <exception>
#include <iostream>
#include <vector>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"Vision-based leader-follower formation control"};
  app.require_subcommand(1);
  const std::vector<formation::cli::Command> commands = {
      formation::cli::add_sim_command(app),
      formation::cli::add_plot_command(app),
      formation::cli::add_vision_eval_command(app),
      formation::cli::add_vision_demo_command(app),
      formation::cli::add_run_command(app),
      formation::cli::add_delay_sweep_command(app),
      formation::cli::add_check_command(app),
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (const auto& c : commands)
      if (c.app->parsed()) return c.run();
  } catch (const std::exception& e) {
    std::cerr << "formation: error: " << e.what() << "\n";
    return 1;
  }
  return 1;
}
