#include "formation/view/channels.h"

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

std::optional<ChannelSample> channel_sample(const pb::RecordEntry& e) {
  switch (e.kind_case()) {
    case pb::RecordEntry::kPose:
      return ChannelSample{kPoseChannel, &e.pose(), &e.pose().stamp()};
    case pb::RecordEntry::kEstimate:
      return ChannelSample{kEstimateChannel, &e.estimate(), &e.estimate().stamp()};
    case pb::RecordEntry::kCommand:
      return ChannelSample{kCommandChannel, &e.command(), &e.command().stamp()};
    case pb::RecordEntry::kObservations:
      return ChannelSample{kObservationsChannel, &e.observations(), &e.observations().stamp()};
    case pb::RecordEntry::kHealth:
      return ChannelSample{kHealthChannel, &e.health(), &e.health().stamp()};
    case pb::RecordEntry::kLeaderInput:
      return ChannelSample{kLeaderInputChannel, &e.leader_input(), &e.leader_input().stamp()};
    default:
      return std::nullopt;
  }
}

}  // namespace formation::view
