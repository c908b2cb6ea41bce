#include "badactor_node.h"

#include <cmath>
#include <spdlog/spdlog.h>
#include <limits>

#include "formation/core/model.h"

namespace formation {

std::optional<std::string> BadActorConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (!(rate > 0.0 && rate <= 10000.0)) return "--rate must be in (0, 10000] bursts/s (got " + std::to_string(rate) + ")";
  if (rogue_robot < -1) return "--rogue-robot must be a robot id >= 0 (got " + std::to_string(rogue_robot) + ")";
  if (!(rogue_from >= 0.0)) return "--rogue-from must be >= 0 s";
  return std::nullopt;
}

BadActorNode::BadActorNode(const BadActorConfig& config)
    : cfg_(runtime::validated(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      stamp_(kSource, cfg_.service.run_id()),
      participant_(transport::participant_config(cfg_.service, "badactor")) {}

void BadActorNode::make_burst_writers() {
  using transport::QosKind;
  setpoint_ = std::make_unique<transport::Writer<msg::FormationSetpoint>>(participant_, transport::topics::kSetpoint,
                                                                           QosKind::kState, 16);
  // Every robot's topics, and one robot beyond q (a topic nobody reads).
  for (std::uint32_t j = 0; j <= sc_.follower_count() + 1; ++j) {
    pose_.push_back(std::make_unique<transport::Writer<msg::RobotPose>>(participant_, transport::topics::pose(j),
                                                                        QosKind::kStream, 16));
    obs_.push_back(std::make_unique<transport::Writer<msg::Observations>>(
        participant_, transport::topics::observations(j), QosKind::kStream, 16));
    cmd_.push_back(std::make_unique<transport::Writer<msg::VelocityCommand>>(
        participant_, transport::topics::command(j), QosKind::kStream, 16));
  }
}

double BadActorNode::bad_value(std::size_t i) {
  static const double values[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                                  -std::numeric_limits<double>::infinity(), 1e300, -1e300, 4.0};
  return values[i % 6];
}

double BadActorNode::bad_time(std::size_t i, double now) const {
  switch (i % 4) {
    case 0: return std::numeric_limits<double>::quiet_NaN();
    case 1: return 1e300;
    case 2: return -1e300;
    default: return now - 20 * sc_.tc;  // out of order: older than what the receivers hold
  }
}

void BadActorNode::burst(std::size_t i, double now) {
  const std::uint32_t q = static_cast<std::uint32_t>(sc_.follower_count());
  // Which robot's topics (one beyond q included); the robot id inside is that
  // robot's, or (one in three) a wrong one.
  const auto topic = static_cast<std::uint32_t>(i % (q + 2));
  const std::uint32_t robot = (i % 3 == 2) ? q + 1 + static_cast<std::uint32_t>(i % 100) : topic;

  msg::RobotPose p;
  p.robot(robot);
  stamp_(p.header(), (i % 2) ? bad_time(i, now) : now);  // a good time with bad values, or a bad time
  p.x(bad_value(i));
  p.y(bad_value(i + 1));
  p.theta(bad_value(i + 2));
  p.applied_valid(true);  // and what it moved with
  p.applied_v(bad_value(i + 3));
  p.applied_omega(bad_value(i + 4));
  p.header().source(i % 5 == 4 ? kSource : topic);  // as the robot's executor, mostly
  pose_[topic]->write(p);

  msg::Observations o;
  o.robot(robot);
  stamp_(o.header(), now);
  o.capture_time(bad_time(i, now));
  for (std::uint32_t j = 0; j <= q; ++j) {
    msg::ViewAngle a;
    a.target(static_cast<std::uint32_t>(core::body_id(static_cast<int>(j))));
    a.angle(bad_value(i + j));
    a.seen(true);
    a.area(bad_value(i + j + 1));
    a.confidence(bad_value(i + j + 2));
    o.angles().push_back(a);
  }
  o.header().source(i % 5 == 4 ? kSource : topic);  // as the robot's camera, mostly
  obs_[topic]->write(o);

  msg::VelocityCommand c;
  c.robot(robot);
  // Non-finite values at a good time, or huge finite ones at a time the
  // executor must refuse. (A finite command at a good time from the
  // estimator's source is indistinguishable from a real one: that is what DDS
  // Security's access control is for.)
  const bool finite_value = i % 2 == 1;
  stamp_(c.header(), finite_value ? bad_time(i, now) : now);
  const double nonfinite[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                              -std::numeric_limits<double>::infinity()};
  c.v(finite_value ? 1e300 : nonfinite[i % 3]);
  c.omega(finite_value ? -1e300 : nonfinite[(i + 1) % 3]);
  c.header().source(i % 5 == 4 ? kSource : 0);  // as the estimator, mostly
  cmd_[topic]->write(c);

  msg::FormationSetpoint s;
  s.follower((i % 3 == 2) ? q + 5 : 1 + static_cast<std::uint32_t>(i % q));
  stamp_(s.header(), now);
  static const double rhos[] = {std::numeric_limits<double>::quiet_NaN(), -1.0, 0.0,
                                std::numeric_limits<double>::infinity(), 1e300};
  s.rho(rhos[i % 5]);
  s.psi(bad_value(i));
  setpoint_->write(s);
}

int BadActorNode::rogue() {
  const auto robot = static_cast<std::uint32_t>(cfg_.rogue_robot);
  if (robot > sc_.follower_count())
    throw std::invalid_argument("--rogue-robot: the scenario has robots 0.." + std::to_string(sc_.follower_count()));
  std::unique_ptr<transport::Writer<msg::VelocityCommand>> writer;
  try {
    writer = std::make_unique<transport::Writer<msg::VelocityCommand>>(participant_, transport::topics::command(robot),
                                                                       transport::QosKind::kStream, 16);
  } catch (const transport::TransportError& e) {
    // What a secured run must do to a rogue of another identity: not an error of this tool.
    spdlog::warn("badactor: no command writer for robot {} ({}): refused", robot, e.what());
    return sit_out();
  }
  join_run();
  std::size_t k = static_cast<std::size_t>(std::ceil(cfg_.rogue_from / sc_.tc));
  std::uint64_t sent = 0;
  for (; k < sc_.steps() && !runtime::stop_requested(); ++k) {
    clock_.sleep_until(k * sc_.tc + 0.1 * sc_.tc);  // just after the estimator's
    msg::VelocityCommand c;
    c.robot(robot);
    stamp_(c.header(), k * sc_.tc);
    c.header().source(0);  // as the estimator
    // A plausible command, hard left: half the robot's limits (a scenario
    // without limits: 0.3 m/s and 1 rad/s, finite, or receivers refuse it as bad).
    c.v(std::isfinite(sc_.v_max) ? 0.5 * sc_.v_max : 0.3);
    c.omega(std::isfinite(sc_.omega_max) ? 0.5 * sc_.omega_max : 1.0);
    sent += writer->write(c);
  }
  spdlog::info("badactor: {} rogue commands to robot {}", sent, robot);
  return 0;
}

void BadActorNode::join_run() {
  // Nothing to wait for: it takes the run's start from the handshake (or its epoch).
  runtime::await_discovery("badactor", clock_, cfg_.service.start_dir, [] { return std::optional<std::string>(); });
}

int BadActorNode::sit_out() {
  join_run();
  clock_.sleep_until(sc_.duration);
  return 0;
}

int BadActorNode::forge() {
  const std::uint32_t node = cfg_.forge_node;
  const std::string claimed = runtime::health_topic(node);
  const std::string own = "formation/health/" + participant_.config().security_identity;
  // The claimed process's own topic first (DDS Security must refuse it), then this identity's.
  std::unique_ptr<transport::Participant> fresh;  // for its own topic, replaced when no reader comes
  std::unique_ptr<transport::Writer<msg::Health>> writer;
  try {
    writer = std::make_unique<transport::Writer<msg::Health>>(participant_, claimed, transport::QosKind::kState, 1);
    spdlog::info("badactor: forging node {}'s heartbeats on {}", node, claimed);
  } catch (const transport::TransportError& e) {
    spdlog::warn("badactor: no writer on {} ({}): refused", claimed, e.what());
  }
  runtime::SimClock wall(runtime::SimClock::wall_ns(), 1.0);
  // A secured participant's handshake with a peer can stall for good (Fast
  // DDS 2.9; formation run restarts its own processes for it): a fresh
  // participant every 3 s until both readers of a process's health topic in a
  // run (the recorder's and formation run's progress view) match, five at most
  // (then it forges to whoever matched).
  constexpr int kReaders = 2;
  for (int attempt = 0; !writer && attempt < 5 && !runtime::stop_requested(); ++attempt) {
    try {
      fresh = std::make_unique<transport::Participant>(transport::participant_config(cfg_.service, "badactor"));
      auto w = std::make_unique<transport::Writer<msg::Health>>(*fresh, own, transport::QosKind::kState, 1);
      const double until = wall.now() + 3.0;
      while (w->matched() < kReaders && wall.now() < until && !runtime::stop_requested())
        wall.sleep_until(wall.now() + 0.02);
      if (w->matched() < kReaders && attempt < 4) {
        spdlog::warn("badactor: {} of {} readers of {} in 3 s: a fresh participant", w->matched(), kReaders, own);
        continue;
      }
      writer = std::move(w);
      spdlog::info("badactor: forging node {}'s heartbeats on {}", node, own);
    } catch (const transport::TransportError& e) {
      spdlog::warn("badactor: no writer on {} ({}): refused", own, e.what());
      break;
    }
  }
  if (!writer) return sit_out();
  join_run();
  std::uint64_t sent = 0;
  for (double t = 0.25; t < sc_.duration && !runtime::stop_requested(); t += 0.5) {
    clock_.sleep_until(t);
    msg::Health h;
    h.node(node);
    stamp_(h.header(), t);
    h.header().source(node);
    h.role(node / 1000);
    h.published(1);
    h.rejected(777);
    sent += writer->write(h);
  }
  spdlog::info("badactor: {} forged heartbeats as node {}", sent, node);
  return 0;
}

int BadActorNode::run() {
  if (cfg_.rogue_robot >= 0) return rogue();
  if (cfg_.forge_node > 0) return forge();
  make_burst_writers();
  const double period = 1.0 / cfg_.rate;  // wall seconds
  runtime::SimClock wall(runtime::SimClock::wall_ns(), 1.0);
  join_run();
  clock_.sleep_until(0.0);
  const double start = wall.now();
  std::size_t i = 0;
  while (!runtime::stop_requested() && clock_.now() < sc_.duration) {
    burst(i, clock_.now());
    ++i;
    wall.sleep_until(start + i * period);
  }
  std::uint64_t n = setpoint_->written();
  for (std::size_t j = 0; j < pose_.size(); ++j) n += pose_[j]->written() + obs_[j]->written() + cmd_[j]->written();
  spdlog::info("badactor: {} bursts, {} bad samples", i, n);
  return 0;
}

}  // namespace formation
