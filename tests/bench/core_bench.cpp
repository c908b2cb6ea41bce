// Google Benchmark for the core: EKF step, controller, monitor, one simulator
// follower-step. Figures, not pass/fail (label: bench).
#include <benchmark/benchmark.h>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/observability.h"
#include "formation/loop/leader_loop.h"
#include "formation/sim/simulator.h"

#include <vector>

namespace {

using namespace formation;

core::EkfParams params() {
  core::EkfParams p;
  p.q = Eigen::Vector3d(3e-5, 9e-5, 9e-5).asDiagonal();
  p.r = Eigen::Vector2d(9e-5, 9e-5).asDiagonal();
  return p;
}

void BM_EkfPredictUpdate(benchmark::State& st) {
  core::FollowerEkf f(params(), core::State(0.3, 2.3, 0.1), Eigen::Matrix3d::Identity() * 1e-2);
  const core::Velocity uf(0.3, 0.4), ul(0.3, 0.39);
  double y = 2.3;
  for (auto _ : st) {
    f.update(core::Output(y, 0.1));
    benchmark::DoNotOptimize(f.predict(uf, ul));
    y += 1e-9;
  }
}
BENCHMARK(BM_EkfPredictUpdate);

void BM_Controller(benchmark::State& st) {
  const core::FormationController c({0.1, 6.0, 6.0});
  core::State s(0.3, 2.3, 0.1);
  for (auto _ : st) {
    benchmark::DoNotOptimize(c.command(s, {0.3, 2.356}, core::Setpoint::Zero(), {0.3, 0.39}));
    s(0) += 1e-12;
  }
}
BENCHMARK(BM_Controller);

void BM_ObservabilityMonitor(benchmark::State& st) {
  core::State s(0.3, 2.3, 0.1);
  for (auto _ : st) {
    benchmark::DoNotOptimize(core::observability(s, {0.3, 0.4}, {0.3, 0.39}, 0.1));
    s(0) += 1e-12;
  }
}
BENCHMARK(BM_ObservabilityMonitor);

// The leader's loop (loop::LeaderLoop, the estimator service's and formation
// sim's) over one control cycle for q followers, each with a fresh measurement:
// revision, standing, update, control law, sigma_min, predict, det J. The
// complexity fit gives the cost per follower.
void BM_EstimatorCycle(benchmark::State& st) {
  const auto q = static_cast<std::size_t>(st.range(0));
  loop::LoopConfig cfg;
  cfg.ekf = params();
  cfg.controller = {0.1, 6.0, 6.0};
  cfg.history = 22;  // the paper estimator's: 2 lost_timeout + 2
  std::vector<core::State> initial;
  for (std::size_t i = 0; i < q; ++i) initial.emplace_back(0.3 + 0.001 * i, 2.3, 0.1);
  loop::LeaderLoop bank(cfg, initial, std::vector<std::size_t>(q + 1, 0));
  std::vector<loop::FollowerInputs> in(q);
  for (auto& f : in) f.desired = core::Setpoint(0.3, 2.356);
  std::vector<loop::FollowerStep> out;
  std::vector<loop::LoopEvent> events;
  const core::Velocity ul(0.3, 0.39);
  double y = 2.3;
  std::size_t k = 0;
  for (auto _ : st) {
    for (auto& f : in) f.measured.newest = core::Output(y, 0.1);
    const core::Velocity u = bank.leader_command(k, ul, events);
    bank.step(k++, u, {}, in, out, events);
    events.clear();
    benchmark::DoNotOptimize(out.data());
    y += 1e-9;
  }
  st.SetComplexityN(static_cast<benchmark::IterationCount>(q));
  st.counters["seconds_per_follower"] =
      benchmark::Counter(static_cast<double>(q), benchmark::Counter::kIsIterationInvariantRate |
                                                     benchmark::Counter::kInvert);
}
BENCHMARK(BM_EstimatorCycle)->RangeMultiplier(4)->Range(1, 256)->Complexity(benchmark::oN);

void BM_SimulatorPaperScenario(benchmark::State& st) {
  const auto sc = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
  std::size_t steps = 0;
  for (auto _ : st) {
    sim::SimOptions opt;
    opt.trials = 15;
    const auto r = sim::simulate(sc, opt);
    steps += r.summary.follower_steps;
    st.SetIterationTime(r.summary.wall_seconds);  // the loop alone, as formation sim reports
  }
  st.counters["follower_steps_per_s"] = benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SimulatorPaperScenario)->UseManualTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
