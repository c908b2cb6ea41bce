#include "formation/netem/netem.h"

#include "formation/core/keyed_noise.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace formation::netem {
namespace {

const char* const kLinks[] = {"pose",         "obs",      "xi",       "eta",    "cmd",
                              "leader_input", "estimate", "setpoint", "health", "executor"};

[[noreturn]] void fail(const std::string& spec, const std::string& what) {
  throw std::invalid_argument("--inject " + spec + ": " + what);
}

/// "80ms", "0.08s", "500us" -> seconds; a number without a unit is refused
/// (80 read as seconds once made a run "succeed" with 80 s of delay).
double parse_time(const std::string& spec, const std::string& key, const std::string& v) {
  std::size_t used = 0;
  double x = 0.0;
  try {
    x = std::stod(v, &used);
  } catch (const std::exception&) {
    fail(spec, key + " must be a time such as 80ms or 0.08s (got " + v + ")");
  }
  const std::string unit = v.substr(used);
  if (unit.empty())
    fail(spec, key + "=" + v + " has no unit: give s, ms or us (e.g. " + key + "=80ms or " + key + "=0.08s)");
  if (unit == "s") return x;
  if (unit == "ms") return x * 1e-3;
  if (unit == "us") return x * 1e-6;
  fail(spec, key + " has an unknown unit " + unit + " (use s, ms or us)");
}

std::string format_time(double s) {
  std::ostringstream o;
  o << s * 1e3 << "ms";
  return o.str();
}

}  // namespace

bool LinkFault::applies(const std::string& name, std::uint32_t robot_id) const {
  if (robot && *robot != robot_id) return false;
  if (link == name) return true;
  // obs covers both kinds of camera; xi is the leader's, eta the followers'.
  return name == "obs" && ((link == "xi" && robot_id == 0) || (link == "eta" && robot_id != 0));
}

std::optional<std::string> LinkFault::validate() const {
  if (std::find(std::begin(kLinks), std::end(kLinks), link) == std::end(kLinks))
    return "unknown link " + link + " (pose, obs, xi, eta, cmd, leader_input, estimate, setpoint, health, executor)";
  if (!(delay >= 0.0) || !std::isfinite(delay)) return "delay must be >= 0 (got " + std::to_string(delay) + " s)";
  if (!(jitter >= 0.0) || !std::isfinite(jitter)) return "jitter must be >= 0 (got " + std::to_string(jitter) + " s)";
  if (!(drop >= 0.0 && drop <= 1.0)) return "drop must be in [0, 1] (got " + std::to_string(drop) + ")";
  if (!(from >= 0.0) || !std::isfinite(from)) return "from must be a time >= 0 (got " + std::to_string(from) + " s)";
  if (!(until > from)) return "until must be after from (got from " + std::to_string(from) + " s, until " + std::to_string(until) + " s)";
  if (link == "xi" && robot && *robot != 0) return "xi is the leader's camera: robot must be 0";
  if (link == "eta" && robot && *robot == 0) return "eta is a follower's camera: follower must be >= 1";
  if (link == "executor") {
    // Not a link but the process at its end: down for [from, until), as a kill and a restart.
    if (!robot) return "executor names one robot's executor: robot=0 (the leader's) or follower=N";
    if (drop != 1.0 || delay != 0.0 || jitter != 0.0 || reorder)
      return "executor takes a robot's executor down: drop=1 with from/until, no delay, jitter or reorder";
  }
  return std::nullopt;
}

std::string LinkFault::to_string() const {
  std::string s = link;
  if (robot) s += ":robot=" + std::to_string(*robot);
  s += ":delay=" + format_time(delay) + ":jitter=" + format_time(jitter);
  s += std::string(":dist=") + (dist == Jitter::kUniform ? "uniform" : dist == Jitter::kNormal ? "normal" : "exponential");
  std::ostringstream p;
  p << drop;
  s += ":drop=" + p.str();
  if (reorder) s += ":reorder";
  if (from > 0.0) s += ":from=" + format_time(from);
  if (std::isfinite(until)) s += ":until=" + format_time(until);
  return s;
}

