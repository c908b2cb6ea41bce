#include "live_health.h"

#include <cstdio>
#include <mutex>
#include <vector>

#ifdef FORMATION_HAS_TRANSPORT
#include "formation/transport/transport.h"
#endif
#include "formation/runtime/runtime.h"

namespace formation::cli {

LiveRates live_rates(const HealthSnapshots& before, const HealthSnapshots& now, double tc) {
  LiveRates r;
  for (const auto& [name, n] : now) {
    auto b = before.find(name);
    if (b == before.end() || n.sim_time - b->second.sim_time < tc) continue;
    const double steps = (n.sim_time - b->second.sim_time) / tc;
    auto delta = [&](std::uint64_t HealthSnapshot::*f) {
      // A restarted process counts from 0 again: its count since then.
      return n.*f >= b->second.*f ? static_cast<double>(n.*f - b->second.*f) : static_cast<double>(n.*f);
    };
    if (name.rfind("estimator", 0) == 0) {
      const double missed = delta(&HealthSnapshot::missed) / steps;
      if (!r.estimator_missed || missed > *r.estimator_missed) {
        r.estimator_missed = missed;
        r.worst_estimator = name;
      }
    } else if (name.rfind("vision", 0) == 0) {
      const double f = delta(&HealthSnapshot::published) / steps;
      if (!r.frames || f < *r.frames) {
        r.frames = f;
        r.lowest_camera = name;
      }
    } else if (name.rfind("executor", 0) == 0) {
      const double bad = (delta(&HealthSnapshot::rejected) + delta(&HealthSnapshot::missed)) / steps;
      if (!r.commands_bad || bad > *r.commands_bad) {
        r.commands_bad = bad;
        r.worst_executor = name;
      }
    }
  }
  return r;
}

std::string to_string(const LiveRates& r) {
  std::vector<std::string> parts;
  char b[160];
  if (r.estimator_missed) {
    if (r.worst_estimator == "estimator")
      std::snprintf(b, sizeof b, "estimator missed %.1f %%", 100.0 * *r.estimator_missed);
    else
      std::snprintf(b, sizeof b, "estimators missed up to %.1f %% (%s)", 100.0 * *r.estimator_missed,
                    r.worst_estimator.c_str());
    parts.push_back(b);
  }
  if (r.frames) {
    std::snprintf(b, sizeof b, "frames %.1f %% (lowest %s)", 100.0 * *r.frames, r.lowest_camera.c_str());
    parts.push_back(b);
  }
  if (r.commands_bad) {
    std::snprintf(b, sizeof b, "commands refused or late %.1f %% (%s)", 100.0 * *r.commands_bad,
                  r.worst_executor.c_str());
    parts.push_back(b);
  }
  if (parts.empty()) return "no heartbeats yet";
  std::string s;
  for (const auto& p : parts) s += (s.empty() ? "" : ", ") + p;
  return s;
}

#ifdef FORMATION_HAS_TRANSPORT
struct LiveHealth::Impl {
  mutable std::mutex mutex;
  HealthSnapshots newest;
  std::unique_ptr<transport::Participant> participant;
  std::vector<std::unique_ptr<transport::Reader<msg::Health>>> readers;
};

LiveHealth::LiveHealth(const Options& o) : impl_(std::make_unique<Impl>()), not_read_(o.not_read) {
  if (!not_read_.empty()) return;
  transport::ParticipantConfig c;
  try {
    c = transport::tool_participant_config(o.domain, "formation-run", o.run, o.udp_only, o.security);
  } catch (const std::invalid_argument&) {
    return;  // e.g. no tool identity: no live view
  }
  c.discovery_server = o.discovery_server;
  c.interfaces = o.interfaces;
  try {
    impl_->participant = std::make_unique<transport::Participant>(c);
    using transport::Role;
    std::vector<std::string> topics = {transport::topics::health(Role::kEstimator, 0)};
    for (std::uint32_t j = 0; j <= o.followers; ++j) {
      topics.push_back(transport::topics::health(Role::kVision, j));
      topics.push_back(transport::topics::health(Role::kExecutor, j));
    }
    for (const auto& t : topics)
      impl_->readers.push_back(std::make_unique<transport::Reader<msg::Health>>(
          *impl_->participant, t, transport::QosKind::kState,
          [impl = impl_.get(), t](const msg::Health& h) {
            // Only its own topic's process (a claim on another's is not its counters).
            if (t != runtime::health_topic(h.node())) return;
            std::lock_guard<std::mutex> lock(impl->mutex);
            impl->newest[runtime::node_name(h.node())] = {h.header().sim_time(), h.published(), h.rejected(), h.missed_deadlines()};
          },
          1));
  } catch (const transport::TransportError&) {
    impl_->readers.clear();
    impl_->participant.reset();  // no live view; the run goes on
  }
}
#else
struct LiveHealth::Impl {
  HealthSnapshots newest;
};
LiveHealth::LiveHealth(const Options& o) : impl_(std::make_unique<Impl>()), not_read_(o.not_read) {}
#endif

LiveHealth::~LiveHealth() = default;

HealthSnapshots LiveHealth::snapshots() const {
#ifdef FORMATION_HAS_TRANSPORT
  std::lock_guard<std::mutex> lock(impl_->mutex);
#endif
  return impl_->newest;
}

}  // namespace formation::cli
