#include <cmath>
#include <numbers>

#include "relcam/physics/alcubierre.h"
#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

constexpr double kPi = std::numbers::pi;
const double kTrapLog = std::log(Alcubierre::kTrapEnergy);

/// physics.md's coordinate-time form, run backward: tau = -t, state (xi, y, psi, L) with psi
/// the future photon's propagation angle relative to the Eulerian observer and L = ln of its
/// Eulerian energy relative to the observer's:
///   xi' = w - cos psi,  y' = -sin psi,  psi' = -cos psi (cos psi d_y w - sin psi d_xi w),
///   L' = -cos psi (cos psi d_xi w + sin psi d_y w).
/// The exponential blue shift toward the w = 1 horizon lives in L alone, so the rays that hug
/// the horizon stay smooth (unlike the affine form, whose k grows without bound).
struct PsiSystem {
  using State = std::array<double, 4>;
  /// L only decides trapping (at ln 1e12) and the ratio of near-black rays: a monitor.
  static constexpr std::size_t kErrorComponents = 3;
  double v, sigma, radius, inv_2tanh, r_esc, e4;  // e4 = exp(-4 sigma R)

  /// w = v (1 - f) and f'(r) from one exponential: with eb = exp(-2 sigma |r - R|),
  /// exp(-2 sigma (r + R)) is e4 / eb inside the wall radius and e4 * eb outside.
  void shape(double r, double& w, double& fp) const {
    const double B = sigma * (r - radius);
    const double eb = std::exp(-2.0 * std::abs(B));
    const double ea = B < 0.0 ? e4 / eb : e4 * eb;
    // tanh = (1 - e)/(1 + e) and sech^2 = 4 e/(1 + e)^2 share 1/(1 + e).
    const double ia = 1.0 / (1.0 + ea), ib = 1.0 / (1.0 + eb);
    const double ta = (1.0 - ea) * ia;
    const double tb = std::copysign((1.0 - eb) * ib, B);
    w = v * (1.0 - (ta - tb) * inv_2tanh);
    fp = sigma * 4.0 * (ea * ia * ia - eb * ib * ib) * inv_2tanh;
  }
  void rhs(const State& s, State& d) const {
    const double r = norm2(s[0], s[1]);
    double w, fp;
    shape(r, w, fp);
    const double c = std::cos(s[2]), sn = std::sin(s[2]);
    d[0] = w - c;
    d[1] = -sn;
    if (r == 0.0) {
      d[2] = d[3] = 0.0;
      return;
    }
    const double g = -v * fp / r;  // d_i w = g x_i
    const double wx = g * s[0], wy = g * s[1];
    d[2] = -c * (c * wy - sn * wx);
    d[3] = -c * (c * wx + sn * wy);
  }
  [[nodiscard]] double maxStep(const State& s, const State& d) const {
    const double r = norm2(s[0], s[1]);
    const double cap = std::max(0.5 / sigma, std::abs(r - radius) - 3.0 / sigma);
    return cap / std::max(norm2(d[0], d[1]), 1e-300);
  }
  [[nodiscard]] double event(const State& s) const { return norm2(s[0], s[1]) - r_esc; }
  Flight check(const State& s, const State& d) const {
    if (!std::isfinite(s[3]) || s[3] > kTrapLog) return Flight::kTrapped;
    const double r = norm2(s[0], s[1]);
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
  PsiSystem sys{v_, sigma_, radius_, 0.5 / tanh_sr_, r_esc_, std::exp(-4.0 * sigma_ * radius_)};
  const double c = std::cos(theta_obs), s = std::sin(theta_obs);
  std::array<double, 4> y{0.0, 0.0, theta_obs + kPi, 0.0};
  if (sigma_ * radius_ > 20.0) {  // flat interior: straight line to r = R - 20/sigma
    const double d = radius_ - 20.0 / sigma_;
    y[0] = d * c;
    y[1] = d * s;
  }
  IntegrationStats st;
  const Flight fl = integrate(sys, y, 1e-2 / sigma_, cfg, st);
  RayResult r = rayFromIntegration(fl, st);
  if (!r.escaped()) return r;
  // Outside the bubble the Eulerian observers are the stars: s is opposite the propagation.
  r.theta_src = std::abs(y[2] - kPi);
  r.delta_phi = 0.0;
  // nu_obs/nu_src = 1 + v cos theta_src exactly (physics.md); where that cancels (a ray close
  // to the blind cone, amplifying the angle error by v / ratio) the integrated ln eps carries it.
  const double direct = 1.0 + v_ * std::cos(r.theta_src);
  r.freq_ratio = direct > 0.1 ? direct : std::exp(-y[3]);
  return r;
}

}  // namespace relcam::physics
