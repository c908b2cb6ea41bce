// Scenario loading: the shipped files parse, and errors name the field.
#include "formation/scenario/scenario.h"

#include <gtest/gtest.h>

#include <cmath>

namespace formation {
namespace {

using scenario::ScenarioError;

const char* kMinimal = R"(
tc: 0.01 d: 0.1 duration: 2
leader { segment { duration: 2 v: 0.3 omega: 0 } }
follower { initial { rho: 0.3 psi: 2 beta: 0 } desired { rho: 0.3 psi: 2 } }
controller { k1: 1 k2: 1 }
)";

std::string error_of(const std::string& text) {
  try {
    scenario::parse_scenario(text, "t.pbtxt");
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

TEST(Scenario, ShippedPaperSimulationMatchesSectionVA) {
  const auto s = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
  ASSERT_EQ(s.follower_count(), 2u);
  EXPECT_EQ(s.steps(), 4000u);
  EXPECT_NEAR(s.followers[0].initial_estimate(0), 1.5 * 0.261, 1e-12);
  EXPECT_DOUBLE_EQ(s.leader_input_at(5.99)(1), 0.0);
  EXPECT_NEAR(s.leader_input_at(6.01)(1), 3.14159265358979 / 8, 1e-12);
  EXPECT_DOUBLE_EQ(s.leader_input_at(17)(1), 0.0);
  EXPECT_NEAR(s.leader_input_at(39.99)(1), 3.14159265358979 / 8, 1e-12);
}

TEST(Scenario, ALoopingLeaderRepeatsItsTracts) {
  const auto s = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/soak_q4.pbtxt");
  ASSERT_TRUE(s.loop);
  EXPECT_EQ(s.follower_count(), 4u);
  for (double t : {3.0, 10.0, 17.0, 39.99})
    EXPECT_DOUBLE_EQ(s.leader_input_at(t + 40.0 * 7)(1), s.leader_input_at(t)(1)) << "t = " << t;
}

TEST(Scenario, ShippedPaperExperimentLoads) {
  const auto s = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_experiment.pbtxt");
  EXPECT_EQ(s.follower_count(), 1u);
  EXPECT_DOUBLE_EQ(s.d, 0.2);
  EXPECT_DOUBLE_EQ(s.vision.leader_camera.u0, 159.48);
}

TEST(Scenario, TheFiltersPredictExactlyUnlessTheScenarioSaysEuler) {
  EXPECT_EQ(scenario::parse_scenario(kMinimal).ekf_params().discretization, core::Discretization::kExact);
  const auto euler = scenario::parse_scenario(std::string(kMinimal) + "estimator { discretization: EULER }");
  EXPECT_EQ(euler.ekf_params().discretization, core::Discretization::kEuler);
}

TEST(Scenario, ThePaperScenariosPredictWithThePapersEulerStep) {
  for (const char* f : {"paper_simulation", "paper_experiment"})
    EXPECT_EQ(
        scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/" + std::string(f) + ".pbtxt").discretization,
        core::Discretization::kEuler)
        << f;
}

TEST(Scenario, TheFiltersCorrectTheInverseRangeUnlessTheScenarioSaysRange) {
  EXPECT_EQ(scenario::parse_scenario(kMinimal).ekf_params().range_coordinates, core::RangeCoordinates::kInverseRange);
  const auto range = scenario::parse_scenario(std::string(kMinimal) + "estimator { range_coordinates: RANGE }");
  EXPECT_EQ(range.ekf_params().range_coordinates, core::RangeCoordinates::kRange);
}

TEST(Scenario, ThePaperScenariosCorrectTheRangeItself) {
  for (const char* f : {"paper_simulation", "paper_experiment"})
    EXPECT_EQ(scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/" + std::string(f) + ".pbtxt")
                  .range_coordinates,
              core::RangeCoordinates::kRange)
        << f;
}

TEST(Scenario, AnUnknownRangeCoordinateNamesTheField) {
  EXPECT_NE(error_of(std::string(kMinimal) + "estimator { range_coordinates: LOG_RANGE }").find("range_coordinates"),
            std::string::npos);
}

TEST(Scenario, AnUnknownDiscretizationNamesTheField) {
  EXPECT_NE(error_of(std::string(kMinimal) + "estimator { discretization: RK4 }").find("discretization"),
            std::string::npos);
}

TEST(Scenario, MinimalScenarioGetsDefaults) {
  const auto s = scenario::parse_scenario(kMinimal);
  EXPECT_EQ(s.vision.leader_camera.width, 320);
  EXPECT_DOUBLE_EQ(s.psi_noise_var, s.r_diag(0));
}

TEST(Scenario, NegativeDesiredRangeNamesTheField) {
  std::string t = kMinimal;
  t += "follower { initial { rho: 0.3 psi: 2 beta: 0 } desired { rho: -0.3 psi: 2 } }";
  EXPECT_EQ(error_of(t), "t.pbtxt: follower 2: desired.rho must be > 0 (got -0.3)");
}

TEST(Scenario, ShippedActiveSensingScenarioTurnsItOn) {
  const auto s = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_active_sensing.pbtxt");

  EXPECT_EQ(s.active_sensing.policy, loop::ActiveSensingConfig::Policy::kRecedingHorizon);
  EXPECT_DOUBLE_EQ(s.active_sensing.max_excitation, 1.2);
  EXPECT_EQ(s.discretization, core::Discretization::kExact);
  EXPECT_EQ(s.range_coordinates, core::RangeCoordinates::kInverseRange);
  EXPECT_TRUE(s.loop_config(false, 100).active_sensing.enabled());
  // The followers' limits are the scenario's, for the policy's prediction.
  EXPECT_DOUBLE_EQ(s.active_sensing.follower_limits(1), s.omega_max);
}

TEST(Scenario, TheShippedActiveSensingPriorCoversItsInitialGuess) {
  const auto s = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_active_sensing.pbtxt");

  // Within 1 sd of P0's range variance: the paper's 0.01 m^2 puts the 1.5x
  // guesses 1.3 and 1.8 sd off and the first steps' NEES above its band.
  for (const auto& f : s.followers) {
    EXPECT_LE(std::abs(f.initial_estimate(0) - f.initial(0)), std::sqrt(s.p0_diag(0))) << f.name;
  }
}

TEST(Scenario, ActiveSensingOffByDefault) {
  const auto s = scenario::parse_scenario(kMinimal);

  EXPECT_FALSE(s.active_sensing.enabled());
}

TEST(Scenario, ActiveSensingCorridorNamesTheField) {
  std::string t = kMinimal;
  t.replace(t.find("omega: 0 } }"), 12, "omega: 0 } active_sensing { policy: WEAVE corridor: 0 } }");

  EXPECT_EQ(error_of(t), "t.pbtxt: leader.active_sensing.corridor must be > 0 [m]");
}

TEST(Scenario, ActiveSensingBeyondTheTurnLimitIsRefused) {
  std::string t = kMinimal;
  t.replace(t.find("omega: 0 } }"), 12, "omega: 0.2 } active_sensing { policy: WEAVE max_excitation: 0.5 } }");
  t += "limits { omega_max: 0.6 }";

  EXPECT_NE(error_of(t).find("leader.active_sensing.max_excitation on top of the fastest planned turn"),
            std::string::npos);
}

TEST(Scenario, CentralizedByDefault) {
  EXPECT_EQ(scenario::parse_scenario(kMinimal).architecture, loop::Architecture::kCentralized);
}

TEST(Scenario, DecentralizedIsRead) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) + "architecture: DECENTRALIZED");

