#include "formation/scenario/scenario.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "formation/core/angles.h"
#include "formation/netem/netem.h"
#include "scenario.pb.h"

namespace formation::scenario {
namespace {

namespace pb = ::formation::proto;

class Collector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, int column, const std::string& message) override {
    if (first.empty()) first = "line " + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message;
  }
  void AddWarning(int, int, const std::string&) override {}
  std::string first;
};

/// Collects the first validation error with the field path that caused it.
class Checker {
 public:
  explicit Checker(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw ScenarioError(source_ + ": " + field + " " + what);
  }
  static std::string num(double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  }
  double positive(const std::string& field, bool has, double v) const {
    if (!has) fail(field, "is required");
    if (!std::isfinite(v) || !(v > 0.0)) fail(field, "must be > 0 (got " + num(v) + ")");
    return v;
  }
  double finite(const std::string& field, bool has, double v) const {
    if (!has) fail(field, "is required");
    if (!std::isfinite(v)) fail(field, "must be finite (got " + num(v) + ")");
    return v;
  }
  double finite_or(const std::string& field, bool has, double v, double fallback) const {
    return has ? finite(field, true, v) : fallback;
  }
  double positive_or(const std::string& field, bool has, double v, double fallback) const {
    return has ? positive(field, true, v) : fallback;
  }
  template <int N, typename Repeated>
  Eigen::Matrix<double, N, 1> diag(const std::string& field, const Repeated& values,
                                   const Eigen::Matrix<double, N, 1>& fallback, bool allow_zero) const {
    if (values.empty()) return fallback;
    if (values.size() != N)
      fail(field, "must have " + std::to_string(N) + " values (got " + std::to_string(values.size()) + ")");
    Eigen::Matrix<double, N, 1> out;
    for (int i = 0; i < N; ++i) {
      const double v = values.Get(i);
      const std::string f = field + "[" + std::to_string(i) + "]";
      if (!std::isfinite(v) || v < 0.0 || (!allow_zero && v == 0.0))
        fail(f, std::string("must be ") + (allow_zero ? ">= 0" : "> 0") + " (got " + num(v) + ")");
      out(i) = v;
    }
    return out;
  }

 private:
  std::string source_;
};

core::State state(const Checker& c, const std::string& field, bool has, const pb::RelativeState& s) {
  if (!has) c.fail(field, "is required");
  const double rho = c.positive(field + ".rho", s.has_rho(), s.rho());
  const double psi = c.finite(field + ".psi", s.has_psi(), s.psi());
  const double beta = c.finite(field + ".beta", s.has_beta(), s.beta());
  if (std::abs(core::wrap_angle(beta)) >= core::kPi)
    c.fail(field + ".beta", "must satisfy |beta| < pi (Proposition 4; got " + Checker::num(beta) + ")");
  return {rho, core::wrap_angle(psi), core::wrap_angle(beta)};
}

HsvRange hsv(const Checker& c, const std::string& field, const pb::HsvRange& h, const HsvRange& fallback) {
  HsvRange out = fallback;
  auto take = [&](const char* name, bool has, uint32_t v, uint32_t max, int& dst) {
    if (!has) return;
    if (v > max) c.fail(field + "." + name, "must be <= " + std::to_string(max) + " (got " + std::to_string(v) + ")");
    dst = static_cast<int>(v);
  };
  take("h_min", h.has_h_min(), h.h_min(), 179, out.h_min);
  take("h_max", h.has_h_max(), h.h_max(), 179, out.h_max);
  take("s_min", h.has_s_min(), h.s_min(), 255, out.s_min);
  take("s_max", h.has_s_max(), h.s_max(), 255, out.s_max);
  take("v_min", h.has_v_min(), h.v_min(), 255, out.v_min);
  take("v_max", h.has_v_max(), h.v_max(), 255, out.v_max);
  if (out.s_min > out.s_max) c.fail(field + ".s_min", "must be <= s_max");
  if (out.v_min > out.v_max) c.fail(field + ".v_min", "must be <= v_max");
  return out;
}

