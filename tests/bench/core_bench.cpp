// Google Benchmark for the core: EKF step, controller, monitor, one simulator
// follower-step. Figures, not pass/fail (label: bench).
#include <benchmark/benchmark.h>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/observability.h"
#include "formation/sim/simulator.h"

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
