#include <cmath>
#include <numbers>
#include <span>

#include "relcam/physics/alcubierre.h"
#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

const double kTrapLog = std::log(Alcubierre::kTrapEnergy);

/// physics.md's coordinate-time form, run backward: tau = -t, state (xi, y, c, s, L) with
/// (c, s) = (cos psi, sin psi), psi the future photon's propagation angle relative to the
/// Eulerian observer, and L = ln of its Eulerian energy relative to the observer's:
///   xi' = w - c,  y' = -s,  (c, s)' = P (-s, c) with P = psi' = -c (c d_y w - s d_xi w),
///   L' = -c (c d_xi w + s d_y w).
/// Carrying the unit vector rather than psi keeps sin and cos out of the right-hand side (a
/// third of its cost); c^2 + s^2 = 1 holds to the local error. The exponential blue shift toward
/// the w = 1 horizon lives in L alone, so the rays that hug the horizon stay smooth (unlike the
/// affine form, whose k grows without bound).
struct PsiSystem {
  using State = std::array<double, 5>;
  /// L only decides trapping (at ln 1e12) and the ratio of near-black rays: a monitor.
  static constexpr std::size_t kErrorComponents = 4;
  double v, sigma, radius, inv_2tanh, r_esc, e4;  // e4 = exp(-4 sigma R)