CameraSpec camera(const Checker& c, const std::string& field, const pb::Camera& cam, CameraSpec out) {
  if (cam.has_width()) out.width = static_cast<int>(cam.width());
  if (cam.has_height()) out.height = static_cast<int>(cam.height());
  if (out.width < 16 || out.width > 8192)
    c.fail(field + ".width", "must be in [16, 8192] (got " + std::to_string(out.width) + ")");
  if (out.height < 16 || out.height > 8192)
    c.fail(field + ".height", "must be in [16, 8192] (got " + std::to_string(out.height) + ")");
  out.u0 = c.finite_or(field + ".u0", cam.has_u0(), cam.u0(), out.width / 2.0);
  out.v0 = c.finite_or(field + ".v0", cam.has_v0(), cam.v0(), out.height / 2.0);
  if (out.u0 < 0 || out.u0 >= out.width) c.fail(field + ".u0", "must lie inside the image");
  if (out.v0 < 0 || out.v0 >= out.height) c.fail(field + ".v0", "must lie inside the image");
  out.mount_offset = c.finite_or(field + ".mount_offset", cam.has_mount_offset(), cam.mount_offset(), out.mount_offset);
  if (cam.has_mirrored()) out.mirrored = cam.mirrored();
  out.fps = c.positive_or(field + ".fps", cam.has_fps(), cam.fps(), out.fps);
  return out;
}

// Default colours: distinct hues, saturated, bright enough for the renderer.
HsvRange hue_band(int lo, int hi) { return {lo, hi, 120, 255, 60, 255}; }

void generate_pattern(const Checker& c, const pb::Pattern& p, double init_factor, std::vector<FollowerSpec>& out) {
  if (p.kind() == pb::Pattern::KIND_UNSPECIFIED) {
    if (p.has_count()) c.fail("pattern.kind", "is required when pattern.count is set");
    return;
  }
  if (!p.has_count() || p.count() < 1) c.fail("pattern.count", "must be >= 1");
  // Checked before generating: a huge count must not allocate before it is refused.
  if (p.count() > kMaxFollowers - std::min(out.size(), kMaxFollowers))
    c.fail("pattern.count", "makes more than " + std::to_string(kMaxFollowers) + " followers");
  const double offset = c.finite_or("pattern.initial_offset", p.has_initial_offset(), p.initial_offset(), 0.2);
  if (offset <= -1.0) c.fail("pattern.initial_offset", "must be > -1");
  const std::size_t base = out.size();
  for (uint32_t i = 0; i < p.count(); ++i) {
    double x = 0.0, y = 0.0;  // marker P in the leader frame
    switch (p.kind()) {
      case pb::Pattern::WEDGE: {
        const double sp = c.positive("pattern.spacing", p.has_spacing(), p.spacing());
        const double row = 1.0 + i / 2;
        x = -row * sp;
        y = (i % 2 == 0 ? 1.0 : -1.0) * row * sp;
        break;
      }
      case pb::Pattern::LINE: {
        const double sp = c.positive("pattern.spacing", p.has_spacing(), p.spacing());
        x = -(1.0 + i) * sp;
        break;
      }
      case pb::Pattern::RING: {
        const double r = c.positive("pattern.radius", p.has_radius(), p.radius());
        const double a = core::kPi / 2.0 + core::kTwoPi * i / p.count();  // first one on the left
        x = r * std::cos(a);
        y = r * std::sin(a);
        break;
      }
      default:
        c.fail("pattern.kind", "is not a known pattern");
    }
    FollowerSpec f;
    f.name = "follower" + std::to_string(base + i + 1);
    const double rho = std::hypot(x, y), psi = std::atan2(y, x);
    f.desired = {rho, psi};
    f.initial = {rho * (1.0 + offset), psi, 0.0};
    f.initial_estimate = {f.initial(0) * init_factor, psi, 0.0};
    out.push_back(f);
  }
}

