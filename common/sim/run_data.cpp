#include "formation/sim/run_data.h"

#include <algorithm>
#include <cassert>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace formation::sim {

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  if (v.size() % 2 == 1) return *mid;
  const double hi = *mid;
  return 0.5 * (hi + *std::max_element(v.begin(), mid));
}

namespace {

nlohmann::json phase_json(const PhaseStats& p) {
  return {{"steps", p.steps},
          {"nees_in_band_fraction", p.nees_in_band_fraction},
          {"nees_above_band_fraction", p.nees_above_band_fraction},
          {"det_j_median_abs", p.det_j_median_abs},
          {"rho_error_mean_abs", p.rho_error_mean_abs},
          {"rho_estimate_error_mean_abs", p.rho_estimate_error_mean_abs}};
}

}  // namespace

Summarizer::Summarizer(int trials, std::size_t followers, std::size_t steps)
    : trials_(trials),
      followers_(followers),
      nees_sum_(steps, 0.0),
      straight_(steps, 0),
      seen_(steps, 0),
      nees_missing_(steps, 0) {
  assert(trials >= 1 && followers >= 1);
  // Room for every row in either phase: what a phase does not use is never touched.
  for (Phase& p : phase_) p.det_abs.reserve(static_cast<std::size_t>(trials) * followers * steps);
}

void Summarizer::add(const StepRow* begin, const StepRow* end) {
  for (const StepRow* r = begin; r != end; ++r) {
    assert(r->step < seen_.size());
    if (std::isnan(r->nees)) nees_missing_[r->step] = 1;
    else nees_sum_[r->step] += r->nees;
    straight_[r->step] = r->omega_l == 0.0;
    seen_[r->step] = 1;
    Phase& a = phase_[r->omega_l == 0.0 ? 0 : 1];
    a.det_abs.push_back(std::abs(r->det_j));
    a.rho_err += std::abs(r->truth(0) - r->desired(0));
    a.rho_est_err += std::abs(r->estimate(0) - r->truth(0));
    ++a.rows;
  }
  rows_ += static_cast<std::size_t>(end - begin);
}

Summary Summarizer::finish() const {
  Summary s;
  s.trials = trials_;
  s.followers = followers_;
  s.follower_steps = rows_;
  s.band = core::nees_band(trials_, static_cast<int>(3 * followers_));
  const std::size_t steps = seen_.size();
  s.mean_nees.assign(steps, 0.0);
  std::size_t phase_steps[2] = {0, 0}, in_band[2] = {0, 0}, above_band[2] = {0, 0};
  for (std::size_t k = 0; k < steps; ++k) {
    if (!seen_[k]) continue;
    const int ph = straight_[k] ? 0 : 1;
    ++phase_steps[ph];
    if (nees_missing_[k]) {
      s.mean_nees[k] = std::numeric_limits<double>::quiet_NaN();  // without the truth, no NEES
      continue;
    }
    s.mean_nees[k] = nees_sum_[k] / trials_;
    in_band[ph] += s.band.contains(s.mean_nees[k]);
    above_band[ph] += s.mean_nees[k] > s.band.hi;
  }
  for (int ph = 0; ph < 2; ++ph) {
    PhaseStats& p = ph == 0 ? s.straight : s.curved;
    const Phase& a = phase_[ph];
    const std::size_t n = phase_steps[ph];
    p.steps = n;
    p.nees_in_band_fraction = n ? static_cast<double>(in_band[ph]) / n : 0.0;
    p.nees_above_band_fraction = n ? static_cast<double>(above_band[ph]) / n : 0.0;
    p.det_j_median_abs = median(a.det_abs);
    p.rho_error_mean_abs = a.rows ? a.rho_err / a.rows : 0.0;
    p.rho_estimate_error_mean_abs = a.rows ? a.rho_est_err / a.rows : 0.0;
  }
  return s;
}

Summary summarize(const std::vector<StepRow>& rows, int trials, std::size_t followers) {
  std::size_t steps = 0;
  for (const StepRow& r : rows) steps = std::max(steps, r.step + 1);
  Summarizer s(std::max(trials, 1), std::max<std::size_t>(followers, 1), steps);
  s.add(rows.data(), rows.data() + rows.size());
  return s.finish();
}