  EXPECT_EQ(s.architecture, loop::Architecture::kDecentralized);
}

TEST(Scenario, DecentralizedActiveSensingIsTheLeadersHostsNotTheFollowersLoops) {
  std::string t = kMinimal;
  t.replace(t.find("omega: 0 } }"), 12, "omega: 0 } active_sensing { policy: WEAVE } }");
  t += "architecture: DECENTRALIZED";

  const auto s = scenario::parse_scenario(t);

  EXPECT_TRUE(s.active_sensing.enabled());
  EXPECT_FALSE(s.loop_config(false, 0).active_sensing.enabled());
}

TEST(Scenario, DecentralizedWithACommandLinkFaultIsRefused) {
  const std::string e = error_of(std::string(kMinimal) + "architecture: DECENTRALIZED inject: \"cmd:delay=20ms\"");

  EXPECT_NE(e.find("architecture DECENTRALIZED has no cmd link to fault"), std::string::npos) << e;
}

TEST(Scenario, AnArchitectureGivenToAProcessOverridesTheFiles) {
  const auto s =
      scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt", "decentralized");

  EXPECT_EQ(s.architecture, loop::Architecture::kDecentralized);
}

TEST(Scenario, AnActiveSensingScenarioRunsDecentralizedGivenTheOption) {
  const auto s =
      scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_active_sensing.pbtxt", "decentralized");

  EXPECT_EQ(s.architecture, loop::Architecture::kDecentralized);
  EXPECT_TRUE(s.active_sensing.enabled());
}

