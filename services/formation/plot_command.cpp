// formation plot DIR: the paper's Fig. 4 from a run directory (matplotlib).

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <vector>

#include "commands.h"

namespace formation::cli {

std::string executable_dir() {
  std::array<char, 4096> buf{};
  const ssize_t n = ::readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  if (n <= 0) throw std::runtime_error("cannot resolve /proc/self/exe");
  return std::filesystem::path(std::string(buf.data(), static_cast<std::size_t>(n)))
      .parent_path()
      .string();
}

void run_python_script(const std::string& script_name, const std::vector<std::string>& args) {
  const std::string script = executable_dir() + "/" + script_name;
  // Debian's interpreter, where python3-matplotlib lives, whatever PATH says.
  const char* python = std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  std::vector<std::string> argv = {python, script};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> cargs;
  for (auto& a : argv) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    ::execvp(python, cargs.data());
    std::perror("exec python3");
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error(script_name + " failed (needs python3-matplotlib)");
}

Command add_plot_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("plot", "Render Fig. 4 (trajectories, NEES, det J, range error) of a run");
  auto dir = std::make_shared<std::string>();
  auto format = std::make_shared<std::string>("png");
  cmd->add_option("dir", *dir, "Run directory (states.csv, summary.json)")->required();
  cmd->add_option("--format", *format, "png, pdf or svg")
      ->check(CLI::IsMember({"png", "pdf", "svg"}))
      ->capture_default_str();
  return {cmd, [dir, format]() {
    for (const char* f : {"states.csv", "summary.json"})
      if (!std::filesystem::exists(std::filesystem::path(*dir) / f))
        throw std::runtime_error(*dir + ": no " + f + " (is this a run directory?)");
    run_python_script("formation_plot.py", {*dir, *format});
    return 0;
  }};
}

}  // namespace formation::cli