namespace {
/// Appends v to a row buffer: fixed with `digits` decimals, or general with
/// `digits` significant ones; nothing for a value that does not exist (NaN).
char* put(char* p, char* end, double v, std::chars_format fmt, int digits) {
  if (std::isnan(v)) return p;
  return std::to_chars(p, end, v, fmt, digits).ptr;
}

/// `decimals` (0-6) fixed decimals through an integer: v x 10^decimals
/// rounded half away from zero, then integer digits, which costs a fifth of
/// std::to_chars' fixed-precision path (Ryu printf) on every one of the 16
/// fixed columns. It can differ from the correctly rounded decimal only in
/// the last digit, when v x 10^decimals lies within rounding of a half.
/// Magnitudes beyond 2^53 / 10^decimals take the exact path.
char* put_fixed(char* p, char* end, double v, int decimals) {
  if (std::isnan(v)) return p;
  static constexpr double kScale[] = {1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6};
  static constexpr long long kPow[] = {1, 10, 100, 1000, 10000, 100000, 1000000};
  const double scaled = v * kScale[decimals];
  if (!(std::abs(scaled) < 9.0e15)) return std::to_chars(p, end, v, std::chars_format::fixed, decimals).ptr;
  long long n = static_cast<long long>(scaled + (scaled < 0.0 ? -0.5 : 0.5));
  if (n < 0) {
    *p++ = '-';
    n = -n;
  }
  p = std::to_chars(p, end, n / kPow[decimals]).ptr;
  if (decimals == 0) return p;
  *p++ = '.';
  char frac[8];
  const char* f_end = std::to_chars(frac, frac + sizeof frac, n % kPow[decimals]).ptr;
  for (auto pad = decimals - (f_end - frac); pad > 0; --pad) *p++ = '0';
  for (const char* f = frac; f != f_end; ++f) *p++ = *f;
  return p;
}
}  // namespace

StepCsv::StepCsv(const std::string& path, Table table) : path_(path), table_(table), buf_(1 << 20) {
  f_ = std::fopen(path.c_str(), "w");
  if (!f_) throw std::runtime_error(path + ": cannot open for writing");
  std::fputs(table == Table::kStates
                 ? "trial,t,follower,x_l,y_l,theta_l,x_f,y_f,theta_f,rho,psi,beta,rho_hat,psi_hat,beta_hat,"
                   "det_j,nees,rho_des,psi_des,omega_l,sd_rho\n"
                 : "trial,t,x_l,y_l,theta_l,v_l,omega_l,active,excitation_on,planned_omega_l,planned_x_l,"
                   "planned_y_l,planned_theta_l,cross_track\n",
             f_);
}

StepCsv::~StepCsv() {
  if (f_) std::fclose(f_);
}

char* StepCsv::put_states(char* p, char* last, const StepRow& r) const {
  const auto general = std::chars_format::general;
  p = std::to_chars(p, last, r.trial + 1).ptr;
  *p++ = ',';
  p = put_fixed(p, last, r.t, 4);
  *p++ = ',';
  p = std::to_chars(p, last, r.follower).ptr;
  for (const double v :
       {r.leader.x, r.leader.y, r.leader.theta, r.follower_pose.x, r.follower_pose.y, r.follower_pose.theta, r.truth(0),
        r.truth(1), r.truth(2), r.estimate(0), r.estimate(1), r.estimate(2)}) {
    *p++ = ',';
    p = put_fixed(p, last, v, 6);
  }
  for (const double v : {r.det_j, r.nees}) {
    *p++ = ',';
    p = put(p, last, v, general, 6);
  }
  for (const double v : {r.desired(0), r.desired(1), r.omega_l}) {
    *p++ = ',';
    p = put_fixed(p, last, v, 6);
  }
  *p++ = ',';
  return put(p, last, r.sd_rho, general, 6);
}

char* StepCsv::put_leader(char* p, char* last, const StepRow& r) const {
  const loop::LeaderStepInfo& s = r.leader_step;
  p = std::to_chars(p, last, r.trial + 1).ptr;
  *p++ = ',';
  p = put_fixed(p, last, r.t, 4);
  for (const double v : {r.leader.x, r.leader.y, r.leader.theta, s.commanded(0), s.commanded(1)}) {
    *p++ = ',';
    p = put_fixed(p, last, v, 6);
  }
  for (const bool b : {s.active, s.excitation_on}) {
    *p++ = ',';
    *p++ = b ? '1' : '0';
  }
  *p++ = ',';
  p = put_fixed(p, last, s.planned_omega, 6);
  // Without active sensing there is no planned path but the flown one: left empty.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const double v : {s.planned_pose.x, s.planned_pose.y, s.planned_pose.theta, s.cross_track}) {
    *p++ = ',';
    p = put_fixed(p, last, s.active ? v : nan, 6);
  }
  return p;
}