TEST(Scenario, AnUnknownArchitectureIsRefusedNamingTheOption) {
  EXPECT_THROW(scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt", "ring"),
               ScenarioError);
}

TEST(Scenario, ZeroMarkerOffsetIsRejectedForTheController) {
  std::string t = kMinimal;
  t.replace(t.find("d: 0.1"), 6, "d: 0");
  EXPECT_EQ(error_of(t), "t.pbtxt: d must be > 0 (got 0)");
}

TEST(Scenario, MissingRequiredFieldIsNamed) {
  std::string t = kMinimal;
  t.replace(t.find("tc: 0.01"), 8, "");
  EXPECT_EQ(error_of(t), "t.pbtxt: tc is required");
}

TEST(Scenario, WrongDiagonalLengthIsNamed) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "estimator { q_diag: [1, 2] }"),
            "t.pbtxt: estimator.q_diag must have 3 values (got 2)");
}

TEST(Scenario, SyntaxErrorGivesLineAndColumn) {
  const std::string e = error_of("tc: 0.01\nbogus_field: 3\n");
  EXPECT_NE(e.find("t.pbtxt: line 2:"), std::string::npos) << e;
  EXPECT_NE(e.find("bogus_field"), std::string::npos) << e;
}

TEST(Scenario, BetaAtPiViolatesProposition4) {
  std::string t = kMinimal;
  t.replace(t.find("beta: 0"), 7, "beta: 3.141592653589793");
  EXPECT_NE(error_of(t).find("follower 1: initial.beta must satisfy |beta| < pi"), std::string::npos);
}

TEST(Scenario, WedgePatternGeneratesFollowers) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) +
                                          "pattern { kind: WEDGE count: 8 spacing: 0.5 }");
  ASSERT_EQ(s.follower_count(), 9u);
  EXPECT_EQ(s.followers[1].name, "follower2");
  EXPECT_NEAR(s.followers[1].desired(0), std::hypot(0.5, 0.5), 1e-12);
  EXPECT_NEAR(s.followers[1].desired(1), 3 * 3.14159265358979 / 4, 1e-12);
  EXPECT_NEAR(s.followers[2].desired(1), -3 * 3.14159265358979 / 4, 1e-12);
  EXPECT_NEAR(s.followers[8].desired(0), std::hypot(2.0, 2.0), 1e-12);
}

TEST(Scenario, PatternWithoutSpacingIsRejected) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "pattern { kind: LINE count: 2 }"),
            "t.pbtxt: pattern.spacing is required");
}

TEST(Scenario, PatternCountBeyondTheFollowerLimitIsRejectedBeforeGenerating) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "pattern { kind: LINE count: 4000000000 spacing: 1 }"),
            "t.pbtxt: pattern.count makes more than 4096 followers");
}

TEST(Scenario, PatternCountThatFillsTheLimitWithListedFollowersIsAccepted) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) +
                                          "pattern { kind: LINE count: 4095 spacing: 1 }");
  EXPECT_EQ(s.follower_count(), scenario::kMaxFollowers);
}

TEST(Scenario, MoreListedFollowersThanTheLimitAreRejected) {
  std::string t = kMinimal;
  for (std::size_t i = 0; i < scenario::kMaxFollowers; ++i)
    t += "follower { initial { rho: 0.3 psi: 2 beta: 0 } desired { rho: 0.3 psi: 2 } }\n";
  EXPECT_EQ(error_of(t), "t.pbtxt: follower has more than 4096 followers");
}

TEST(Scenario, MissingFileIsReported) {
  EXPECT_THROW(scenario::load_scenario("/nonexistent.pbtxt"), ScenarioError);
}

TEST(Scenario, LinkFaultsAreCheckedAtLoad) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) + "inject: \"eta:delay=80ms\"", "t.pbtxt");
  ASSERT_EQ(s.inject.size(), 1u);
  EXPECT_EQ(s.inject[0], "eta:delay=80ms");
  EXPECT_NE(error_of(std::string(kMinimal) + "inject: \"eta:delay=-1ms\"").find("t.pbtxt: inject 1: is not a link fault"),
            std::string::npos);
}

