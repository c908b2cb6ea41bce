// formation view --run-id ID: the live view of a running formation
// (formation_view, beside this executable), joined by its run id.

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>

#include "commands.h"
#include "formation/runtime/runtime.h"

namespace formation::cli {
namespace {

struct ViewArgs {
  std::string run_id, bind = "127.0.0.1", security, discovery_server;
  int domain = 0, port = 8765;
  bool udp_only = false;
};

}  // namespace

Command add_view_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "view", "Live view of a running formation: a web page and Foxglove (ws://HOST:PORT) on one port (passive)");
  auto a = std::make_shared<ViewArgs>();
  cmd->add_option("--run-id", a->run_id, "The run's id (formation run prints it)")->required();
  cmd->add_option("--domain", a->domain, "DDS domain")->check(CLI::Range(0, 232))->capture_default_str();
  cmd->add_option("--port", a->port, "TCP port (0: any free one)")->check(CLI::Range(0, 65535))->capture_default_str();
  cmd->add_option("--bind", a->bind, "Address to listen on; anything but 127.0.0.1 shows the run to whoever connects")
      ->capture_default_str();
  cmd->add_flag("--udp-only", a->udp_only, "UDPv4 only (the run's hosts are other machines)");
  cmd->add_option("--security", a->security, "DDS Security material (the tool identity of host 0's bundle)");
  cmd->add_option("--discovery-server", a->discovery_server, "The run's Discovery Server(s), IP:PORT[;IP:PORT...]");
  return {cmd, [a]() -> int {
    if (!runtime::parse_run_id(a->run_id))
      throw std::invalid_argument("--run-id " + a->run_id + ": not a run id (8 hex digits, as formation run prints)");
    const std::string exe = executable_dir() + "/formation_view";
    std::vector<std::string> args = {exe, "--run", a->run_id, "--domain", std::to_string(a->domain), "--port",
                                     std::to_string(a->port), "--bind", a->bind};
    if (a->udp_only) args.push_back("--udp-only");
    if (!a->security.empty()) args.insert(args.end(), {"--security", a->security});
    if (!a->discovery_server.empty()) args.insert(args.end(), {"--discovery-server", a->discovery_server});
    std::vector<char*> argv;
    for (auto& s : args) argv.push_back(s.data());
    argv.push_back(nullptr);
    ::execv(exe.c_str(), argv.data());
    throw std::runtime_error(exe + ": cannot start it (" + std::string(std::strerror(errno)) +
                             "); it is built with the services (FORMATION_BUILD_DDS=ON)");
  }};
}

}  // namespace formation::cli
