// formation: run, simulate, evaluate and plot vision-based leader-follower
// formations (Mariottini et al., T-RO 2009). `formation --help` lists commands.

#include <exception>
#include <string>
#include <iostream>
#include <vector>

#include "commands.h"

#ifdef FORMATION_HAS_TRANSPORT
#include <fastrtps/config.h>
#endif

namespace {
/// What a bug report needs: the version, the commit, the middleware.
std::string version_text() {
  std::string v = std::string("formation ") + FORMATION_VERSION + " (git " + FORMATION_GIT_COMMIT + ")";
#ifdef FORMATION_HAS_TRANSPORT
  v += ", Fast DDS " FASTRTPS_VERSION_STR;
#else
  v += ", built without Fast DDS";
#endif
  return v;
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Vision-based leader-follower formation control"};
  app.set_version_flag("--version", version_text());
  app.require_subcommand(0, 1);
  const std::vector<formation::cli::Command> commands = {
      formation::cli::add_sim_command(app),
      formation::cli::add_plot_command(app),
      formation::cli::add_vision_eval_command(app),
      formation::cli::add_vision_demo_command(app),
      formation::cli::add_run_command(app),
      formation::cli::add_delay_sweep_command(app),
      formation::cli::add_check_command(app),
      formation::cli::add_reproduce_command(app),
      formation::cli::add_record_command(app),
      formation::cli::add_topics_command(app),
      formation::cli::add_echo_command(app),
      formation::cli::add_hz_command(app),
      formation::cli::add_export_command(app),
      formation::cli::add_view_command(app),
      formation::cli::add_play_command(app),
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (app.get_subcommands().empty()) {
    // No command: say what there is (not an error).
    std::cout << app.help();
    return 0;
  }
  try {
    for (const auto& c : commands)
      if (c.app->parsed()) return c.run();
  } catch (const formation::cli::Interrupted& e) {
    std::cerr << "formation: " << e.what() << "\n";
    return formation::cli::kInterruptedExit;
  } catch (const std::exception& e) {
    std::cerr << "formation: error: " << e.what() << "\n";
    return 1;
  }
  return 1;
}
