#pragma once
// One mapping between a DDS sample (formation::msg, idl/formation.idl) and its
// run-record message (formation::proto, idl/proto/record.proto), both ways.
// Every field the record keeps is copied; the Stamp's run id is not recorded
// (the record's header has it) and is given back by the from_record functions.

#include <cstdint>
#include <string>

#include "formation.h"
#include "record.pb.h"

namespace formation::record {

namespace pb = ::formation::proto;

void to_record(const msg::RobotPose& m, pb::PoseRec* r);
void to_record(const msg::Observations& m, pb::ObservationsRec* r);
void to_record(const msg::VelocityCommand& m, pb::CommandRec* r);
void to_record(const msg::LeaderInput& m, pb::LeaderInputRec* r);
void to_record(const msg::FollowerEstimate& m, pb::EstimateRec* r);
void to_record(const msg::FormationSetpoint& m, pb::SetpointRec* r);
/// topic: the health topic it came on (formation/health/<process>).
void to_record(const msg::Health& m, const std::string& topic, pb::HealthRec* r);

/// The DDS sample a record message was made from, its Stamp carrying `run`.
/// An observation list longer than the IDL's bound (512) is cut to it.
msg::RobotPose from_record(const pb::PoseRec& r, std::uint32_t run);
msg::Observations from_record(const pb::ObservationsRec& r, std::uint32_t run);
msg::VelocityCommand from_record(const pb::CommandRec& r, std::uint32_t run);
msg::LeaderInput from_record(const pb::LeaderInputRec& r, std::uint32_t run);
msg::FollowerEstimate from_record(const pb::EstimateRec& r, std::uint32_t run);
msg::FormationSetpoint from_record(const pb::SetpointRec& r, std::uint32_t run);
msg::Health from_record(const pb::HealthRec& r, std::uint32_t run);

}  // namespace formation::record