/// leader.active_sensing: off when no policy is given; its fields' defaults
/// (ActiveSensingConfig's), off_range_sd half of on_range_sd unless given; the
/// excitation on top of the fastest planned turn must stay within limits.omega_max.
loop::ActiveSensingConfig active_sensing(const Checker& c, const pb::ActiveSensing& m, const Scenario& s) {
  using Policy = loop::ActiveSensingConfig::Policy;
  loop::ActiveSensingConfig a;
  switch (m.policy()) {
    case pb::ActiveSensing::POLICY_UNSPECIFIED:
      return a;
    case pb::ActiveSensing::WEAVE:
      a.policy = Policy::kWeave;
      break;
    case pb::ActiveSensing::RECEDING_HORIZON:
      a.policy = Policy::kRecedingHorizon;
      break;
    default:
      c.fail("leader.active_sensing.policy", "is not a known policy (WEAVE, RECEDING_HORIZON)");
  }
  auto take = [](bool has, double v, double& out) {
    if (has) out = v;
  };
  take(m.has_on_range_sd(), m.on_range_sd(), a.on_range_sd);
  a.off_range_sd = m.has_off_range_sd() ? m.off_range_sd() : a.on_range_sd / 2;
  take(m.has_max_excitation(), m.max_excitation(), a.max_excitation);
  take(m.has_corridor(), m.corridor(), a.corridor);
  take(m.has_heading_bound(), m.heading_bound(), a.heading_bound);
  take(m.has_weave_period(), m.weave_period(), a.weave_period);
  take(m.has_horizon(), m.horizon(), a.horizon);
  take(m.has_replan(), m.replan(), a.replan);
  take(m.has_deviation_weight(), m.deviation_weight(), a.deviation_weight);
  take(m.has_return_bandwidth(), m.return_bandwidth(), a.return_bandwidth);
  take(m.has_det_j_threshold(), m.det_j_threshold(), a.det_j_threshold);
  a.follower_limits = core::Velocity(s.v_max, s.omega_max);
  if (auto err = a.validate(s.tc)) {  // "leader.active_sensing.<field> must be ..."
    const auto space = err->find(' ');
    c.fail(err->substr(0, space), err->substr(space + 1));
  }
  double fastest = 0;
  for (const auto& g : s.segments) fastest = std::max(fastest, std::abs(g.omega));
  if (fastest + a.max_excitation > s.omega_max)
    c.fail("leader.active_sensing.max_excitation", "on top of the fastest planned turn (" + Checker::num(fastest) +
                                                       " rad/s) exceeds limits.omega_max (" +
                                                       Checker::num(s.omega_max) + ")");
  return a;
}

/// plant.velocity_noise_sd of `field`: two values >= 0, or `fallback` when the message has none.
Eigen::Vector2d velocity_noise(const Checker& c, const std::string& field, const pb::Plant& p,
                               const Eigen::Vector2d& fallback) {
  if (p.velocity_noise_sd_size() == 0) return fallback;
  const std::string f = field + ".velocity_noise_sd";
  if (p.velocity_noise_sd_size() != 2)
    c.fail(f, "needs 2 values, [v m/s, omega rad/s] (got " + std::to_string(p.velocity_noise_sd_size()) + ")");
  Eigen::Vector2d sd;
  for (int i = 0; i < 2; ++i) {
    sd(i) = p.velocity_noise_sd(i);
    if (!std::isfinite(sd(i)) || sd(i) < 0.0)
      c.fail(f, "values must be finite and >= 0 (got " + Checker::num(sd(i)) + ")");
  }
  return sd;
}

}  // namespace

std::optional<std::string> check_architecture(const Scenario& s, const std::vector<netem::LinkFault>& faults) {
  if (s.architecture != loop::Architecture::kDecentralized) return std::nullopt;
  for (const auto& f : faults)
    if (f.link == "cmd")
      return "DECENTRALIZED has no cmd link to fault (" + f.to_string() +
             "): each follower applies the command it computes; fault xi (the leader camera's view-angles) or "
             "leader_input (u_L) instead";
  return std::nullopt;
}