LinkFault parse_link_fault(const std::string& spec) {
  LinkFault f;
  std::stringstream in(spec);
  std::string part;
  bool first = true;
  while (std::getline(in, part, ':')) {
    if (first) {
      f.link = part;
      first = false;
      continue;
    }
    const auto eq = part.find('=');
    const std::string key = part.substr(0, eq), value = eq == std::string::npos ? "" : part.substr(eq + 1);
    if (key == "reorder" && eq == std::string::npos) {
      f.reorder = true;
    } else if (eq == std::string::npos || value.empty()) {
      fail(spec, "field " + part + " must be key=value");
    } else if (key == "robot" || key == "follower") {
      try {
        const long r = std::stol(value);
        if (r < 0 || (key == "follower" && r < 1)) throw std::out_of_range(value);
        f.robot = static_cast<std::uint32_t>(r);
      } catch (const std::exception&) {
        fail(spec, key + " must be a robot id (" + (key == "follower" ? ">= 1" : ">= 0") + ", got " + value + ")");
      }
    } else if (key == "delay") {
      f.delay = parse_time(spec, key, value);
    } else if (key == "jitter") {
      f.jitter = parse_time(spec, key, value);
    } else if (key == "from") {
      f.from = parse_time(spec, key, value);
    } else if (key == "until") {
      f.until = parse_time(spec, key, value);
    } else if (key == "drop") {
      try {
        f.drop = std::stod(value);
      } catch (const std::exception&) {
        fail(spec, "drop must be a probability (got " + value + ")");
      }
    } else if (key == "dist") {
      if (value == "uniform") f.dist = Jitter::kUniform;
      else if (value == "normal") f.dist = Jitter::kNormal;
      else if (value == "exponential") f.dist = Jitter::kExponential;
      else fail(spec, "dist must be uniform, normal or exponential (got " + value + ")");
    } else {
      fail(spec, "unknown field " + key + " (robot, follower, delay, jitter, dist, drop, reorder, from, until)");
    }
  }
  if (f.link.empty()) fail(spec, "must start with a link name");
  if (auto e = f.validate()) fail(spec, *e);
  return f;
}

void check_links(const std::vector<LinkFault>& faults, const std::vector<std::string>& known, const char* who) {
  for (const auto& f : faults) {
    const bool ok = std::find(known.begin(), known.end(), f.link) != known.end();
    if (!ok) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw std::invalid_argument(std::string("--inject ") + f.to_string() + ": " + who + " models the links " +
                                  list + " (got " + f.link + ")");
    }
  }
}

LinkModel::LinkModel(const LinkFault& fault, std::uint64_t seed, std::uint32_t robot, std::uint32_t trial)
    : fault_(fault), seed_(seed), robot_(robot), trial_(trial), link_id_(0x811C9DC5u) {
  for (const char c : fault_.link) link_id_ = (link_id_ ^ static_cast<unsigned char>(c)) * 0x01000193u;  // FNV-1a
}

std::optional<double> LinkModel::deliver_time(double t) {
  if (t < fault_.from || t >= fault_.until) {
    // Outside the fault's window the link is perfect (in order: never before one sent earlier).
    ++sent_;
    const double at = std::max(t, last_delivery_);
    last_delivery_ = at;
    return at;
  }
  core::NoiseKey key;
  key.seed = seed_;
  key.trial = trial_;
  key.robot = robot_;
  key.step = sent_++;
  key.index = link_id_;
  key.stream = core::NoiseStream::kLinkDrop;
  if (fault_.drop > 0.0 && core::keyed_uniform(key) < fault_.drop) {
    ++dropped_;
    return std::nullopt;
  }
  key.stream = core::NoiseStream::kLinkDelay;
  double extra = 0.0;
  if (fault_.jitter > 0.0) {
    switch (fault_.dist) {
      case Jitter::kUniform: extra = fault_.jitter * (2.0 * core::keyed_uniform(key) - 1.0); break;
      case Jitter::kNormal: extra = fault_.jitter * core::keyed_normal(key); break;
      case Jitter::kExponential: extra = -fault_.jitter * std::log(core::keyed_uniform(key)); break;
    }
  }
  double at = t + std::max(0.0, fault_.delay + extra);
  if (!fault_.reorder) at = std::max(at, last_delivery_);  // FIFO: never overtake
  last_delivery_ = std::max(last_delivery_, at);
  return at;
}

double nominal_delay(const LinkFault* f) {
  if (!f) return 0.0;
  return f->delay + (f->dist == Jitter::kExponential ? f->jitter : 0.0);
}

const LinkFault* find_fault(const std::vector<LinkFault>& faults, const std::string& link, std::uint32_t robot) {
  for (const auto& f : faults)
    if (f.applies(link, robot)) return &f;
  return nullptr;
}

bool executor_down(const std::vector<LinkFault>& faults, std::uint32_t robot, double t) {
  for (const auto& f : faults)
    if (f.applies("executor", robot) && t >= f.from && t < f.until) return true;
  return false;
}

ExecutorPhase executor_phase(const std::vector<LinkFault>& faults, std::uint32_t robot, std::size_t k, double tc) {
  if (executor_down(faults, robot, static_cast<double>(k) * tc)) return ExecutorPhase::kDown;
  return k > 0 && executor_down(faults, robot, static_cast<double>(k - 1) * tc) ? ExecutorPhase::kBack
                                                                                : ExecutorPhase::kUp;
}

}  // namespace formation::netem