  /// w = v (1 - f) and g = -v f'(r) / r (so that d_i w = g x_i), for r > 0, from one
  /// exponential and one division. With eb = exp(-2 sigma |r - R|), ea = exp(-2 sigma (r + R))
  /// is e4 / eb inside the wall radius and e4 eb outside; tanh = (1 - e)/(1 + e) and
  /// sech^2 = 4 e/(1 + e)^2. Inside, ea's terms are written over Da = eb + e4 so that the
  /// quotients of both tanh terms and 1/r share the one denominator Da Db r.
  void shape(double r, double& w, double& g) const {
    const double B = sigma * (r - radius);
    const double eb = std::exp(-2.0 * std::abs(B));
    const double q = e4 * eb;
    // ta = Pa / Da and ea / (1 + ea)^2 = q / Da^2 on both sides of the wall radius.
    const double Da = B < 0.0 ? eb + e4 : 1.0 + q;
    const double Pa = B < 0.0 ? eb - e4 : 1.0 - q;
    const double Db = 1.0 + eb;
    const double inv = 1.0 / (Da * Db * r);
    const double ia = Db * r * inv, ib = Da * r * inv;  // 1/Da, 1/Db
    const double ta = Pa * ia;
    const double tb = std::copysign((1.0 - eb) * ib, B);
    w = v * (1.0 - (ta - tb) * inv_2tanh);
    const double fp = sigma * 4.0 * (q * ia * ia - eb * ib * ib) * inv_2tanh;
    g = -v * fp * (Da * Db * inv);
  }
  void rhs(const State& s, State& d) const {
    const double r = norm2(s[0], s[1]);
    const double c = s[2], sn = s[3];
    if (r == 0.0) {  // the centre: f = 1 and grad f = 0
      d[0] = -c;
      d[1] = -sn;
      d[2] = d[3] = d[4] = 0.0;
      return;
    }
    double w, g;
    shape(r, w, g);
    d[0] = w - c;
    d[1] = -sn;
    const double wx = g * s[0], wy = g * s[1];
    const double p = -c * (c * wy - sn * wx);
    d[2] = -sn * p;
    d[3] = c * p;
    d[4] = -c * (c * wx + sn * wy);
  }
  /// physics.md's cap: a step moves the ray at most 0.5/sigma inside the wall, and away from it
  /// never so far as to come within 1/sigma of the wall radius: max(0.5/sigma, |r - R| - 1/sigma)
  /// of distance. (A cap of 0.5/sigma in coordinate time instead, up to (1 + v) times longer,
  /// let the error estimate miss the wall: 1.7e-8 rad at a tolerance of 1e-8, v = 2.)
  [[nodiscard]] double maxStep(const State& s, const State& d) const {
    const double r = norm2(s[0], s[1]);
    const double cap = std::max(0.5 / sigma, std::abs(r - radius) - 1.0 / sigma);
    return cap / std::max(norm2(d[0], d[1]), 1e-300);
  }
  // No event() to land on: past r_esc the remaining deflection is below tolerance / 100
  // wherever the ray stops, so check() ends it after the step that crosses r_esc.
  Flight check(const State& s, const State& d) const {
    if (!std::isfinite(s[4]) || s[4] > kTrapLog) return Flight::kTrapped;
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

std::array<double, 5> AlcubierrePlane::start(double theta_obs, double& h0) const {
  // sin from the nearer end of [0, pi]: pi - theta_obs is exact, so theta_obs = pi (the double
  // nearest pi, 1.2e-16 short of it) is the axis itself, truly trapped at v > 1 as physics.md
  // says, rather than a ray 1.2e-16 off it (ratio 1.2e-12 at v = 1.0136: just escaped).
  const double c = std::cos(theta_obs);
  const double s = theta_obs > 0.5 * std::numbers::pi ? std::sin(std::numbers::pi - theta_obs)
                                                      : std::sin(theta_obs);
  // psi_0 = theta_obs + pi: the future photon arrives moving against the viewing direction.
  std::array<double, 5> y{0.0, 0.0, -c, -s, 0.0};
  if (sigma_ * radius_ > 20.0) {  // flat interior: straight line to r = R - 20/sigma
    const double d = radius_ - 20.0 / sigma_;
    y[0] = d * c;
    y[1] = d * s;
  }
  // The centre is flat to O(exp(-2 sigma R)): a first step of half the wall's scale is accepted
  // (a hundredth of it cost three steps of growth, about a tenth of the ray's work).
  h0 = 0.5 / sigma_;
  return y;
}

RayResult AlcubierrePlane::finish(Flight fl, const std::array<double, 5>& y,
                                  const IntegrationStats& st) const {
  RayResult r = rayFromIntegration(fl, st);
  if (!r.escaped()) return r;
  // Outside the bubble the Eulerian observers are the stars: s is opposite the propagation.
  r.theta_src = std::abs(std::atan2(-y[3], -y[2]));
  r.delta_phi = 0.0;
  // nu_obs/nu_src = 1 + v cos theta_src exactly (physics.md); where that cancels (a ray close
  // to the blind cone, amplifying the angle error by v / ratio) the integrated ln eps carries it.
  const double direct = 1.0 + v_ * std::cos(r.theta_src);
  r.freq_ratio = direct > 0.1 ? direct : std::exp(-y[4]);
  return r;
}

RayResult AlcubierrePlane::eval(double theta_obs, const IntegratorConfig& cfg) const {
  PsiSystem sys{v_, sigma_, radius_, 0.5 / tanh_sr_, r_esc_, std::exp(-4.0 * sigma_ * radius_)};
  double h0 = 0.0;
  std::array<double, 5> y = start(theta_obs, h0);
  IntegrationStats st;
  const Flight fl = integrate(sys, y, h0, cfg, st);
  return finish(fl, y, st);
}

void AlcubierrePlane::evalMany(std::span<const double> theta_obs, std::span<RayResult> out,
                               const IntegratorConfig& cfg) const {
  PsiSystem sys{v_, sigma_, radius_, 0.5 / tanh_sr_, r_esc_, std::exp(-4.0 * sigma_ * radius_)};
  integrateMany<PsiSystem, 5>(
      sys, theta_obs.size(), cfg,
      [&](std::size_t i, std::array<double, 5>& y, double& h0) { y = start(theta_obs[i], h0); },
      [&](std::size_t i, Flight fl, const std::array<double, 5>& y, const IntegrationStats& st) {
        out[i] = finish(fl, y, st);
      });
}

}  // namespace relcam::physics
