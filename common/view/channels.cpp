#include "formation/view/channels.h"

#include <cstring>

#include "foxglove/FrameTransforms.pb.h"
#include "foxglove/SceneUpdate.pb.h"

namespace formation::view {

namespace pb = ::formation::proto;

const std::vector<ChannelSpec>& channel_specs() {
  static const std::vector<ChannelSpec> specs = {
      {kSceneChannel, "/scene", ::foxglove::SceneUpdate::descriptor()},
      {kTfChannel, "/tf", ::foxglove::FrameTransforms::descriptor()},
      {kPoseChannel, "/formation/pose", pb::PoseRec::descriptor()},
      {kEstimateChannel, "/formation/estimate", pb::EstimateRec::descriptor()},
      {kCommandChannel, "/formation/command", pb::CommandRec::descriptor()},
      {kObservationsChannel, "/formation/observations", pb::ObservationsRec::descriptor()},
      {kHealthChannel, "/formation/health", pb::HealthRec::descriptor()},
      {kLeaderInputChannel, "/formation/leader_input", pb::LeaderInputRec::descriptor()}};
  return specs;
}

std::optional<EntrySample> entry_sample(const pb::RecordEntry& e) {
  switch (e.kind_case()) {
    case pb::RecordEntry::kPose:
      return EntrySample{"pose", &e.pose(), &e.pose().stamp()};
    case pb::RecordEntry::kObservations:
      return EntrySample{"observations", &e.observations(), &e.observations().stamp()};
    case pb::RecordEntry::kCommand:
      return EntrySample{"command", &e.command(), &e.command().stamp()};
    case pb::RecordEntry::kLeaderInput:
      return EntrySample{"leader_input", &e.leader_input(), &e.leader_input().stamp()};
    case pb::RecordEntry::kEstimate:
      return EntrySample{"estimate", &e.estimate(), &e.estimate().stamp()};
    case pb::RecordEntry::kSetpoint:
      return EntrySample{"setpoint", &e.setpoint(), &e.setpoint().stamp()};
    case pb::RecordEntry::kHealth:
      return EntrySample{"health", &e.health(), &e.health().stamp()};
    default:
      return std::nullopt;
  }
}

std::optional<ChannelSample> channel_sample(const pb::RecordEntry& e) {
  const auto s = entry_sample(e);
  if (!s) return std::nullopt;
  // Each kind's channel is the one named /formation/<kind> (setpoints have none).
  for (const ChannelSpec& c : channel_specs())
    if (std::strncmp(c.topic, "/formation/", 11) == 0 && std::strcmp(c.topic + 11, s->kind) == 0)
      return ChannelSample{c.id, s->sample, s->stamp};
  return std::nullopt;
}

}  // namespace formation::view
