// formation sim SCENARIO --trials N --seed S --out DIR

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "commands.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"

namespace formation::cli {

CLI::Option* add_architecture_option(CLI::App& app, std::string& architecture) {
  return app
      .add_option("--architecture", architecture,
                  "centralized (the leader estimates and drives every follower) | decentralized (each follower "
                  "itself, on its host); default: the scenario's architecture")
      ->check(CLI::IsMember(
          {loop::to_string(loop::Architecture::kCentralized), loop::to_string(loop::Architecture::kDecentralized)}));
}

Command add_sim_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("sim", "Run a scenario in one process (Monte Carlo)");
  struct Args {
    std::string scenario;
    std::string out = "out/sim";
    sim::SimOptions options;
    std::vector<std::string> inject;
    bool delay_aware = false;
    bool no_noise = false;
    std::string architecture;
    std::string discretization;
    std::string range_coordinates;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("scenario", args->scenario, "Scenario file (.pbtxt)")->required();
  cmd->add_option("--trials", args->options.trials, "Monte Carlo trials")->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "Random seed")->capture_default_str();
  cmd->add_option("--out", args->out, "Output directory")->capture_default_str();
  cmd->add_flag("--control-on-truth", args->options.control_on_truth,
                "Drive the controller with the true state instead of the estimate");
  cmd->add_flag("--no-noise", args->no_noise, "Turn the cameras' measurement noise off");
  cmd->add_option("--inject", args->inject,
                  "Link fault LINK[:follower=N][:delay=T][:jitter=T][:dist=uniform|normal|exponential][:drop=P]"
                  "[:reorder], links obs, xi, eta, cmd (centralized), leader_input (decentralized); e.g. "
                  "eta:follower=2:delay=80ms:jitter=20ms:drop=0.05");
  add_architecture_option(*cmd, args->architecture);
  runtime::add_estimator_option(*cmd, args->delay_aware);
  cmd->add_option("--history", args->options.history_steps, "Delay-aware: steps back a measurement may be fused")
      ->capture_default_str();
  runtime::add_inputs_option(*cmd, args->options.applied_inputs);
  cmd->add_option("--discretization", args->discretization,
                  "The filters' prediction: exact (both robots' arcs) or euler (the paper's); default the scenario's")
      ->check(CLI::IsMember({"exact", "euler"}));
  cmd->add_option("--range-coordinates", args->range_coordinates,
                  "The filters' range correction: inverse (1 / rho) or range (rho, the paper's); default the "
                  "scenario's")
      ->check(CLI::IsMember({"inverse", "range"}));
  cmd->add_option("--paper-state-noise", args->options.paper_state_noise,
                  "The paper's process model (15) taken literally: each follower's true state pushed by Tc z, "
                  "z ~ N(0, SCALE Q) every period (Q the filter's; docs/model.md, \"Process noise\"); 0: none")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  return {cmd, [args]() {
            scenario::Scenario sc = scenario::load_scenario(args->scenario);
            if (!args->architecture.empty()) sc.architecture = *loop::parse_architecture(args->architecture);
            if (!args->discretization.empty())
              sc.discretization =
                  args->discretization == "euler" ? core::Discretization::kEuler : core::Discretization::kExact;
            if (!args->range_coordinates.empty())
              sc.range_coordinates = args->range_coordinates == "range" ? core::RangeCoordinates::kRange
                                                                        : core::RangeCoordinates::kInverseRange;
            std::vector<std::string> inject = sc.inject;  // the scenario's faults, then the command line's
            inject.insert(inject.end(), args->inject.begin(), args->inject.end());
            for (const auto& spec : inject) args->options.faults.push_back(netem::parse_link_fault(spec));
            args->options.measurement_noise = !args->no_noise;
            args->options.estimator = args->delay_aware ? sim::EstimatorKind::kDelayAware : sim::EstimatorKind::kNaive;
            if (auto err = args->options.validate()) throw std::invalid_argument(*err);
            std::filesystem::create_directories(args->out);
            std::cout << "scenario " << sc.name << ": " << sc.follower_count() << " follower(s), " << sc.duration
                      << " s at Tc = " << sc.tc << " s, " << loop::to_string(sc.architecture) << "\n";
            const std::string dir = args->out;
            // states.csv is written by a second thread, each trial while the next one
            // runs, through a queue of a few trials' rows whose vectors go back to the
            // simulator to be filled again: the outputs of a Monte Carlo run cost
            // little more than its loop, and memory does not grow with the trials.
            constexpr std::size_t kQueued = 4;
            sim::StepCsv csv(dir + "/states.csv", sim::StepCsv::Table::kStates);
            sim::StepCsv leader_csv(dir + "/leader.csv", sim::StepCsv::Table::kLeader);
            std::mutex m;
            std::condition_variable changed;
            std::deque<std::vector<sim::StepRow>> done, spare;
            bool finished = false;
            std::exception_ptr write_error;
            std::thread writer([&] {
              try {
                for (;;) {
                  std::unique_lock<std::mutex> lock(m);
                  changed.wait(lock, [&] { return finished || !done.empty(); });
                  if (done.empty()) break;
                  std::vector<sim::StepRow> rows = std::move(done.front());
                  done.pop_front();
                  lock.unlock();
                  csv.append(rows.data(), rows.data() + rows.size());
                  leader_csv.append(rows.data(), rows.data() + rows.size());
                  lock.lock();
                  spare.push_back(std::move(rows));
                  changed.notify_all();
                }
                csv.close();
                leader_csv.close();
              } catch (...) {
                std::lock_guard<std::mutex> lock(m);
                write_error = std::current_exception();
                changed.notify_all();
              }
            });
            const double total_trials = args->options.trials;
            args->options.keep_rows = false;
            args->options.on_trial = [&](int trial, std::vector<sim::StepRow>& rows) {
              {
                std::unique_lock<std::mutex> lock(m);
                changed.wait(lock, [&] { return done.size() < kQueued || write_error; });
                if (write_error) std::rethrow_exception(write_error);  // states.csv failed: no use running on
                done.push_back(std::move(rows));
                rows.clear();
                if (!spare.empty()) {
                  rows = std::move(spare.front());
                  spare.pop_front();
                }
              }
              changed.notify_all();
              if (total_trials >= 50 && (trial + 1) % 50 == 0)
                std::cerr << "  trial " << trial + 1 << " of " << total_trials << " done\n";
            };
            auto no_more_trials = [&] {
              {
                std::lock_guard<std::mutex> lock(m);
                finished = true;
              }
              changed.notify_all();
            };
            sim::SimResult res;
            try {
              res = sim::simulate(sc, args->options);
            } catch (...) {
              no_more_trials();
              writer.join();
              throw;
            }
            no_more_trials();
            sim::print_summary(res.summary);
            std::cout << "writing states.csv (" << res.summary.follower_steps << " rows)..." << std::endl;
            writer.join();
            if (write_error) std::rethrow_exception(write_error);
            nlohmann::json extra = {{"mode", "sim"},
                                    {"architecture", loop::to_string(sc.architecture)},
                                    {"seed", args->options.seed},
                                    {"paper_state_noise", args->options.paper_state_noise},
                                    {"estimator", runtime::estimator_name(args->delay_aware)},
                                    {"inputs", runtime::inputs_name(args->options.applied_inputs)}};
            extra["inject"] = inject;
            extra["links"] = {{"sent", res.links.sent},         {"dropped", res.links.dropped},
                              {"too_old", res.links.too_old},   {"late_fused", res.links.late_fused},
                              {"unpaired", res.links.unpaired}, {"watchdog_stops", res.links.watchdog_stops}};
            extra["robots"] = {{"saturated_steps", res.links.saturated_steps},
                               {"watchdog_stops", res.links.watchdog_stops},
                               {"followers_lost", res.links.lost},
                               {"followers_held", res.links.held}};
            nlohmann::json events = nlohmann::json::array();
            for (const auto& e : res.events) {
              nlohmann::json j = {{"kind", loop::to_string(e.kind)},
                                  {"follower", e.follower},
                                  {"t", e.step * sc.tc},
                                  {"range", e.range},
                                  {"range_sd", e.range_sd}};
              if (e.kind == loop::LoopEvent::Kind::kLost || e.kind == loop::LoopEvent::Kind::kHeld ||
                  e.kind == loop::LoopEvent::Kind::kResumed)
                j["why"] = loop::to_string(e.why);
              if (e.true_range) j["true_range"] = *e.true_range;
              events.push_back(j);
            }
            extra["events_trial1"] = events;
            extra["leader"] = {{"cross_track_rms_m", res.leader.cross_track_rms},
                               {"path_length_ratio", res.leader.path_length_ratio}};
            extra["active_sensing"] = {
                {"policy", sc.active_sensing.policy == loop::ActiveSensingConfig::Policy::kWeave ? "weave"
                           : sc.active_sensing.enabled()                                         ? "receding_horizon"
                                                                                                 : "off"},
                {"on_fraction", res.leader.active_sensing_on}};
            sim::write_summary_json(dir + "/summary.json", res.summary, sc.name, sc.tc, extra.dump());
            std::cout << "robots: " << res.links.saturated_steps << " steps on a saturated command, "
                      << res.links.watchdog_stops << " watchdog stops, followers lost " << res.links.lost << " times"
                      << (sc.architecture == loop::Architecture::kDecentralized
                              ? ", held by their hosts " + std::to_string(res.links.held) + " times"
                              : std::string())
                      << "\n";
            if (!inject.empty())
              std::cout << "links: " << res.links.sent << " samples sent, " << res.links.dropped << " dropped, "
                        << res.links.late_fused << " fused late, " << res.links.too_old
                        << " too old; the robots' watchdogs "
                        << "stopped them " << res.links.watchdog_stops << " times\n";
            std::cout << "wrote " << dir << "/states.csv, leader.csv, summary.json\n";
            return 0;
          }};
}

}  // namespace formation::cli
