#pragma once
// Subcommands of the `formation` tool. Each registers its options on the CLI11
// app and returns the action to run after parsing (exit code).

#include <CLI/CLI.hpp>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace formation::cli {

using Action = std::function<int()>;

/// Exit code of a command stopped by SIGINT or SIGTERM (a shell's 128 + SIGINT).
constexpr int kInterruptedExit = 130;

/// Thrown by a command told to stop (SIGINT, SIGTERM) once it has stopped what
/// it started; what() says how far it got. `formation` exits kInterruptedExit.
struct Interrupted : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Command {
  CLI::App* app;  ///< the subcommand
  Action run;     ///< called when it was given
};

Command add_sim_command(CLI::App& app);
Command add_plot_command(CLI::App& app);
Command add_vision_eval_command(CLI::App& app);
Command add_vision_demo_command(CLI::App& app);
Command add_run_command(CLI::App& app);
Command add_delay_sweep_command(CLI::App& app);
Command add_check_command(CLI::App& app);
Command add_reproduce_command(CLI::App& app);
Command add_record_command(CLI::App& app);
Command add_topics_command(CLI::App& app);
Command add_echo_command(CLI::App& app);
Command add_hz_command(CLI::App& app);
Command add_export_command(CLI::App& app);
Command add_view_command(CLI::App& app);
Command add_play_command(CLI::App& app);

/// --architecture centralized|decentralized into `architecture` (empty: the scenario's).
CLI::Option* add_architecture_option(CLI::App& app, std::string& architecture);

/// Directory of the running executable (to find files shipped beside it).
std::string executable_dir();

/// Runs a Python script shipped beside the executable with /usr/bin/python3; throws if it fails.
void run_python_script(const std::string& script_name, const std::vector<std::string>& args);

}  // namespace formation::cli
