#include "executor_node.h"

#include <algorithm>
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <spdlog/spdlog.h>

namespace formation {

std::optional<std::string> ExecutorConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (service.lockstep && actuation != Actuation::kIdeal)
    return "--lockstep needs --actuation ideal (a command acting from its arrival has no step to wait for)";
  if (robot < 0) return "--robot must be >= 0 (got " + std::to_string(robot) + ")";
  if (substeps < 1 || substeps > 1000) return "--substeps must be in [1, 1000] (got " + std::to_string(substeps) + ")";
  return std::nullopt;
}

/// The state file's layout: a mapped page the kernel keeps when the process dies.
struct StateRecord {
  std::uint64_t magic;  ///< kStateMagic once a pose has been written
  double x, y, theta;
};

namespace {
constexpr std::uint64_t kStateMagic = 0x666f726d706f7365ULL;  // "formpose"
}  // namespace

SimulatedUnicycle::SimulatedUnicycle(const core::Pose& p0, std::string state_file)
    : pose_(p0), state_file_(std::move(state_file)) {
  if (state_file_.empty()) return;
  const int fd = ::open(state_file_.c_str(), O_RDWR | O_CREAT, 0644);
  if (fd < 0) throw std::runtime_error(state_file_ + ": cannot open the robot state");
  if (::ftruncate(fd, sizeof(StateRecord)) != 0) {
    ::close(fd);
    throw std::runtime_error(state_file_ + ": cannot size the robot state");
  }
  void* m = ::mmap(nullptr, sizeof(StateRecord), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  ::close(fd);
  if (m == MAP_FAILED) throw std::runtime_error(state_file_ + ": cannot map the robot state");
  state_ = static_cast<StateRecord*>(m);
  if (state_->magic == kStateMagic) {
    const core::Pose p{state_->x, state_->y, state_->theta};
    if (!core::is_plausible(p)) throw std::runtime_error(state_file_ + ": not a robot pose");
    pose_ = p;
    resumed_ = true;
  }
  save();
}

SimulatedUnicycle::~SimulatedUnicycle() {
  if (state_) ::munmap(state_, sizeof(StateRecord));
}

void SimulatedUnicycle::apply(const core::Velocity& u, double dt) {
  pose_ = core::unicycle_step(pose_, u, dt);
  save();
}

void SimulatedUnicycle::save() {
  if (!state_) return;
  // A plain store into the mapped page: no system call per step; the page
  // outlives a SIGKILL of this process.
  state_->x = pose_.x;
  state_->y = pose_.y;
  state_->theta = pose_.theta;
  state_->magic = kStateMagic;
}

namespace {
/// The robot whose host runs the estimator/controller that commands robot
/// `robot` (its health topic's and its Stamps' source): the leader's (0), or
/// decentralized a follower's own.
std::uint32_t command_source(const scenario::Scenario& sc, int robot) {
  return sc.architecture == loop::Architecture::kDecentralized ? static_cast<std::uint32_t>(robot) : 0;
}
}  // namespace

ExecutorNode::ExecutorNode(const ExecutorConfig& config, std::shared_ptr<transport::Participant> shared, bool listen)
    : cfg_(runtime::validated(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario, cfg_.service.architecture)),
      command_source_(command_source(sc_, cfg_.robot)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      slip_(sc_.velocity_noise_sd(static_cast<std::size_t>(cfg_.robot)), cfg_.seed, cfg_.service.trial,
            static_cast<std::uint32_t>(cfg_.robot)),
      hold_(sc_.v_max, sc_.omega_max, sc_.command_timeout),
      gate_(sc_.command_timeout, std::max(1.0, 10.0 * sc_.command_timeout)),
      cmd_link_(transport::participant_config(cfg_.service, "executor", cfg_.robot).faults, "cmd",
                static_cast<std::uint32_t>(cfg_.robot), cfg_.service.inject_seed, cfg_.service.trial),
      stamp_(static_cast<std::uint32_t>(cfg_.robot), cfg_.service.run_id()),
      participant_(shared ? shared
                          : std::make_shared<transport::Participant>(transport::participant_config(
                                cfg_.service, "executor" + std::to_string(cfg_.robot), cfg_.robot))),
      pose_writer_(*participant_, transport::topics::pose(cfg_.robot), transport::QosKind::kStream,
                   transport::kStreamHistory),
      heartbeat_(*participant_, transport::Role::kExecutor, static_cast<std::uint32_t>(cfg_.robot), listen),
      estimator_health_(
          *participant_, transport::topics::health(transport::Role::kEstimator, command_source_),
          transport::QosKind::kState,
          transport::Reader<msg::Health>::OriginCallback([this](const msg::Health&, const transport::Guid& w) {
            std::lock_guard<std::mutex> lock(mutex_);
            gate_.heard(transport::prefix_of(w));
          }),
          1),
      command_reader_(*participant_, transport::topics::command(cfg_.robot), transport::QosKind::kStream,
                      transport::Reader<msg::VelocityCommand>::OriginCallback(
                          [this](const msg::VelocityCommand& c, const transport::Guid& w) { on_command(c, w); }),
                      64) {
  if (static_cast<std::size_t>(cfg_.robot) > sc_.follower_count())
    throw std::invalid_argument("--robot must be in [0, " + std::to_string(sc_.follower_count()) + "] (got " +
                                std::to_string(cfg_.robot) + ")");
  for (const auto& f : participant_->config().faults)
    if (f.link == "executor" && !cfg_.service.lockstep)
      throw std::invalid_argument("--inject " + f.to_string() +
                                  ": an executor fault is for --lockstep; in real time kill the process");
  auto driver = std::make_unique<SimulatedUnicycle>(
      cfg_.robot == 0 ? sc_.leader_initial_pose : sc_.follower_initial_pose(cfg_.robot - 1), cfg_.state_file);
  if (driver->resumed())
    spdlog::info("executor{}: robot resumed at ({}, {}, {}) from {}", cfg_.robot, driver->pose().x, driver->pose().y,
                 driver->pose().theta, cfg_.state_file);
  driver_ = std::move(driver);
}

bool ExecutorNode::gate(const msg::VelocityCommand& c, const transport::Guid& writer) {
  const double now = clock_.now();
  const loop::CommandGate::Decision d = gate_.offer(writer, estimator_health_.matched_writer_peers(), now);
  counters_.security_events += d.new_source + d.conflict_started + d.ambiguous;
  if (d.ambiguous)
    spdlog::error("executor{}: more than one participant writes the estimator's health topic: commands only from "
                  "the one first seen",
                  cfg_.robot);
  if (d.repinned)
    spdlog::warn("executor{}: the estimator's participant changed (a restart): commands now from writer {}",
                 cfg_.robot, transport::to_string(writer));
  if (d.new_source)
    spdlog::error("executor{}: commands from writer {}, not the run's estimator: refused (a second command source)",
                  cfg_.robot, transport::to_string(writer));
  if (d.conflict_started)
    // Its arrival, not its stamp: a stranger's first sample can come late (a
    // shared-memory port opened by it blocks its writer; Heartbeat).
    spdlog::error(
        "executor{}: two command sources at t = {:.3f} s (the estimator's and writer {}, its command "
        "stamped {:.3f} s): robot stopped until the other is silent for {} s",
        cfg_.robot, now, transport::to_string(writer), c.header().sim_time(), gate_.release());
  if (d.outcome == loop::CommandGate::Outcome::kPass) return true;
  ++counters_.foreign;
  return false;
}

core::Velocity ExecutorNode::gated(const core::Velocity& u) {
  return gate_.stopped(clock_.now()) ? core::Velocity::Zero() : u;
}

void ExecutorNode::on_command(const msg::VelocityCommand& c, const transport::Guid& writer) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  if (c.robot() != static_cast<std::uint32_t>(cfg_.robot) || c.header().source() != command_source_) {
    ++counters_.rejected;  // another robot's, or not from the estimator/controller
    return;
  }
  const double t = c.header().sim_time();
  if (!std::isfinite(c.v()) || !std::isfinite(c.omega()) || !std::isfinite(t) ||
      std::abs(t - clock_.now()) > runtime::stamp_horizon(sc_.tc)) {
    ++counters_.rejected;  // never apply a non-finite command, nor one with a forged time
    return;
  }
  if (!gate(c, writer)) return;
  const auto step = static_cast<std::size_t>(std::max(0L, std::lround(t / sc_.tc)));
  if (cfg_.service.lockstep) {
    // The command link's fault in whole steps, as `formation sim` applies it
    // (sent at its stamp's time); taken by the step it is due at (apply_step).
    received_ = std::max(received_, static_cast<long>(step));
    cmd_link_.send(t, Command{step, core::Velocity(c.v(), c.omega())}, cmd_line_,
                   [this](const Command& cmd, double at) { offer(cmd, at); });
    command_in_.notify_all();
  } else {
    offer(Command{step, core::Velocity(c.v(), c.omega())}, clock_.now());
  }
  arrivals_.emplace(step, std::make_pair(c.header().stamp_ns(), static_cast<std::uint64_t>(runtime::SimClock::wall_ns())));
}

void ExecutorNode::offer(const Command& c, double at) {
  if (hold_.offer(c.step, c.u, at) != loop::CommandHold::Offer::kAccepted)
    ++counters_.rejected;  // overtaken by a newer one, or a duplicate of the step's command
}

core::Velocity ExecutorNode::applied(const loop::CommandHold::Applied& a, std::uint64_t stops_before) {
  // Safety events: a step on a saturated command (the law asked for more than the robot has), a watchdog stop.
  counters_.safety_events += a.saturated + (hold_.watchdog_stops() - stops_before);
  return a.u;
}

void ExecutorNode::publish_pose(double t) {
  const core::Pose p = driver_->pose();
  msg::RobotPose m;
  m.robot(static_cast<std::uint32_t>(cfg_.robot));
  stamp_(m.header(), t);
  m.x(p.x);
  m.y(p.y);
  m.theta(p.theta);
  m.applied_command_ns(applied_.first);
  m.command_arrival_ns(applied_.second);
  applied_ = {0, 0};
  m.applied_valid(moved_time_ > 0.0);
  // One move since the last pose (ideal actuation): its velocity itself, not
  // the mean (u dt / dt is not always u to the last bit).
  const core::Velocity mean = moves_ == 1 ? last_moved_ : core::Velocity(moved_ / std::max(moved_time_, 1e-300));
  if (moved_time_ > 0.0) {
    m.applied_v(mean(0));
    m.applied_omega(mean(1));
  }
  moved_ = core::Velocity::Zero();
  moved_time_ = 0.0;
  moves_ = 0;
  pose_writer_.write(m);
}

void ExecutorNode::start() {
  // The estimator; the leader's camera and this robot's own.
  const int cameras = (cfg_.robot == 0 ? 1 : 2) + (cfg_.service.recorder ? 1 : 0);
  // The first heartbeat, before the run, opens the transport to every peer (a
  // shared-memory port's first message blocks about 1/3 s: Heartbeat); it
  // must not fall on the first pose.
  runtime::await_discovery(
      "executor" + std::to_string(cfg_.robot), clock_, cfg_.service.start_dir,
      [&]() -> std::optional<std::string> {
        if (command_reader_.matched() < 1) return "command reader: no writer";
        if (estimator_health_.matched() < 1) return "estimator's health: no writer (who commands this robot)";
        if (pose_writer_.matched() < cameras)
          return "pose writer: " + std::to_string(pose_writer_.matched()) + " of " + std::to_string(cameras) +
                 " readers";
        if (!heartbeat_.reaches(pose_writer_.matched_peers())) return "heartbeat: not every peer's health reader";
        return std::nullopt;
      },
      [&] {
        std::lock_guard<std::mutex> lock(mutex_);
        heartbeat_.publish(std::min(0.0, clock_.now()), counters_);
      },
      cfg_.service.realtime);
  if (cfg_.service.lockstep) clock_.enter_lockstep();
}

void ExecutorNode::begin(std::size_t first) {
  std::lock_guard<std::mutex> lock(mutex_);
  hold_.restart(first, first * sc_.tc);
}

void ExecutorNode::publish_step(std::size_t k) {
  const double t = k * sc_.tc;
  publish_pose(t);
  if (runtime::heartbeat_due(k, sc_.tc, 2 * static_cast<std::size_t>(cfg_.robot))) publish_health(t);
}

void ExecutorNode::publish_health(double t) {
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.published = pose_writer_.written();
  counters_.missed_deadlines = late_;
  heartbeat_.publish(t, counters_);
}

void ExecutorNode::apply_step(std::size_t k) {
  core::Velocity u;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    const netem::ExecutorPhase phase = phase_at(k);
    if (cfg_.service.lockstep) {
      // Step k moves once the estimator's command k is in (whatever the link does with it).
      clock_.wait_until(command_in_, lock, 0.0, [&] { return received_ >= static_cast<long>(k); });
      // Back from an executor fault: a restarted process, nothing in force.
      if (phase == netem::ExecutorPhase::kBack) hold_.restart(k, k * sc_.tc);
      cmd_line_.pop_due(loop::step_deadline(k, sc_.tc), [this](const Command& cmd, double at) { offer(cmd, at); });
    }
    if (phase == netem::ExecutorPhase::kDown) {
      // Down (an executor fault): its robot stands, what it was sent is lost.
      arrivals_.erase(arrivals_.begin(), arrivals_.upper_bound(k));
      return;
    }
    auto a = arrivals_.find(k);
    applied_ = a != arrivals_.end() ? a->second : std::make_pair<std::uint64_t, std::uint64_t>(0, 0);
    arrivals_.erase(arrivals_.begin(), arrivals_.upper_bound(k));
    const std::uint64_t stops = hold_.watchdog_stops();
    const loop::CommandHold::Applied step = hold_.for_step(k, (k + 1) * sc_.tc);
    late_ += !step.on_time;
    u = gated(applied(step, stops));
  }
  move(u, sc_.tc, k);
}

