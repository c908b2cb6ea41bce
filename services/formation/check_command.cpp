// `formation check SCENARIO`: loads and validates a scenario, prints what it
// holds, defaults filled in (or, with --followers, only its follower count, for scripts).
#include <iostream>
#include <memory>

#include "commands.h"
#include "formation/scenario/scenario.h"

namespace formation::cli {

Command add_check_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("check", "Validate a scenario and print what it holds");
  auto path = std::make_shared<std::string>();
  auto followers_only = std::make_shared<bool>(false);
  auto architecture = std::make_shared<std::string>();
  cmd->add_option("scenario", *path, "Scenario file (.pbtxt)")->required();
  cmd->add_flag("--followers", *followers_only, "Print only the number of followers");
  add_architecture_option(*cmd, *architecture);
  return {cmd, [path, followers_only, architecture]() {
            const scenario::Scenario sc = scenario::load_scenario(*path, *architecture);
            if (*followers_only) {
              std::cout << sc.follower_count() << "\n";
              return 0;
            }
            std::cout << scenario::describe(sc);
            return 0;
          }};
}

}  // namespace formation::cli