TEST(Scenario, APlantGivesEveryRobotItsWheelSlipUnlessOneHasItsOwn) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) +
                                          "plant { velocity_noise_sd: [0.003, 0.004] }\n"
                                          "follower { initial { rho: 0.3 psi: 3 beta: 0 } desired { rho: 0.3 psi: 3 } "
                                          "plant { velocity_noise_sd: [0.001, 0] } }");

  EXPECT_DOUBLE_EQ(s.velocity_noise_sd(0)(0), 0.003);  // the leader: the scenario's
  EXPECT_DOUBLE_EQ(s.velocity_noise_sd(1)(1), 0.004);
  EXPECT_DOUBLE_EQ(s.velocity_noise_sd(2)(0), 0.001);  // follower 2: its own
  EXPECT_DOUBLE_EQ(s.velocity_noise_sd(2)(1), 0.0);
}

TEST(Scenario, AWheelSlipNeedsTwoValuesNamingTheField) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "plant { velocity_noise_sd: [0.003] }"),
            "t.pbtxt: plant.velocity_noise_sd needs 2 values, [v m/s, omega rad/s] (got 1)");
}

TEST(Scenario, ANegativeWheelSlipIsRefusedNamingTheRobot) {
  std::string t = kMinimal;
  t.replace(t.find("leader {") + 8, 0, " plant { velocity_noise_sd: [0.003, -1] }");
  EXPECT_EQ(error_of(t), "t.pbtxt: leader.plant.velocity_noise_sd values must be finite and >= 0 (got -1)");
}

TEST(Scenario, TheLeaderHoldsAreOffByDefault) {
  const auto s = scenario::parse_scenario(kMinimal);

  EXPECT_FALSE(s.leader_input_timeout.has_value());
  EXPECT_FALSE(s.leader_camera_timeout.has_value());
}

TEST(Scenario, TheLeaderCameraHoldIsRead) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) + "limits { leader_camera_timeout: 0.05 }");

  EXPECT_EQ(s.holds().leader_camera, std::optional<double>(0.05));
  EXPECT_FALSE(s.holds().leader_input.has_value());
}

TEST(Scenario, ALeaderCameraHoldNotBelowTheLostTimeoutIsRefusedNamingBoth) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "limits { leader_camera_timeout: 0.25 }"),
            "t.pbtxt: limits.leader_camera_timeout must be below limits.lost_timeout (0.25 s: a hold that long is a "
            "loss; got 0.25)");
}

TEST(Scenario, TheLeaderInputHoldIsRead) {
  const auto s = scenario::parse_scenario(std::string(kMinimal) + "limits { leader_input_timeout: 0.03 }");
  ASSERT_TRUE(s.leader_input_timeout.has_value());
  EXPECT_DOUBLE_EQ(*s.leader_input_timeout, 0.03);
}

TEST(Scenario, ALeaderInputHoldNotBelowTheLostTimeoutIsRefusedNamingBoth) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "limits { leader_input_timeout: 0.3 lost_timeout: 0.25 }"),
            "t.pbtxt: limits.leader_input_timeout must be below limits.lost_timeout (0.25 s: a hold that long is a "
            "loss; got 0.3)");
}

TEST(Scenario, TheDescriptionFillsInTheDefaults) {
  const std::string d = scenario::describe(scenario::parse_scenario(kMinimal));

  EXPECT_NE(d.find("architecture: centralized"), std::string::npos) << d;
  EXPECT_NE(d.find("v_max none, omega_max none; executor watchdog 0.03 s; a follower lost after 0.25 s"),
            std::string::npos)
      << d;
  EXPECT_EQ(d.find("holds"), std::string::npos) << d;  // centralized, none given
  EXPECT_NE(d.find("no wheel slip"), std::string::npos) << d;
}

TEST(Scenario, TheDescriptionListsTheFirstFollowersAndCountsTheRest) {
  std::string t = kMinimal;
  for (int i = 0; i < 5; ++i) t += "follower { initial { rho: 0.3 psi: 2 beta: 0 } desired { rho: 0.3 psi: 2 } }\n";

  const std::string d = scenario::describe(scenario::parse_scenario(t), 4);

  EXPECT_NE(d.find("follower 4"), std::string::npos) << d;
  EXPECT_EQ(d.find("follower 5"), std::string::npos) << d;
  EXPECT_NE(d.find("... and 2 more followers"), std::string::npos) << d;
}

TEST(Scenario, TheDescriptionOfADecentralizedScenarioNamesItsHolds) {
  const std::string d = scenario::describe(scenario::parse_scenario(
      std::string(kMinimal) + "architecture: DECENTRALIZED limits { leader_camera_timeout: 0.05 }"));

  EXPECT_NE(d.find("holds leader input off, leader camera after 0.05 s"), std::string::npos) << d;
}

}  // namespace
}  // namespace formation
