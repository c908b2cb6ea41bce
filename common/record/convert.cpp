#include "formation/record/convert.h"

#include <algorithm>

namespace formation::record {
namespace {

void copy(const msg::Stamp& s, pb::Stamp* o) {
  o->set_source(s.source());
  o->set_seq(s.seq());
  o->set_stamp_ns(s.stamp_ns());
  o->set_sim_time(s.sim_time());
}

msg::Stamp stamp(const pb::Stamp& s, std::uint32_t run) {
  msg::Stamp o;
  o.source(s.source());
  o.seq(s.seq());
  o.stamp_ns(s.stamp_ns());
  o.sim_time(s.sim_time());
  o.run(run);
  return o;
}

}  // namespace

void to_record(const msg::RobotPose& m, pb::PoseRec* r) {
  r->set_robot(m.robot());
  copy(m.header(), r->mutable_stamp());
  r->set_x(m.x());
  r->set_y(m.y());
  r->set_theta(m.theta());
  r->set_applied_command_ns(m.applied_command_ns());
  r->set_command_arrival_ns(m.command_arrival_ns());
  r->set_applied_valid(m.applied_valid());
  r->set_applied_v(m.applied_v());
  r->set_applied_omega(m.applied_omega());
}

void to_record(const msg::Observations& m, pb::ObservationsRec* r) {
  r->set_robot(m.robot());
  copy(m.header(), r->mutable_stamp());
  r->set_capture_time(m.capture_time());
  for (const auto& a : m.angles()) {
    auto* v = r->add_angles();
    v->set_target(a.target());
    v->set_angle(a.angle());
    v->set_area(a.area());
    v->set_confidence(a.confidence());
    v->set_seen(a.seen());
  }
}

void to_record(const msg::VelocityCommand& m, pb::CommandRec* r) {
  r->set_robot(m.robot());
  copy(m.header(), r->mutable_stamp());
  r->set_v(m.v());
  r->set_omega(m.omega());
}

void to_record(const msg::LeaderInput& m, pb::LeaderInputRec* r) {
  copy(m.header(), r->mutable_stamp());
  r->set_v(m.v());
  r->set_omega(m.omega());
  r->set_active(m.active());
  r->set_excitation_on(m.excitation_on());
  r->set_planned_omega(m.planned_omega());
  r->set_planned_x(m.planned_x());
  r->set_planned_y(m.planned_y());
  r->set_planned_theta(m.planned_theta());
  r->set_cross_track(m.cross_track());
}

void to_record(const msg::FollowerEstimate& m, pb::EstimateRec* r) {
  r->set_follower(m.follower());
  copy(m.header(), r->mutable_stamp());
  r->set_rho(m.rho());
  r->set_psi(m.psi());
  r->set_beta(m.beta());
  for (double c : m.covariance()) r->add_covariance(c);
  r->set_det_j(m.det_j());
  r->set_eoj_sigma_min(m.eoj_sigma_min());
  r->set_nees_valid(m.nees_valid());
  r->set_nees(m.nees());
  r->set_observable(m.observable());
  r->set_measured(m.measured());
  r->set_rho_des(m.rho_des());
  r->set_psi_des(m.psi_des());
  r->set_leader_omega(m.leader_omega());
  r->set_lost(m.lost());
  r->set_driven(m.driven());
  r->set_held(m.held());
  r->set_marker_offset(m.marker_offset());
}

void to_record(const msg::FormationSetpoint& m, pb::SetpointRec* r) {
  r->set_follower(m.follower());
  copy(m.header(), r->mutable_stamp());
  r->set_rho(m.rho());
  r->set_psi(m.psi());
}

void to_record(const msg::Health& m, const std::string& topic, pb::HealthRec* r) {
  r->set_node(m.node());
  copy(m.header(), r->mutable_stamp());
  r->set_role(m.role());
  r->set_published(m.published());
  r->set_received(m.received());
  r->set_rejected(m.rejected());
  r->set_missed_deadlines(m.missed_deadlines());
  r->set_safety_events(m.safety_events());
  r->set_foreign(m.foreign());
  r->set_security_events(m.security_events());
  r->set_wire_refused(m.wire_refused());
  r->set_topic(topic);
}

msg::RobotPose from_record(const pb::PoseRec& r, std::uint32_t run) {
  msg::RobotPose m;
  m.robot(r.robot());
  m.header(stamp(r.stamp(), run));
  m.x(r.x());
  m.y(r.y());
  m.theta(r.theta());
  m.applied_command_ns(r.applied_command_ns());
  m.command_arrival_ns(r.command_arrival_ns());
  m.applied_valid(r.applied_valid());
  m.applied_v(r.applied_v());
  m.applied_omega(r.applied_omega());
  return m;
}

msg::Observations from_record(const pb::ObservationsRec& r, std::uint32_t run) {
  msg::Observations m;
  m.robot(r.robot());
  m.header(stamp(r.stamp(), run));
  m.capture_time(r.capture_time());
  constexpr int kBound = 512;  // sequence<ViewAngle, 512> in the IDL
  const int n = std::min(r.angles_size(), kBound);
  m.angles().reserve(n);
  for (int i = 0; i < n; ++i) {
    const auto& a = r.angles(i);
    msg::ViewAngle v;
    v.target(a.target());
    v.angle(a.angle());
    v.area(a.area());
    v.confidence(a.confidence());
    v.seen(a.seen());
    m.angles().push_back(v);
  }
  return m;
}

msg::VelocityCommand from_record(const pb::CommandRec& r, std::uint32_t run) {
  msg::VelocityCommand m;
  m.robot(r.robot());
  m.header(stamp(r.stamp(), run));
  m.v(r.v());
  m.omega(r.omega());
  return m;
}

msg::LeaderInput from_record(const pb::LeaderInputRec& r, std::uint32_t run) {
  msg::LeaderInput m;
  m.header(stamp(r.stamp(), run));
  m.v(r.v());
  m.omega(r.omega());
  m.active(r.active());
  m.excitation_on(r.excitation_on());
  m.planned_omega(r.planned_omega());
  m.planned_x(r.planned_x());
  m.planned_y(r.planned_y());
  m.planned_theta(r.planned_theta());
  m.cross_track(r.cross_track());
  return m;
}

msg::FollowerEstimate from_record(const pb::EstimateRec& r, std::uint32_t run) {
  msg::FollowerEstimate m;
  m.follower(r.follower());
  m.header(stamp(r.stamp(), run));
  m.rho(r.rho());
  m.psi(r.psi());
  m.beta(r.beta());
  for (int i = 0; i < 9 && i < r.covariance_size(); ++i) m.covariance()[i] = r.covariance(i);
  m.det_j(r.det_j());
  m.eoj_sigma_min(r.eoj_sigma_min());
  m.nees_valid(r.nees_valid());
  m.nees(r.nees());
  m.observable(r.observable());
  m.measured(r.measured());
  m.rho_des(r.rho_des());
  m.psi_des(r.psi_des());
  m.leader_omega(r.leader_omega());
  m.lost(r.lost());
  m.driven(r.driven());
  m.held(r.held());
  m.marker_offset(r.marker_offset());
  return m;
}

msg::FormationSetpoint from_record(const pb::SetpointRec& r, std::uint32_t run) {
  msg::FormationSetpoint m;
  m.follower(r.follower());
  m.header(stamp(r.stamp(), run));
  m.rho(r.rho());
  m.psi(r.psi());
  return m;
}

msg::Health from_record(const pb::HealthRec& r, std::uint32_t run) {
  msg::Health m;
  m.node(r.node());
  m.header(stamp(r.stamp(), run));
  m.role(r.role());
  m.published(r.published());
  m.received(r.received());
  m.rejected(r.rejected());
  m.missed_deadlines(r.missed_deadlines());
  m.safety_events(r.safety_events());
  m.foreign(r.foreign());
  m.security_events(r.security_events());
  m.wire_refused(r.wire_refused());
  return m;
}

}  // namespace formation::record
