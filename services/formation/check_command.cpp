// `formation check SCENARIO`: loads and validates a scenario, prints what it
// holds (or, with --followers, only its follower count, for scripts).
#include <iostream>
#include <memory>

#include "commands.h"
#include "formation/scenario/scenario.h"

namespace formation::cli {

Command add_check_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("check", "Validate a scenario and print what it holds");
  auto path = std::make_shared<std::string>();
  auto followers_only = std::make_shared<bool>(false);
  cmd->add_option("scenario", *path, "Scenario file (.pbtxt)")->required();
  cmd->add_flag("--followers", *followers_only, "Print only the number of followers");
  return {cmd, [path, followers_only]() {
            const scenario::Scenario sc = scenario::load_scenario(*path);
            if (*followers_only) {
              std::cout << sc.follower_count() << "\n";
              return 0;
            }
            std::cout << sc.name << ": " << sc.follower_count() << " follower(s), " << sc.duration << " s at Tc = "
                      << sc.tc << " s (" << sc.steps() << " steps), " << sc.segments.size() << " leader tract(s)"
                      << (sc.loop ? " looped" : "") << (sc.inject.empty() ? "" : ", link faults") << "\n";
            return 0;
          }};
}

}  // namespace formation::cli
