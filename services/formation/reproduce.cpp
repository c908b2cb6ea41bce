#include "reproduce.h"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "formation/core/angles.h"
#include "formation/core/nees.h"

namespace formation::cli {
namespace {

constexpr double kEps = 1e-9;  // t = k Tc is not exact: a window's ends take the step at them

std::string format(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
std::string format(const char* fmt, ...) {
  char buf[512];
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  return buf;
}

/// In (a, b], or [a, b] with closed.
bool in_window(double t, double a, double b, bool closed = false) {
  return (closed ? t >= a - kEps : t > a + kEps) && t <= b + kEps;
}

template <class F>
double mean_over(const std::vector<sim::StepRow>& rows, double a, double b, bool closed, F f) {
  double sum = 0.0;
  std::size_t n = 0;
  for (const auto& r : rows)
    if (in_window(r.t, a, b, closed)) {
      sum += f(r);
      ++n;
    }
  return n ? sum / n : std::nan("");
}

template <class F>
double median_over(const std::vector<sim::StepRow>& rows, double a, double b, bool closed, F f) {
  std::vector<double> v;
  for (const auto& r : rows)
    if (in_window(r.t, a, b, closed)) v.push_back(f(r));
  return v.empty() ? std::nan("") : sim::median(std::move(v));
}

double formation_error(const sim::StepRow& r) { return std::abs(r.truth(0) - r.desired(0)); }
double estimate_error(const sim::StepRow& r) { return std::abs(r.truth(0) - r.estimate(0)); }
double tracking_error(const sim::StepRow& r) { return std::abs(r.desired(0) - r.estimate(0)); }
double det_abs(const sim::StepRow& r) { return std::abs(r.det_j); }

/// Per step: the mean over trials and followers of f.
template <class F>
std::vector<double> per_step_mean(const std::vector<sim::StepRow>& rows, std::size_t steps, F f) {
  std::vector<double> sum(steps, 0.0);
  std::vector<std::size_t> n(steps, 0);
  for (const auto& r : rows)
    if (r.step < steps) {
      sum[r.step] += f(r);
      ++n[r.step];
    }
  for (std::size_t k = 0; k < steps; ++k) sum[k] = n[k] ? sum[k] / n[k] : std::nan("");
  return sum;
}

/// det(Jbar) near zero where the range is unobservable: its median |det J|
/// there at most 0.1x where the leader turns.
Claim det_j_claim(std::string id, std::string paper, const std::string& flat_name, double flat,
                  const std::string& turning_name, double turning) {
  return {std::move(id), std::move(paper),
          "median |det J| on " + flat_name + " at most 0.1x its median on " + turning_name,
          format("median |det J| %.4f on %s against %.4f on %s (%.3fx)", flat, flat_name.c_str(), turning,
                 turning_name.c_str(), flat / turning),
          flat <= 0.1 * turning};
}

}  // namespace

std::vector<Claim> judge_simulation(const std::vector<sim::StepRow>& rows, int trials, const scenario::Scenario& sc) {
  std::vector<Claim> out;
  const sim::Summary s = sim::summarize(rows, trials, sc.follower_count());
  out.push_back({"V-A.1", "Fig. 4(b): \"here, r1 = 4.38, r2 = 7.87, and N = 15\" (the NEES's 95 % bounds)",
                 "N = 15 trials and the chi-square band of N x 6 dof, divided by N, is [4.38, 7.87] to the paper's two "
                 "decimals (within 0.01: the paper truncates or rounds)",
                 format("N = %d: band [%.3f, %.3f]", trials, s.band.lo, s.band.hi),
                 trials == 15 && std::abs(s.band.lo - 4.38) <= 0.01 && std::abs(s.band.hi - 7.87) <= 0.01});
  out.push_back(
      {"V-A.2", "\"the NEES tends to leave the 95% bounds exactly in correspondence of the rectilinear tracts\"",
       "curved tracts: at least 80 % of steps' trial-mean NEES in band; straight tracts: the fraction above "
       "the band at least 3x the curved tracts'",
       format("curved: %.1f %% in band, %.1f %% above; straight: %.1f %% above%s", 100 * s.curved.nees_in_band_fraction,
              100 * s.curved.nees_above_band_fraction, 100 * s.straight.nees_above_band_fraction,
              s.curved.nees_above_band_fraction > 0
                  ? format(" (%.1fx)", s.straight.nees_above_band_fraction / s.curved.nees_above_band_fraction).c_str()
                  : ""),
       s.curved.nees_in_band_fraction >= 0.8 &&
           s.straight.nees_above_band_fraction >= 3.0 * s.curved.nees_above_band_fraction});
  out.push_back(det_j_claim("V-A.3",
                            "Fig. 4(c): \"det(J) is near zero exactly along the straight tracts\", \"observable along "
                            "the curvilinear tracts, i.e., where det(J) != 0\"",
                            "straight tracts", s.straight.det_j_median_abs, "curved tracts",
                            s.curved.det_j_median_abs));
  const double curve_ref = mean_over(rows, 10.0, 14.0, false, formation_error);
  {
    const double straight = mean_over(rows, 14.0, 20.0, false, formation_error);
    out.push_back(
        {"V-A.4",
         "Fig. 4(a): \"the followers miss the formation exactly along the rectilinear tracts (e.g., in t in (14, "
         "20])\"",
         "mean |rho - rho_des| over t in (14, 20] at least 3x its mean over the curved tract before it, t in (10, 14]",
         format("%.2f mm on (14, 20] against %.2f mm on (10, 14] (%.1fx)", 1e3 * straight, 1e3 * curve_ref,
                straight / curve_ref),
         straight >= 3.0 * curve_ref});
  }
  {
    const std::vector<double> e = per_step_mean(rows, sc.steps(), formation_error);
    double back = std::nan("");
    for (std::size_t k = 0; k < e.size(); ++k) {
      const double t = static_cast<double>(k) * sc.tc;
      if (!in_window(t, 20.0, 28.0)) continue;
      if (e[k] < 2.0 * curve_ref) {
        if (std::isnan(back)) back = t;
      } else {
        back = std::nan("");  // left again: recovered only once it stays
      }
    }
    out.push_back({"V-A.5",
                   "\"when the leader switches from the rectilinear to the curvilinear tracts (e.g., in t in (20, 28]) "
                   "... the desired formation is, in fact, recovered soon after\"",
                   "the per-step mean (trials, followers) of |rho - rho_des| is back below 2x its (10, 14] mean within "
                   "4 s of the switch at t = 20 s, and stays there to t = 28 s",
                   std::isnan(back) ? format("not back below %.2f mm by t = 28 s", 2e3 * curve_ref)
                                    : format("back below %.2f mm at t = %.2f s (%.2f s after the switch)",
                                             2e3 * curve_ref, back, back - 20.0),
                   !std::isnan(back) && back - 20.0 <= 4.0});
  }
  {
    const double end = sc.duration;
    const double rho = mean_over(rows, end - 2.0, end, false, formation_error);
    const double psi = mean_over(rows, end - 2.0, end, false, [](const sim::StepRow& r) {
      return std::abs(core::wrap_angle(r.truth(1) - r.desired(1)));
    });
    out.push_back(
        {"V-A.6", "the formation is achieved (Fig. 4(a): the followers at their desired places on the last curve)",
         "over the last 2 s (a curved tract), mean |rho - rho_des| at most 10 mm and mean |psi - psi_des| at most 0.05 "
         "rad",
         format("over (%.0f, %.0f]: %.2f mm, %.4f rad", end - 2.0, end, 1e3 * rho, psi), rho <= 0.010 && psi <= 0.05});
  }
  return out;
}

std::vector<Claim> judge_experiment(const std::vector<sim::StepRow>& rows) {
  std::vector<Claim> out;
  const double est_curve = mean_over(rows, 30.0, 55.0, true, estimate_error);
  const double trk_curve = mean_over(rows, 30.0, 55.0, true, tracking_error);
  const double est_line = mean_over(rows, 55.0, 70.0, false, estimate_error);
  const double trk_line = mean_over(rows, 55.0, 70.0, false, tracking_error);
  out.push_back({"V-B.1",
                 "Fig. 7(a-b): \"the estimation and tracking errors ... decrease and remain close to zero "
                 "approximately in t in [20, 55], corresponding to the circular tract\"",
                 "over t in [30, 55] (the circular tract once the errors have decreased), mean |rho - rho_hat| and "
                 "mean |rho_des - rho_hat| each at most 10 mm (2 % of rho_des)",
                 format("|rho - rho_hat| %.2f mm, |rho_des - rho_hat| %.2f mm", 1e3 * est_curve, 1e3 * trk_curve),
                 est_curve <= 0.010 && trk_curve <= 0.010});
  out.push_back({"V-B.2",
                 "\"both the tracking and estimation errors increase (e.g., for t in (55, 70]), that is, when the "
                 "leader moves along the rectilinear tracts\"",
                 "over t in (55, 70], mean |rho - rho_hat| and mean |rho_des - rho_hat| each at least 2x their means "
                 "over [30, 55]",
                 format("|rho - rho_hat| %.2f mm (%.1fx), |rho_des - rho_hat| %.2f mm (%.1fx)", 1e3 * est_line,
                        est_line / est_curve, 1e3 * trk_line, trk_line / trk_curve),
                 est_line >= 2.0 * est_curve && trk_line >= 2.0 * trk_curve});
  out.push_back(det_j_claim("V-B.3",
                            "Fig. 7(c): \"The value of det(J) ... is close to zero approximately at the same time "
                            "instants\" (t in (55, 70])",
                            "t in (55, 70]", median_over(rows, 55.0, 70.0, false, det_abs), "t in [30, 55]",
                            median_over(rows, 30.0, 55.0, true, det_abs)));
  {
    const double e = mean_over(rows, 50.0, 55.0, false, formation_error);
    out.push_back({"V-B.4", "the formation is achieved on the circular tract (Fig. 6(b-e), Fig. 7(b))",
                   "over t in (50, 55], mean |rho - rho_des| at most 10 mm", format("%.2f mm", 1e3 * e), e <= 0.010});
  }
  return out;
}

void write_report(const std::string& dir, const std::vector<Claim>& claims, const std::string& meta_json) {
  const std::size_t held =
      static_cast<std::size_t>(std::count_if(claims.begin(), claims.end(), [](const Claim& c) { return c.held; }));
  nlohmann::json j;
  j["meta"] = nlohmann::json::parse(meta_json);
  j["held"] = held;
  j["claims"] = nlohmann::json::array();
  for (const auto& c : claims)
    j["claims"].push_back(
        {{"id", c.id}, {"paper", c.paper}, {"criterion", c.criterion}, {"measured", c.measured}, {"held", c.held}});
  {
    std::ofstream f(dir + "/report.json");
    if (!f) throw std::runtime_error(dir + "/report.json: cannot open for writing");
    f << j.dump(2) << "\n";
    if (!f) throw std::runtime_error(dir + "/report.json: write failed");
  }
  std::ofstream f(dir + "/report.md");
  if (!f) throw std::runtime_error(dir + "/report.md: cannot open for writing");
  f << "# Mariottini et al. (T-RO 2009), Sections V-A and V-B: claim by claim\n\n";
  f << "Run: `" << j["meta"].value("command", std::string("formation reproduce")) << "`. Criteria were fixed before "
    << "looking at any result. " << held << " of " << claims.size() << " claims held.\n\n";
  f << "| # | the paper | criterion | measured | held |\n| --- | --- | --- | --- | --- |\n";
  auto cell = [](std::string s) {
    for (std::size_t p = 0; (p = s.find('|', p)) != std::string::npos; p += 2) s.replace(p, 1, "\\|");
    return s;
  };
  for (const auto& c : claims)
    f << "| " << c.id << " | " << cell(c.paper) << " | " << cell(c.criterion) << " | " << cell(c.measured) << " | "
      << (c.held ? "held" : "**not held**") << " |\n";
  if (!f) throw std::runtime_error(dir + "/report.md: write failed");
}

}  // namespace formation::cli