namespace {

Scenario convert(const pb::Scenario& m, const std::string& source) {
  const Checker c(source);
  Scenario s;
  s.source = source;
  s.name = m.name().empty() ? "unnamed" : m.name();
  s.tc = c.positive("tc", m.has_tc(), m.tc());
  s.d = c.positive("d", m.has_d(), m.d());
  s.duration = c.positive("duration", m.has_duration(), m.duration());
  if (s.duration < s.tc) c.fail("duration", "must be >= tc");
  if (s.duration / s.tc > 1e8) c.fail("duration", "is more than 1e8 control periods");

  const auto& lp = m.leader().initial_pose();
  s.leader_initial_pose = {c.finite("leader.initial_pose.x", true, lp.x()),
                           c.finite("leader.initial_pose.y", true, lp.y()),
                           core::wrap_angle(c.finite("leader.initial_pose.theta", true, lp.theta()))};
  if (m.leader().segment_size() == 0) c.fail("leader.segment", "needs at least one tract");
  for (int i = 0; i < m.leader().segment_size(); ++i) {
    const auto& g = m.leader().segment(i);
    const std::string f = "leader.segment[" + std::to_string(i) + "]";
    s.segments.push_back({c.positive(f + ".duration", g.has_duration(), g.duration()),
                          c.finite(f + ".v", g.has_v(), g.v()), c.finite(f + ".omega", g.has_omega(), g.omega())});
  }
  s.loop = m.leader().loop();

  const auto& e = m.estimator();
  const double init_factor =
      c.positive_or("estimator.initial_range_factor", e.has_initial_range_factor(), e.initial_range_factor(), 1.0);
  s.p0_diag = c.diag<3>("estimator.p0_diag", e.p0_diag(), s.p0_diag, false);
  s.q_diag = c.diag<3>("estimator.q_diag", e.q_diag(), s.q_diag, true);
  s.r_diag = c.diag<2>("estimator.r_diag", e.r_diag(), s.r_diag, false);

  if (static_cast<std::size_t>(m.follower_size()) > kMaxFollowers)
    c.fail("follower", "has more than " + std::to_string(kMaxFollowers) + " followers");
  for (int i = 0; i < m.follower_size(); ++i) {
    const auto& pf = m.follower(i);
    // Followers count from 1 in every message, as in states.csv and the summaries.
    const std::string f = "follower " + std::to_string(i + 1) + ":";
    FollowerSpec fs;
    fs.name = pf.name().empty() ? "follower" + std::to_string(i + 1) : pf.name();
    fs.initial = state(c, f + " initial", pf.has_initial(), pf.initial());
    if (!pf.has_desired()) c.fail(f + " desired", "is required");
    fs.desired = {c.positive(f + " desired.rho", pf.desired().has_rho(), pf.desired().rho()),
                  core::wrap_angle(c.finite(f + " desired.psi", pf.desired().has_psi(), pf.desired().psi()))};
    if (pf.has_initial_estimate()) {
      fs.initial_estimate = state(c, f + " initial_estimate", true, pf.initial_estimate());
    } else {
      fs.initial_estimate = fs.initial;
      fs.initial_estimate(0) *= init_factor;
    }
    s.followers.push_back(fs);
  }
  generate_pattern(c, m.pattern(), init_factor, s.followers);
  // Wheel slip: a robot's own, else the scenario's.
  const Eigen::Vector2d every = velocity_noise(c, "plant", m.plant(), Eigen::Vector2d::Zero());
  s.leader_velocity_noise_sd = velocity_noise(c, "leader.plant", m.leader().plant(), every);
  for (std::size_t i = 0; i < s.followers.size(); ++i)
    s.followers[i].velocity_noise_sd = static_cast<int>(i) < m.follower_size()
                                           ? velocity_noise(c, "follower " + std::to_string(i + 1) + ": plant",
                                                            m.follower(static_cast<int>(i)).plant(), every)
                                           : every;
  // At most kMaxFollowers: the listed ones are checked before they are read, a pattern's before it is generated.
  if (s.followers.empty()) c.fail("follower", "needs at least one follower (or a pattern)");

  s.k1 = c.positive("controller.k1", m.controller().has_k1(), m.controller().k1());
  s.k2 = c.positive("controller.k2", m.controller().has_k2(), m.controller().k2());
  if (auto err = s.controller_config().validate()) c.fail("d", *err);

  s.psi_noise_var = m.noise().has_psi_var() ? m.noise().psi_var() : s.r_diag(0);
  s.beta_noise_var = m.noise().has_beta_var() ? m.noise().beta_var() : s.r_diag(1);
  if (!std::isfinite(s.psi_noise_var) || s.psi_noise_var < 0) c.fail("noise.psi_var", "must be >= 0");
  if (!std::isfinite(s.beta_noise_var) || s.beta_noise_var < 0) c.fail("noise.beta_var", "must be >= 0");

  s.gate_nis = e.has_gate_nis() ? e.gate_nis() : 0.0;
  if (!(s.gate_nis >= 0.0) || !std::isfinite(s.gate_nis))
    c.fail("estimator.gate_nis", "must be >= 0 (got " + Checker::num(s.gate_nis) + ")");
  switch (e.discretization()) {
    case pb::Estimator::DISCRETIZATION_UNSPECIFIED:
    case pb::Estimator::EXACT:
      s.discretization = core::Discretization::kExact;
      break;
    case pb::Estimator::EULER:
      s.discretization = core::Discretization::kEuler;
      break;
    default:
      c.fail("estimator.discretization", "is not a known discretization (EXACT, EULER)");
  }
  switch (e.range_coordinates()) {
    case pb::Estimator::RANGE_COORDINATES_UNSPECIFIED:
    case pb::Estimator::INVERSE_RANGE:
      s.range_coordinates = core::RangeCoordinates::kInverseRange;
      break;
    case pb::Estimator::RANGE:
      s.range_coordinates = core::RangeCoordinates::kRange;
      break;
    default:
      c.fail("estimator.range_coordinates", "is not known (RANGE, INVERSE_RANGE)");
  }
  const auto& lim = m.limits();
  if (lim.has_v_max()) s.v_max = c.positive("limits.v_max", true, lim.v_max());
  if (lim.has_omega_max()) s.omega_max = c.positive("limits.omega_max", true, lim.omega_max());
  s.command_timeout =
      c.positive_or("limits.command_timeout", lim.has_command_timeout(), lim.command_timeout(), 3 * s.tc);
  s.lost_timeout =
      c.positive_or("limits.lost_timeout", lim.has_lost_timeout(), lim.lost_timeout(), std::max(10 * s.tc, 0.25));
  // A hold is a stop short of a loss: below lost_timeout.
  auto hold = [&](const char* field, bool given, double value) -> std::optional<double> {
    if (!given) return std::nullopt;
    const double t = c.positive(field, true, value);
    if (!(t < s.lost_timeout))
      c.fail(field, "must be below limits.lost_timeout (" + Checker::num(s.lost_timeout) +
                        " s: a hold that long is a loss; got " + Checker::num(t) + ")");
    return t;
  };
  s.leader_input_timeout =
      hold("limits.leader_input_timeout", lim.has_leader_input_timeout(), lim.leader_input_timeout());
  s.leader_camera_timeout =
      hold("limits.leader_camera_timeout", lim.has_leader_camera_timeout(), lim.leader_camera_timeout());
  s.active_sensing = active_sensing(c, m.leader().active_sensing(), s);
  switch (m.architecture()) {
    case pb::CENTRALIZED:
      break;
    case pb::DECENTRALIZED:
      s.architecture = loop::Architecture::kDecentralized;
      break;
    default:
      c.fail("architecture", "is not a known architecture (CENTRALIZED, DECENTRALIZED)");
  }
  std::vector<netem::LinkFault> faults;
  for (int i = 0; i < m.inject_size(); ++i) {
    try {
      faults.push_back(netem::parse_link_fault(m.inject(i)));
    } catch (const std::invalid_argument& e) {
      c.fail("inject " + std::to_string(i + 1) + ":", std::string("is not a link fault: ") + e.what());
    }
    s.inject.push_back(m.inject(i));
  }
  if (auto e = check_architecture(s, faults)) c.fail("architecture", *e);

  const auto& v = m.vision();
  CameraSpec lc;
  s.vision.leader_camera = camera(c, "vision.leader_camera", v.leader_camera(), lc);
  s.vision.follower_camera = camera(c, "vision.follower_camera", v.follower_camera(), lc);
  s.vision.leader_color = hsv(c, "vision.leader_color", v.leader_color(), hue_band(170, 10));
  const HsvRange defaults[] = {hue_band(50, 70), hue_band(100, 130), hue_band(140, 160), hue_band(10, 20)};
  for (int i = 0; i < v.follower_color_size(); ++i)
    s.vision.follower_colors.push_back(
        hsv(c, "vision.follower_color[" + std::to_string(i) + "]", v.follower_color(i), defaults[0]));
  if (s.vision.follower_colors.empty()) s.vision.follower_colors.assign(defaults, defaults + 4);
  s.vision.marker_color = hsv(c, "vision.marker_color", v.marker_color(), hue_band(25, 35));
  s.vision.min_area_px = c.positive_or("vision.min_area_px", v.has_min_area_px(), v.min_area_px(), 4.0);
  return s;
}

}  // namespace

