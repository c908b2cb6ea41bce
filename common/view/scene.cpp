#include "formation/view/scene.h"

#include <cmath>
#include <cstdio>

namespace formation::view {
namespace {

void stamp(std::int64_t ns, google::protobuf::Timestamp* t) {
  t->set_seconds(ns / 1000000000);
  t->set_nanos(static_cast<std::int32_t>(ns % 1000000000));
}

void yaw(double theta, ::foxglove::Quaternion* q) {
  q->set_x(0);
  q->set_y(0);
  q->set_z(std::sin(0.5 * theta));
  q->set_w(std::cos(0.5 * theta));
}

void place(double x, double y, double theta, ::foxglove::Pose* p) {
  p->mutable_position()->set_x(x);
  p->mutable_position()->set_y(y);
  p->mutable_position()->set_z(0);
  yaw(theta, p->mutable_orientation());
}

void colour(double r, double g, double b, double a, ::foxglove::Color* c) {
  c->set_r(r);
  c->set_g(g);
  c->set_b(b);
  c->set_a(a);
}

/// A line strip through at most kPathPoints of path (every stride-th, and the
/// newest): a scene goes to every subscriber 25 times a second.
void add_path(::foxglove::SceneEntity* e, const std::deque<Eigen::Vector2d>& path, double r, double g, double b,
              double a) {
  if (path.size() < 2) return;
  constexpr std::size_t kPathPoints = 100;
  auto* line = e->add_lines();
  line->set_type(::foxglove::LinePrimitive::LINE_STRIP);
  place(0, 0, 0, line->mutable_pose());
  line->set_thickness(0.01);
  const std::size_t stride = (path.size() + kPathPoints - 1) / kPathPoints;
  for (std::size_t i = (path.size() - 1) % stride; i < path.size(); i += stride) {
    auto* q = line->add_points();
    q->set_x(path[i].x());
    q->set_y(path[i].y());
    q->set_z(0);
  }
  colour(r, g, b, a, line->mutable_color());
}

::foxglove::SceneEntity* entity(::foxglove::SceneUpdate& u, const std::string& id, std::int64_t ns) {
  auto* e = u.add_entities();
  stamp(ns, e->mutable_timestamp());
  e->set_frame_id("world");
  e->set_id(id);
  return e;
}

}  // namespace

::foxglove::FrameTransforms transforms_of(const ViewModel& model, std::int64_t stamp_ns) {
  ::foxglove::FrameTransforms out;
  for (const auto& [id, r] : model.robots()) {
    auto* t = out.add_transforms();
    stamp(stamp_ns, t->mutable_timestamp());
    t->set_parent_frame_id("world");
    t->set_child_frame_id(robot_frame(id));
    t->mutable_translation()->set_x(r.pose.x);
    t->mutable_translation()->set_y(r.pose.y);
    t->mutable_translation()->set_z(0);
    yaw(r.pose.theta, t->mutable_rotation());
  }
  return out;
}

::foxglove::SceneUpdate scene_update(const ViewModel& model, std::int64_t stamp_ns) {
  ::foxglove::SceneUpdate u;
  scene_update(model, stamp_ns, &u);
  return u;
}

void scene_update(const ViewModel& model, std::int64_t stamp_ns, ::foxglove::SceneUpdate* out) {
  // Cleared, not made anew: a message's repeated fields keep their elements for
  // reuse, so a scene a frame costs no allocation once the first is built.
  out->Clear();
  ::foxglove::SceneUpdate& u = *out;
  for (const auto& [id, r] : model.robots()) {
    auto* e = entity(u, robot_frame(id), stamp_ns);
    const bool leader = id == 0;
    auto* body = e->add_cubes();
    place(r.pose.x, r.pose.y, r.pose.theta, body->mutable_pose());
    body->mutable_size()->set_x(0.16);
    body->mutable_size()->set_y(0.12);
    body->mutable_size()->set_z(0.06);
    colour(leader ? 0.12 : 0.45, leader ? 0.47 : 0.45, leader ? 0.71 : 0.45, 1.0, body->mutable_color());
    auto* heading = e->add_arrows();
    place(r.pose.x, r.pose.y, r.pose.theta, heading->mutable_pose());
    heading->set_shaft_length(0.12);
    heading->set_shaft_diameter(0.015);
    heading->set_head_length(0.05);
    heading->set_head_diameter(0.04);
    colour(0.1, 0.1, 0.1, 1.0, heading->mutable_color());
    add_path(e, model.trail(id), 0.5, 0.5, 0.5, 0.6);
  }
  // Active sensing: the leader's planned path (dashed blue in the page) and
  // whether it is exciting now.
  if (const auto& li = model.leader_input(); li && li->active) {
    auto* e = entity(u, "planned", stamp_ns);
    add_path(e, model.planned_trail(), 0.12, 0.47, 0.71, 0.5);
    auto* text = e->add_texts();
    place(li->planned_pose.x, li->planned_pose.y - 0.15, 0, text->mutable_pose());
    text->set_billboard(true);
    text->set_font_size(12);
    text->set_scale_invariant(true);
    colour(0.12, 0.47, 0.71, 1.0, text->mutable_color());
    char label[96];
    std::snprintf(label, sizeof label, "active sensing %s, excitation %+.2f rad/s, cross-track %+.3f m",
                  li->excitation_on ? "ON" : "off", li->omega - li->planned_omega, li->cross_track);
    text->set_text(label);
  }
  for (const auto& [f, est] : model.estimates()) {
    auto* e = entity(u, "estimate" + std::to_string(f), stamp_ns);
    // Green: observable; amber: range unobservable (det J near 0); red: lost or held (stopped).
    const bool stopped = est.lost || est.held;
    const double r = stopped ? 0.85 : est.observable ? 0.15 : 0.95;
    const double g = stopped ? 0.15 : est.observable ? 0.65 : 0.6;
    const double b = stopped ? 0.15 : est.observable ? 0.25 : 0.1;
    if (est.ellipse) {
      auto* line = e->add_lines();
      line->set_type(::foxglove::LinePrimitive::LINE_LOOP);
      place(est.ellipse->centre.x(), est.ellipse->centre.y(), est.ellipse->angle, line->mutable_pose());
      line->set_thickness(0.008);
      constexpr int kPoints = 48;
      for (int i = 0; i < kPoints; ++i) {
        const double a = 2 * M_PI * i / kPoints;
        auto* q = line->add_points();
        q->set_x(est.ellipse->a * std::cos(a));
        q->set_y(est.ellipse->b * std::sin(a));
        q->set_z(0);
      }
      colour(r, g, b, 1.0, line->mutable_color());
      auto* dot = e->add_spheres();
      place(est.ellipse->centre.x(), est.ellipse->centre.y(), 0, dot->mutable_pose());
      dot->mutable_size()->set_x(0.04);
      dot->mutable_size()->set_y(0.04);
      dot->mutable_size()->set_z(0.04);
      colour(r, g, b, 1.0, dot->mutable_color());
    }
    if (est.slot) {
      auto* slot = e->add_spheres();
      place(est.slot->x(), est.slot->y(), 0, slot->mutable_pose());
      slot->mutable_size()->set_x(0.06);
      slot->mutable_size()->set_y(0.06);
      slot->mutable_size()->set_z(0.005);
      colour(0.2, 0.4, 0.9, 0.35, slot->mutable_color());
    }
    if (est.placed) {
      auto* text = e->add_texts();
      place(est.placed->marker.x(), est.placed->marker.y() + 0.12, 0, text->mutable_pose());
      text->set_billboard(true);
      text->set_font_size(12);
      text->set_scale_invariant(true);
      colour(r, g, b, 1.0, text->mutable_color());
      char label[96];
      std::snprintf(label, sizeof label, "F%u rho %.3f m%s", f, est.rho,
                    est.lost         ? " LOST"
                    : est.held       ? " HELD"
                    : est.observable ? ""
                                     : " unobservable");
      text->set_text(label);
    }
  }
}

}  // namespace formation::view
