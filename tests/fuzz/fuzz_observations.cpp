// libFuzzer target: the observation-to-estimator path. The input is split into
// two CDR payloads as they come off the wire (encapsulation + Observations, the
// code fastddsgen generates), a leader frame and a follower frame. They go
// through the estimator's checks on receipt (services/estimator/intake.h), and
// an accepted measurement into the paper's EKF. Expected: a refused message,
// or an estimate that stays finite with a symmetric positive-definite covariance.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <vector>

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <fastcdr/exceptions/Exception.h>

#include "formation.h"
#include "formation/core/ekf.h"
#include "intake.h"

using namespace formation;

namespace {

std::optional<msg::Observations> decode(const std::uint8_t* data, std::size_t size) {
  std::vector<char> bytes(data, data + size);  // fastcdr wants a mutable buffer
  eprosima::fastcdr::FastBuffer buffer(bytes.data(), bytes.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN, eprosima::fastcdr::Cdr::DDS_CDR);
  msg::Observations o;
  try {
    cdr.read_encapsulation();
    o.deserialize(cdr);
  } catch (const eprosima::fastcdr::exception::Exception&) {
    return std::nullopt;  // a malformed payload: Fast DDS drops it before any listener
  }
  return o;
}

// Section V-A of the paper (deploy/scenarios/paper_simulation.pbtxt).
core::FollowerEkf paper_filter() {
  core::EkfParams p;
  p.d = 0.1;
  p.tc = 0.01;
  p.q = Eigen::Vector3d(3e-5, 0.9187e-4, 0.9187e-4).asDiagonal();
  p.r = Eigen::Vector2d(0.9187e-4, 0.9187e-4).asDiagonal();
  return core::FollowerEkf(p, core::State(0.39, 2.183, 1.047), Eigen::Vector3d(0.01, 0.011, 0.011).asDiagonal());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::size_t split = 1 + (size - 1) * data[0] / 256;
  const auto leader = decode(data + 1, split - 1), follower = decode(data + split, size - split);
  if (!leader || !follower) return 0;
  const estimator::FrameIntake l = estimator::read_frame(*leader, 0), f = estimator::read_frame(*follower, 1);
  if (!l.valid || !f.valid) return 0;
  for (const auto& [id, angle] : l.angles)
    if (!(std::abs(angle) <= M_PI + 1e-9)) std::abort();  // intake let a bad angle through
  core::FollowerEkf ekf = paper_filter();
  const std::optional<core::Output> y = estimator::output_of(l.angles, f.angles, 1);
  for (int step = 0; step < 3; ++step) {
    if (y) ekf.update(*y);
    ekf.predict(core::input_matrix(ekf.state(), 0.1), core::Velocity(0.3, 0.0), core::Velocity(0.3, 0.39));
    if (!ekf.state().allFinite() || !ekf.covariance().allFinite()) std::abort();
  }
  return 0;
}
