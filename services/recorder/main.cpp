// formation_recorder: the run recorder (recorder_node.h).

#include "recorder_node.h"

int main(int argc, char** argv) {
  CLI::App app{"Run recorder"};
  formation::RecorderConfig cfg;
  cfg.service.add_to(app);
  app.add_option("--out", cfg.out, "Record file (record.pb)")->required();
  app.add_option("--process", cfg.processes, "Command lines of the run's processes (for the header)");
  app.add_flag("--best-effort", cfg.best_effort,
               "Take the control streams best-effort: never hold their writers back, lose samples instead");
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_recorder", cfg.service, [&] {
    formation::RecorderNode node(cfg);
    return node.run();
  });
}
