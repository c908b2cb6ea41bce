#pragma once
// The channels a run is shown on, in Foxglove's protocol (formation_view) and
// in an MCAP file (formation export --mcap): the same topics and schemas, so a
// layout made on a live run opens a past one. Each record entry's sample goes
// on one channel; /tf carries each pose as a frame too, /scene the view's 3D
// picture (scene.h).

#include <cstdint>
#include <optional>
#include <vector>

#include "record.pb.h"

namespace google::protobuf {
class Descriptor;
class Message;
}  // namespace google::protobuf

namespace formation::view {

enum ChannelId : std::uint32_t {
  kSceneChannel = 1,
  kTfChannel,
  kPoseChannel,
  kEstimateChannel,
  kCommandChannel,
  kObservationsChannel,
  kHealthChannel,
  kLeaderInputChannel,
  kChannelEnd
};

struct ChannelSpec {
  ChannelId id;
  const char* topic;                           ///< e.g. /formation/pose
  const google::protobuf::Descriptor* schema;  ///< its messages' type
};

/// Every channel, in id order.
const std::vector<ChannelSpec>& channel_specs();

/// A record entry's sample: its kind as record info and the CSV export name
/// it (pose, observations, command, leader_input, estimate, setpoint, health),
/// the message and its stamp. The one walk over RecordEntry's samples.
struct EntrySample {
  const char* kind;
  const google::protobuf::Message* sample;
  const proto::Stamp* stamp;
};

/// The sample of an entry, or nullopt for one with none (header, counts, end). Points into entry.
std::optional<EntrySample> entry_sample(const proto::RecordEntry& entry);

/// A record entry's sample, with its stamp and the channel it goes on.
struct ChannelSample {
  ChannelId channel;  ///< kPoseChannel ... kLeaderInputChannel
  const google::protobuf::Message* sample;
  const proto::Stamp* stamp;
};

/// The sample of an entry, or nullopt for an entry that is no shown sample
/// (header, counts, setpoint, end). Points into entry.
std::optional<ChannelSample> channel_sample(const proto::RecordEntry& entry);

}  // namespace formation::view
