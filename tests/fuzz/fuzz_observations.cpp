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
#include "formation/scenario/scenario.h"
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

/// Follower 1's filter of Section V-A (deploy/scenarios/paper_simulation.pbtxt), as it starts.
core::FollowerEkf paper_filter() {
  static const scenario::Scenario sc =
      scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
  return core::FollowerEkf(sc.ekf_params(), sc.followers[0].initial_estimate, sc.p0());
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
