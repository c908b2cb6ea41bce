// formation_view: the live view of a run (view_node.h, view_server.h): a web
// page and the Foxglove WebSocket protocol on one port.

#include "view_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Live view of a run: a web page and Foxglove (ws://HOST:PORT) on one port"};
  formation::view_service::ViewConfig cfg;
  cfg.service.add_to(app);
  // The view learns what it shows from the run's samples: a scenario is optional
  // (formation run passes its own, as to every process).
  app.get_option("--scenario")->required(false);
  app.add_option("--port", cfg.server.port, "TCP port (0: any free one; the log line says which)")
      ->capture_default_str();
  app.add_option("--bind", cfg.server.bind,
                 "Address to listen on; anything but 127.0.0.1 shows the whole run to whoever connects")
      ->capture_default_str();
  app.add_option("--frame-rate", cfg.server.frame_rate, "Page frames and Foxglove scene updates per second")
      ->capture_default_str();
  app.add_option("--followers", cfg.followers, "Read robots 0..N from the start (default: learn them from the run)");
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_view", cfg.service, [&] {
    formation::view_service::ViewNode node(cfg);
    return node.run();
  });
}