void ExecutorNode::apply_substep() {
  core::Velocity u;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    arrivals_.clear();  // on arrival: no period a command is the result of
    const std::uint64_t stops = hold_.watchdog_stops();
    u = gated(applied(hold_.newest(clock_.now()), stops));
  }
  move(u, sc_.tc / cfg_.substeps, static_cast<std::size_t>(std::max(0.0, std::floor(clock_.now() / sc_.tc))));
}

void ExecutorNode::move(const core::Velocity& u, double dt, std::size_t k) {
  driver_->apply(slip_.moved(k, u), dt);
  moved_ += u * dt;
  moved_time_ += dt;
  last_moved_ = u;
  ++moves_;
}

void ExecutorNode::finish() {
  publish_health(clock_.now());
  spdlog::info("executor {}: published {} poses, received {} commands, rejected {}, late {}, saturated steps {}, "
               "watchdog stops {}, foreign {}, conflict stops {}",
               cfg_.robot, pose_writer_.written(), counters_.received, counters_.rejected, late_,
               hold_.saturated_steps(), hold_.watchdog_stops(), counters_.foreign, gate_.conflicts());
}

int ExecutorNode::run() {
  const double tc = sc_.tc;
  start();
  // A (re)start after the epoch joins at the current step.
  const std::size_t first = runtime::join_step(clock_, tc);
  begin(first);
  for (std::size_t k = first; k <= sc_.steps() && !runtime::stop_requested(); ++k) {
    const double t = k * tc;
    clock_.sleep_until(t);
    publish_step(k);
    if (k == sc_.steps()) break;
    if (cfg_.actuation == Actuation::kIdeal) {
      clock_.sleep_until(t + tc);
      apply_step(k);
    } else {
      for (int s = 1; s <= cfg_.substeps && !runtime::stop_requested(); ++s) {
        apply_substep();
        clock_.sleep_until(t + s * tc / cfg_.substeps);
      }
    }
  }
  finish();
  return 0;
}

}  // namespace formation
