// Writes seed inputs for the fuzz targets (tests/fuzz/run_fuzzers.sh):
//   DIR/observations/*: a leader frame and a follower frame of the paper
//     scenario, as CDR payloads, in fuzz_observations' input layout;
//   DIR/detector/*: rendered frames of the paper scenario's leader camera, in
//     fuzz_detector's layout (4 bytes of size, then the BGR pixels);
//   DIR/rtps_guard/*: RTPS datagrams (DATA, HEARTBEAT, GAP, ACKNACK; one spoofed GAP).
// Usage: make_seeds DIR
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <vector>

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>

#include "formation.h"
#include "formation/core/model.h"
#include "formation/rtps/message.h"
#include "formation/scenario/scenario.h"
#include "formation/vision/scene.h"
#include "formation/vision/synthetic_camera.h"

using namespace formation;

namespace {

std::vector<char> encode(const msg::Observations& o) {
  std::vector<char> bytes(64 * 1024);
  eprosima::fastcdr::FastBuffer buffer(bytes.data(), bytes.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN, eprosima::fastcdr::Cdr::DDS_CDR);
  cdr.serialize_encapsulation();
  o.serialize(cdr);
  bytes.resize(cdr.getSerializedDataLength());
  return bytes;
}

void add(msg::Observations& o, std::uint32_t target, double angle) {
  msg::ViewAngle a;
  a.target(target);
  a.angle(angle);
  a.area(40.0);
  a.confidence(1.0);
  a.seen(true);
  o.angles().push_back(a);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds DIR\n";
    return 2;
  }
  const std::string dir = argv[1];
  std::filesystem::create_directories(dir + "/observations");
  std::filesystem::create_directories(dir + "/detector");
  const scenario::Scenario sc =
      scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
  std::vector<core::Pose> poses{sc.leader_initial_pose};
  for (std::size_t i = 0; i < sc.follower_count(); ++i) poses.push_back(sc.follower_initial_pose(i));

  for (int seed = 0; seed < 4; ++seed) {
    msg::Observations leader, follower;
    leader.robot(0);
    follower.robot(1);
    follower.header().source(1);
    leader.capture_time(0.01 * seed);
    follower.capture_time(0.01 * seed);
    for (std::size_t j = 1; j < poses.size(); ++j) {
      add(leader, core::body_id(static_cast<int>(j)), core::view_angle(poses[0], {poses[j].x, poses[j].y}));
      add(leader, core::marker_id(static_cast<int>(j)),
          core::view_angle(poses[0], core::marker_position(poses[j], sc.d)));
    }
    add(follower, core::body_id(0), core::view_angle(poses[1], {poses[0].x, poses[0].y}));
    if (seed % 2) follower.angles().back().seen(false);
    const std::vector<char> l = encode(leader), f = encode(follower);
    // fuzz_observations splits at 1 + (size - 1) * byte0 / 256: choose byte0 for the leader's length.
    const std::size_t size = 1 + l.size() + f.size();
    const int byte0 = static_cast<int>((l.size() * 256 + size - 2) / (size - 1));
    std::ofstream out(dir + "/observations/seed" + std::to_string(seed), std::ios::binary);
    out.put(static_cast<char>(byte0));
    out.write(l.data(), static_cast<std::streamsize>(l.size()));
    out.write(f.data(), static_cast<std::streamsize>(f.size()));
  }

  vision::SyntheticCamera camera(vision::SyntheticCameraConfig::from(sc.vision.leader_camera), 1);
  cv::Mat frame;
  for (int seed = 0; seed < 2; ++seed) {
    poses[0].theta += 0.5 * seed;
    camera.render(poses[0], vision::robot_objects(poses, 0, sc.d, sc.vision), frame);
    std::ofstream out(dir + "/detector/seed" + std::to_string(seed), std::ios::binary);
    const int w = frame.cols - 1, h = frame.rows - 1;  // fuzz_detector adds 1
    const char size[4] = {static_cast<char>(w >> 8), static_cast<char>(w & 255), static_cast<char>(h >> 8),
                          static_cast<char>(h & 255)};
    out.write(size, 4);
    out.write(reinterpret_cast<const char*>(frame.data), static_cast<std::streamsize>(frame.total() * 3));
  }
  std::filesystem::create_directories(dir + "/rtps_guard");
  {
    const rtps::GuidPrefix a{1, 15, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10}, b{1, 15, 9, 9, 9, 9, 5, 6, 7, 8, 9, 11};
    rtps::MessageBuilder honest(a), spoofed(a);
    honest.info_dst(b).info_ts(5, 0).data(0, 0x00000103, 7, {0, 1, 0, 0, 1, 2, 3, 4});
    honest.heartbeat(0, 0x00000103, 1, 7, 3).gap(0x00000104, 0x00000103, 2, 4, 2).acknack(0x00000104, 0x00000103, 8, 32, 4);
    spoofed.info_dst(b).gap(rtps::entity::kSedpPublicationsReader, rtps::entity::kSedpPublicationsWriter, 1,
                            0x7FFFFFFF00000000);
    for (const auto& [name, m] : {std::pair{"honest", &honest}, std::pair{"spoofed", &spoofed}}) {
      std::ofstream out(dir + "/rtps_guard/" + name, std::ios::binary);
      out.write(reinterpret_cast<const char*>(m->bytes().data()), static_cast<std::streamsize>(m->bytes().size()));
    }
  }
  std::cout << "seeds in " << dir << "\n";
  return 0;
}
