// A run's verdict (services/formation/record_analysis.h): each reason's kind,
// and which kinds say only that the machine did not keep the run's deadlines.
#include <gtest/gtest.h>

#include "record_analysis.h"

namespace formation::cli {
namespace {

constexpr std::size_t kSteps = 1000;

proto::HealthRec health(std::uint64_t published, std::uint64_t rejected, std::uint64_t missed) {
  proto::HealthRec h;
  h.set_published(published);
  h.set_rejected(rejected);
  h.set_missed_deadlines(missed);
  return h;
}

/// One follower; every process kept its deadlines.
RecordAnalysis on_time() {
  RecordAnalysis r;
  r.health["estimator"] = health(kSteps, 0, 0);
  r.health["vision0"] = health(kSteps, 0, 0);
  r.health["vision1"] = health(kSteps, 0, 0);
  r.health["executor0"] = health(kSteps, 0, 0);
  r.health["executor1"] = health(kSteps, 0, 0);
  r.estimates = kSteps;
  return r;
}

Verdict judge(const RecordAnalysis& r, bool complete = true, bool faults = false) {
  VerdictFacts f;
  f.faults_injected = faults;
  f.steps = kSteps;
  f.followers = 1;
  f.lockstep = true;
  f.record_complete = complete;
  f.record = &r;
  return judge_run(f);
}

TEST(Verdict, ARunThatKeptEveryDeadlineIsOkAndNotTimingOnly) {
  const Verdict v = judge(on_time());

  EXPECT_TRUE(v.ok());
  EXPECT_FALSE(v.timing_only());
}

TEST(Verdict, DeadlinesMissedAloneAreTimingOnlyEachByItsKind) {
  RecordAnalysis r = on_time();
  r.health["estimator"] = health(kSteps, 0, 50);
  r.health["vision1"] = health(900, 0, 0);
  r.health["executor1"] = health(kSteps, 0, 40);
  r.unmeasured = 30;

  const Verdict v = judge(r);

  ASSERT_EQ(v.reasons.size(), 4u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kCyclesMissed);
  EXPECT_EQ(v.reasons[1].kind, ReasonKind::kFramesMissed);
  EXPECT_EQ(v.reasons[2].kind, ReasonKind::kCommandsLate);
  EXPECT_EQ(v.reasons[3].kind, ReasonKind::kFramesUnfused);
  EXPECT_TRUE(v.timing_only());
}

TEST(Verdict, DeadlinesMissedWhereFaultsWereInjectedAreNotTiming) {
  RecordAnalysis r = on_time();
  r.unmeasured = 300;  // a link dropping frames, as much as a late camera

  const Verdict v = judge(r, true, true);

  ASSERT_EQ(v.reasons.size(), 1u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kFramesUnfused);
  EXPECT_FALSE(v.reasons[0].timing);
  EXPECT_FALSE(v.timing_only());
}

TEST(Verdict, ACommandRefusedIsNotTimingEvenBesideLateOnes) {
  RecordAnalysis r = on_time();
  r.health["executor1"] = health(kSteps, 1, 40);

  const Verdict v = judge(r);

  ASSERT_EQ(v.reasons.size(), 1u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kCommandsRefused);
  EXPECT_STREQ(to_string(v.reasons[0].kind), "commands_refused");
  EXPECT_FALSE(v.timing_only());
}

TEST(Verdict, ALossyRecordBesideMissedDeadlinesIsNotTimingOnly) {
  RecordAnalysis r = on_time();
  r.health["estimator"] = health(kSteps, 0, 50);

  const Verdict v = judge(r, false);

  ASSERT_EQ(v.reasons.size(), 2u);
  EXPECT_EQ(v.reasons[1].kind, ReasonKind::kRecordLossy);
  EXPECT_FALSE(v.timing_only());
}

TEST(Verdict, ForeignSamplesAndSecurityEventsAreTheirOwnKinds) {
  RecordAnalysis r = on_time();
  r.health["vision1"].set_foreign(3);
  r.health["executor0"].set_security_events(2);

  const Verdict v = judge(r);

  ASSERT_EQ(v.reasons.size(), 2u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kForeign);
  EXPECT_EQ(v.reasons[1].kind, ReasonKind::kSecurity);
  EXPECT_EQ(v.texts()[1], "2 security events (see the processes' logs)");
}

TEST(Verdict, DatagramsTheGuardRefusedAreHostileTrafficNotTiming) {
  RecordAnalysis r = on_time();
  r.health["vision1"].set_wire_refused(30);
  r.health["estimator"].set_wire_refused(70);

  const Verdict v = judge(r);

  ASSERT_EQ(v.reasons.size(), 1u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kHostileTraffic);
  EXPECT_FALSE(v.timing_only());
  EXPECT_NE(v.texts()[0].find("100 malformed or spoofed RTPS datagrams"), std::string::npos);
  EXPECT_NE(v.texts()[0].find("most at estimator: 70"), std::string::npos);
}

TEST(Verdict, ProcessesStoppedInTheirTeardownAreNamedAndNotTiming) {
  VerdictFacts f;
  const RecordAnalysis r = on_time();
  f.steps = kSteps;
  f.followers = 1;
  f.lockstep = true;
  f.record = &r;
  f.stopped_in_teardown = {"vision2", "recorder"};

  const Verdict v = judge_run(f);

  ASSERT_EQ(v.reasons.size(), 1u);
  EXPECT_EQ(v.reasons[0].kind, ReasonKind::kStuckInTeardown);
  EXPECT_FALSE(v.timing_only());
  EXPECT_NE(v.texts()[0].find("vision2, recorder did not end"), std::string::npos) << v.texts()[0];
}

TEST(Verdict, OnlyTheFourDeadlineKindsAreDeadlines) {
  const ReasonKind all[] = {ReasonKind::kCyclesMissed,    ReasonKind::kFramesMissed,  ReasonKind::kCommandsLate,
                            ReasonKind::kCommandsRefused, ReasonKind::kFramesUnfused, ReasonKind::kRecordLossy,
                            ReasonKind::kNegativeHop,     ReasonKind::kForeign,       ReasonKind::kSecurity,
                            ReasonKind::kForgedExtras,    ReasonKind::kForgedHealth,  ReasonKind::kInterrupted,
                            ReasonKind::kHostileTraffic,  ReasonKind::kStuckInTeardown};
  int timing = 0;
  for (const ReasonKind k : all) {
    timing += is_deadline(k);
    EXPECT_STRNE(to_string(k), "unknown");
  }

  EXPECT_EQ(timing, 4);
}

}  // namespace
}  // namespace formation::cli
