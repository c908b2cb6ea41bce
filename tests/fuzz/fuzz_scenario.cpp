// libFuzzer target: the scenario parser and validator on arbitrary text.
// Expected: a ScenarioError naming what is wrong, or a scenario whose derived
// quantities are usable (finite inputs, positive period, a constructible
// filter and controller). Anything else (a crash, another exception, a
// sanitizer report, a huge allocation) is a finding.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/scenario/scenario.h"

using namespace formation;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  scenario::Scenario sc;
  try {
    sc = scenario::parse_scenario(text, "<fuzz>");
  } catch (const scenario::ScenarioError&) {
    return 0;  // refused with a named error: the expected outcome for most inputs
  }
  if (!(sc.tc > 0.0) || sc.steps() == 0 || sc.follower_count() == 0) std::abort();
  for (std::size_t k : {std::size_t{0}, sc.steps() / 2, sc.steps() - 1})
    if (!sc.leader_input(k).allFinite()) std::abort();
  core::FollowerEkf ekf(sc.ekf_params(), sc.followers[0].initial_estimate, sc.p0());
  core::FormationController ctrl(sc.controller_config());
  const core::InputMatrix g = core::input_matrix(ekf.state(), sc.d);
  (void)ctrl.command(ekf.state(), g, sc.followers[0].desired, core::Setpoint::Zero(), sc.leader_input(0));
  return 0;
}
