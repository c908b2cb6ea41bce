// formation_executor --robot R: applies velocity commands to robot R through a
// driver and publishes its true pose every control period. The shipped driver
// integrates the unicycle exactly at a fine step with a zero-order hold on the
// last command received.

#include <iostream>
#include <mutex>

#include "formation/core/model.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"

namespace formation {

/// Drives a robot: the interface a real base implements.
class Driver {
 public:
  virtual ~Driver() = default;
  /// Applies (v, omega) for dt simulated seconds.
  virtual void apply(const core::Velocity& u, double dt) = 0;
  virtual core::Pose pose() const = 0;
};

class SimulatedUnicycle : public Driver {
 public:
  explicit SimulatedUnicycle(const core::Pose& p0) : pose_(p0) {}
  void apply(const core::Velocity& u, double dt) override { pose_ = core::unicycle_step(pose_, u, dt); }
  core::Pose pose() const override { return pose_; }

 private:
  core::Pose pose_;
};

class ExecutorNode {
 public:
  ExecutorNode(const runtime::ServiceOptions& opt, int robot)
      : sc_(scenario::load_scenario(opt.scenario)),
        robot_(robot),
        clock_(opt.epoch_ns, opt.time_scale),
        participant_({opt.domain, "executor" + std::to_string(robot), opt.profiles, "", opt.udp_only}),
        pose_writer_(participant_, transport::topics::kPose, transport::QosKind::kStream, 256),
        command_reader_(participant_, transport::topics::kCommand, transport::QosKind::kStream,
                        [this](const msg::VelocityCommand& c) { on_command(c); }, 64) {
    if (robot < 0 || static_cast<std::size_t>(robot) > sc_.follower_count())
      throw std::invalid_argument("--robot must be in [0, " + std::to_string(sc_.follower_count()) + "]");
    driver_ = std::make_unique<SimulatedUnicycle>(robot == 0 ? sc_.leader_initial_pose
                                                             : sc_.follower_initial_pose(robot - 1));
  }

  int run() {
    const double tc = sc_.tc;
    const int substeps = 5;
    std::uint64_t seq = 0;
    for (std::size_t k = 0; k <= sc_.steps() && !runtime::stop_requested(); ++k) {
      const double t = k * tc;
      clock_.sleep_until(t);
      const core::Pose p = driver_->pose();
      msg::RobotPose m;
      m.robot(static_cast<uint32_t>(robot_));
      m.header().source(static_cast<uint32_t>(robot_));
      m.header().seq(++seq);
      m.header().stamp_ns(static_cast<uint64_t>(runtime::SimClock::wall_ns()));
      m.header().sim_time(t);
      m.x(p.x);
      m.y(p.y);
      m.theta(p.theta);
      pose_writer_.write(m);
      for (int s = 1; s <= substeps && !runtime::stop_requested(); ++s) {
        core::Velocity u;
        {
          std::lock_guard<std::mutex> lock(mutex_);
          u = command_;
        }
        driver_->apply(u, tc / substeps);
        clock_.sleep_until(t + s * tc / substeps);
      }
    }
    std::cout << "executor " << robot_ << ": published " << pose_writer_.written() << " poses, received "
              << command_reader_.received() << " commands, rejected " << rejected_ << "\n";
    return 0;
  }

 private:
  void on_command(const msg::VelocityCommand& c) {
    if (c.robot() != static_cast<uint32_t>(robot_)) return;
    if (!std::isfinite(c.v()) || !std::isfinite(c.omega())) {
      ++rejected_;  // never apply a non-finite command
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    command_ = core::Velocity(c.v(), c.omega());
  }

  scenario::Scenario sc_;
  int robot_;
  runtime::SimClock clock_;
  transport::Participant participant_;
  transport::Writer<msg::RobotPose> pose_writer_;
  std::mutex mutex_;
  core::Velocity command_ = core::Velocity::Zero();
  std::atomic<std::uint64_t> rejected_{0};
  transport::Reader<msg::VelocityCommand> command_reader_;
  std::unique_ptr<Driver> driver_;
};

}  // namespace formation

int main(int argc, char** argv) {
  CLI::App app{"Motion executor for one robot"};
  formation::runtime::ServiceOptions opt;
  int robot = 0;
  opt.add_to(app);
  app.add_option("--robot", robot, "Robot id (0 = leader)")->required();
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_executor", opt, [&] {
    formation::ExecutorNode node(opt, robot);
    return node.run();
  });
}