void StepCsv::append(const StepRow* begin, const StepRow* end) {
  // std::to_chars into one buffer, written in large blocks: about 10x faster
  // than fprintf's locale-aware formatting per field.
  constexpr std::size_t kRowMax = 640;  // 21 fields, each at most about 25 characters
  char* p = buf_.data();
  char* const last = buf_.data() + buf_.size();
  for (const StepRow* r = begin; r != end; ++r) {
    if (table_ == Table::kLeader && r->follower != 1) continue;  // one row per step
    if (static_cast<std::size_t>(last - p) < kRowMax) {
      std::fwrite(buf_.data(), 1, static_cast<std::size_t>(p - buf_.data()), f_);
      p = buf_.data();
    }
    p = table_ == Table::kStates ? put_states(p, last, *r) : put_leader(p, last, *r);
    *p++ = '\n';
  }
  std::fwrite(buf_.data(), 1, static_cast<std::size_t>(p - buf_.data()), f_);
}

void StepCsv::close() {
  const bool failed = std::ferror(f_) != 0;
  const bool closed = std::fclose(f_) == 0;
  f_ = nullptr;
  if (failed || !closed) throw std::runtime_error(path_ + ": write failed");
}

namespace {
void write_csv(const std::string& path, StepCsv::Table table, const std::vector<StepRow>& rows) {
  StepCsv csv(path, table);
  csv.append(rows.data(), rows.data() + rows.size());
  csv.close();
}
}  // namespace

void write_states_csv(const std::string& path, const std::vector<StepRow>& rows) {
  write_csv(path, StepCsv::Table::kStates, rows);
}

void write_leader_csv(const std::string& path, const std::vector<StepRow>& rows) {
  write_csv(path, StepCsv::Table::kLeader, rows);
}

void write_summary_json(const std::string& path, const Summary& s, const std::string& scenario_name,
                        double tc, const std::string& extra_json_object) {
  nlohmann::json j = nlohmann::json::parse(extra_json_object);
  j["scenario"] = scenario_name;
  j["trials"] = s.trials;
  j["followers"] = s.followers;
  j["tc"] = tc;
  j["follower_steps"] = s.follower_steps;
  j["wall_seconds"] = s.wall_seconds;
  j["follower_steps_per_second"] = s.wall_seconds > 0 ? s.follower_steps / s.wall_seconds : 0.0;
  j["nees_band"] = {s.band.lo, s.band.hi};
  j["nees_dof"] = 3 * s.followers;
  j["phases"] = {{"straight", phase_json(s.straight)}, {"curved", phase_json(s.curved)}};
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error(path + ": write failed");
}

void print_summary(const Summary& s, bool throughput) {
  if (throughput)
    std::printf("trials %d, followers %zu, follower-steps %zu, loop %.3f s (%.2f M follower-steps/s)\n",
                s.trials, s.followers, s.follower_steps, s.wall_seconds,
                s.wall_seconds > 0 ? s.follower_steps / s.wall_seconds / 1e6 : 0.0);
  else
    std::printf("trials %d, followers %zu, follower-steps %zu, wall %.1f s\n", s.trials, s.followers,
                s.follower_steps, s.wall_seconds);
  std::printf("NEES 95%% band for %d trials x %zu dof: [%.3f, %.3f]\n", s.trials, 3 * s.followers,
              s.band.lo, s.band.hi);
  std::printf("%-9s %7s %14s %14s %16s %18s\n", "phase", "steps", "NEES in band", "|det J| med",
              "|rho-rho_des|", "|rho_hat-rho|");
  const std::pair<const char*, const PhaseStats*> phases[] = {{"straight", &s.straight},
                                                              {"curved", &s.curved}};
  for (const auto& [name, p] : phases)
    std::printf("%-9s %7zu %13.1f%% %14.4f %14.4f m %16.4f m\n", name, p->steps,
                100.0 * p->nees_in_band_fraction, p->det_j_median_abs, p->rho_error_mean_abs,
                p->rho_estimate_error_mean_abs);
}

}  // namespace formation::sim