std::size_t Scenario::steps() const { return static_cast<std::size_t>(std::llround(duration / tc)); }

core::Velocity Scenario::leader_input_at(double t) const {
  if (loop) {
    double period = 0.0;
    for (const Segment& g : segments) period += g.duration;
    t = std::fmod(std::max(0.0, t), period);
  }
  double end = 0.0;
  for (const Segment& g : segments) {
    end += g.duration;
    if (t < end) return {g.v, g.omega};
  }
  return {segments.back().v, segments.back().omega};
}

core::Velocity Scenario::leader_input(std::size_t k) const {
  return leader_input_at((static_cast<double>(k) + 0.5) * tc);
}

loop::LoopConfig Scenario::loop_config(bool delay_aware, std::size_t history) const {
  loop::LoopConfig c;
  c.ekf = ekf_params();
  c.p0 = p0();
  c.controller = controller_config();
  c.delay_aware = delay_aware;
  c.history = loop::filter_history(delay_aware, history, lost_timeout, tc);
  // Decentralized these loops are the followers' own: the leader's host flies
  // active sensing from what their hosts publish (loop::RemoteOutlook).
  if (architecture != loop::Architecture::kDecentralized) c.active_sensing = active_sensing;
  c.leader_start = leader_initial_pose;
  return c;
}

