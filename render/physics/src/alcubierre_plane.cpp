#include <cmath>

#include "relcam/physics/alcubierre.h"
#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

struct PlaneSystem {
  using State = std::array<double, 4>;            // xi, y, k_xi, k_y
  double v, sigma, radius, inv_2tanh, r_esc, e4;  // e4 = exp(-4 sigma R)

  /// w = v (1 - f) and f'(r) from one exponential: with eb = exp(-2 sigma |r - R|),
  /// exp(-2 sigma (r + R)) is e4 / eb inside the wall radius and e4 * eb outside.
  void shape(double r, double& w, double& fp) const {
    const double B = sigma * (r - radius);
    const double eb = std::exp(-2.0 * std::abs(B));
    const double ea = B < 0.0 ? e4 / eb : e4 * eb;
    const double ta = (1.0 - ea) / (1.0 + ea);
    const double tb = std::copysign((1.0 - eb) / (1.0 + eb), B);
    const double f = (ta - tb) * inv_2tanh;
    w = v * (1.0 - f);
    const double sa = 4.0 * ea / ((1.0 + ea) * (1.0 + ea)),
                 sb = 4.0 * eb / ((1.0 + eb) * (1.0 + eb));
    fp = sigma * (sa - sb) * inv_2tanh;
  }
  void rhs(const State& s, State& d) const {
    const double r = norm2(s[0], s[1]);
    double w, fp;
    shape(r, w, fp);
    const double E = 1.0 - w * s[2];
    d[0] = s[2] + w * E;
    d[1] = s[3];
    if (r == 0.0) {
      d[2] = d[3] = 0.0;
      return;
    }
    const double c = E * s[2] * v * fp / r;  // -E k_xi d_i w, d_i w = -v f' x_i / r
    d[2] = c * s[0];
    d[3] = c * s[1];
  }
  [[nodiscard]] double maxStep(const State& s, const State& d) const {
    const double r = norm2(s[0], s[1]);
    const double cap = std::max(0.5 / sigma, std::abs(r - radius) - 3.0 / sigma);
    return cap / std::max(norm2(d[0], d[1]), 1e-300);
  }
  [[nodiscard]] double event(const State& s) const { return norm2(s[0], s[1]) - r_esc; }
  Flight check(const State& s, const State& d) const {
    const double r = norm2(s[0], s[1]);
    double w, fp;
    shape(r, w, fp);
    const double E = 1.0 - w * s[2];
    if (!std::isfinite(E) || E > Alcubierre::kTrapEnergy) return Flight::kTrapped;
    if (r >= r_esc * (1.0 - 1e-12) && s[0] * d[0] + s[1] * d[1] > 0.0) return Flight::kEscaped;
    return Flight::kContinue;
  }
};

}  // namespace

AlcubierrePlane::AlcubierrePlane(double v, double sigma, double radius, double tolerance)
    : v_(v), sigma_(sigma), radius_(radius), tanh_sr_(std::tanh(sigma * radius)) {
  r_esc_ = Alcubierre(v, sigma, radius, tolerance).escapeRadius();
}

RayResult AlcubierrePlane::eval(double theta_obs, const IntegratorConfig& cfg) const {
  PlaneSystem sys{v_, sigma_, radius_, 0.5 / tanh_sr_, r_esc_, std::exp(-4.0 * sigma_ * radius_)};
  const double c = std::cos(theta_obs), s = std::sin(theta_obs);
  std::array<double, 4> y{0.0, 0.0, c, s};
  if (sigma_ * radius_ > 20.0) {  // flat interior: straight line to r = R - 20/sigma
    const double d = radius_ - 20.0 / sigma_;
    y[0] = d * c;
    y[1] = d * s;
  }
  IntegrationStats st;
  const Flight fl = integrate(sys, y, 1e-2 / sigma_, cfg, st);
  RayResult r;
  r.steps = st.steps;
  r.rejected = st.rejected;
  r.rhs_evals = st.rhs_evals;
  if (fl != Flight::kEscaped) {
    r.status = fl == Flight::kCaptured ? RayStatus::kCaptured : RayStatus::kTrapped;
    return r;
  }
  r.status = RayStatus::kEscaped;
  r.theta_src = std::atan2(std::abs(y[3]), y[2]);
  r.delta_phi = 0.0;
  r.freq_ratio = 1.0 / (1.0 - v_ * y[2]);
  if (!std::isfinite(r.freq_ratio) || !(r.freq_ratio > 0.0))
    return RayResult::notEscaped(RayStatus::kTrapped);
  return r;
}

}  // namespace relcam::physics