std::vector<core::State> Scenario::initial_estimates() const {
  std::vector<core::State> s;
  for (const auto& f : followers) s.push_back(f.initial_estimate);
  return s;
}

core::EkfParams Scenario::ekf_params() const {
  core::EkfParams p;
  p.d = d;
  p.tc = tc;
  p.q = q_diag.asDiagonal();
  p.r = r_diag.asDiagonal();
  p.gate_nis = gate_nis;
  p.discretization = discretization;
  p.range_coordinates = range_coordinates;
  return p;
}

core::Pose Scenario::follower_initial_pose(std::size_t i) const {
  return core::follower_pose(leader_initial_pose, followers.at(i).initial, d);
}

namespace {
std::string vec(const Eigen::VectorXd& v) {
  std::ostringstream o;
  o << "(";
  for (Eigen::Index i = 0; i < v.size(); ++i) o << (i ? ", " : "") << v(i);
  return o.str() + ")";
}
std::string diag(const Eigen::VectorXd& v) { return "diag" + vec(v); }
std::string limit(double x, const char* unit) {
  if (!std::isfinite(x)) return "none";
  std::ostringstream o;
  o << x << " " << unit;
  return o.str();
}
std::string hold_text(const char* stream, const std::optional<double>& t) {
  std::ostringstream o;
  o << stream;
  if (t)
    o << " after " << *t << " s";
  else
    o << " off";
  return o.str();
}
}  // namespace

std::string describe(const Scenario& s, std::size_t max_followers) {
  std::ostringstream o;
  o << s.name << ": " << s.follower_count() << " follower(s), " << s.duration << " s at Tc = " << s.tc << " s ("
    << s.steps() << " steps), " << s.segments.size() << " leader tract(s)" << (s.loop ? " looped" : "")
    << (s.inject.empty() ? "" : ", link faults") << "\n";
  o << "  architecture: " << loop::to_string(s.architecture) << "; marker offset d = " << s.d
    << " m; law gains k1 = " << s.k1 << ", k2 = " << s.k2 << "\n";
  const core::Pose& l = s.leader_initial_pose;
  o << "  leader: starts at (x, y, theta) = (" << l.x << ", " << l.y << ", " << l.theta
    << "); tracts (v [m/s], omega [rad/s]) for [s]:";
  constexpr std::size_t kTracts = 8;
  for (std::size_t i = 0; i < s.segments.size() && i < kTracts; ++i)
    o << (i ? "," : "") << " (" << s.segments[i].v << ", " << s.segments[i].omega << ") for " << s.segments[i].duration;
  if (s.segments.size() > kTracts) o << ", and " << s.segments.size() - kTracts << " more";
  o << "\n";
  for (std::size_t i = 0; i < s.follower_count() && i < max_followers; ++i) {
    const FollowerSpec& f = s.followers[i];
    o << "  follower " << i + 1 << (f.name.empty() ? "" : " (" + f.name + ")") << ": s(0) = (rho, psi, beta) "
      << vec(f.initial) << ", desired (rho, psi) " << vec(f.desired) << ", estimated from " << vec(f.initial_estimate)
      << "\n";
  }
  if (s.follower_count() > max_followers)
    o << "  ... and " << s.follower_count() - max_followers << " more followers\n";
  o << "  filters: P(0|-1) = " << diag(s.p0_diag) << ", Q = " << diag(s.q_diag) << ", R = " << diag(s.r_diag)
    << "; prediction " << (s.discretization == core::Discretization::kExact ? "exact" : "Euler (the paper's)")
    << ", updates in "
    << (s.range_coordinates == core::RangeCoordinates::kInverseRange ? "1 / rho" : "rho (the paper's)")
    << "; innovation gate " << (s.gate_nis > 0 ? std::to_string(s.gate_nis) : std::string("none")) << "\n";
  o << "  cameras: view-angle noise variance psi, xi " << s.psi_noise_var << ", eta " << s.beta_noise_var
    << " rad^2; leader camera " << s.vision.leader_camera.width << "x" << s.vision.leader_camera.height
    << " px, principal point (" << s.vision.leader_camera.u0 << ", " << s.vision.leader_camera.v0 << "); followers' "
    << s.vision.follower_camera.width << "x" << s.vision.follower_camera.height << " px, principal point ("
    << s.vision.follower_camera.u0 << ", " << s.vision.follower_camera.v0 << ")\n";
  bool slip = false;
  for (std::size_t r = 0; r <= s.follower_count(); ++r) slip = slip || !s.velocity_noise_sd(r).isZero();
  o << "  plant: ";
  if (!slip) {
    o << "no wheel slip (the robots move as commanded)\n";
  } else {
    o << "wheel slip sd (v [m/s], omega [rad/s]) per period: leader " << vec(s.velocity_noise_sd(0));
    for (std::size_t j = 1; j <= s.follower_count() && j <= max_followers; ++j)
      o << ", follower " << j << " " << vec(s.velocity_noise_sd(j));
    o << (s.follower_count() > max_followers ? ", ..." : "") << "\n";
  }
  o << "  limits: v_max " << limit(s.v_max, "m/s") << ", omega_max " << limit(s.omega_max, "rad/s")
    << "; executor watchdog " << s.command_timeout << " s; a follower lost after " << s.lost_timeout << " s of silence";
  const bool decentralized = s.architecture == loop::Architecture::kDecentralized;
  if (decentralized || s.leader_input_timeout || s.leader_camera_timeout)
    o << "; holds " << (decentralized ? "" : "(decentralized runs only) ")
      << hold_text("leader input", s.leader_input_timeout) << ", "
      << hold_text("leader camera", s.leader_camera_timeout);
  o << "\n";
  o << "  link faults:";
  for (const auto& f : s.inject) o << " " << f;
  o << (s.inject.empty() ? " none" : "") << "\n";
  using Policy = loop::ActiveSensingConfig::Policy;
  o << "  active sensing: "
    << (s.active_sensing.policy == Policy::kWeave             ? "weave"
        : s.active_sensing.policy == Policy::kRecedingHorizon ? "receding horizon"
                                                              : "off")
    << "\n";
  return o.str();
}

Scenario parse_scenario(const std::string& text, const std::string& source) {
  pb::Scenario m;
  google::protobuf::TextFormat::Parser parser;
  Collector errors;
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text, &m))
    throw ScenarioError(source + ": " + (errors.first.empty() ? "parse error" : errors.first));
  Scenario s = convert(m, source);
  s.text = text;
  return s;
}

Scenario load_scenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ScenarioError(path + ": cannot open scenario file");
  std::ostringstream buf;
  buf << in.rdbuf();
  return parse_scenario(buf.str(), path);
}

Scenario load_scenario(const std::string& path, const std::string& architecture) {
  Scenario s = load_scenario(path);
  if (architecture.empty()) return s;
  const auto a = loop::parse_architecture(architecture);
  if (!a) throw ScenarioError("--architecture must be centralized or decentralized (got \"" + architecture + "\")");
  s.architecture = *a;
  if (auto e = check_architecture(s, {})) throw ScenarioError(path + ": --architecture " + architecture + ": " + *e);
  return s;
}

}  // namespace formation::scenario
