#include <algorithm>
#include <cmath>
#include <limits>

#include "relcam/physics/kerr.h"

namespace relcam::physics {
namespace {

constexpr double kM = 1.0;

/// State (u, u', v, v', phi_BL) in Mino time.
struct MinoSystem {
  using State = std::array<double, 5>;
  double a2, K, two_ma, u_photon, u_plus;

  [[nodiscard]] double S(double u) const {
    const double q = 1.0 + a2 * u * u;
    return q * q - K * u * u * (1.0 - 2.0 * kM * u + a2 * u * u);
  }
  void rhs(const State& y, State& dy) const {
    const double u = y[0];
    const double s = std::sin(y[2]), c = std::cos(y[2]);
    dy[0] = y[1];
    dy[1] = 2.0 * a2 * u * (1.0 + a2 * u * u) - K * u * (1.0 - 3.0 * kM * u + 2.0 * a2 * u * u);
    dy[2] = y[3];
    dy[3] = -a2 * s * c;
    dy[4] = -two_ma * u / (1.0 - 2.0 * kM * u + a2 * u * u);
  }
  [[nodiscard]] double maxStep(const State& y, const State&) const {
    // Keep v from turning more than ~0.5 rad per step (the axis passages stay resolved).
    return 0.5 / std::max(std::abs(y[3]), 1e-300);
  }
  [[nodiscard]] double event(const State& y) const { return -y[0]; }  // u -> 0: r -> infinity
  Flight check(const State& y, const State&) {
    // First integrals: u'^2 = S(u) (the radial potential, i.e. H = 0) and v'^2 = K - a^2 sin^2 v
    // (the Carter constant Q = K - a^2).
    const double sv = std::sin(y[2]);
    drift = std::max(
        {drift, std::abs(y[1] * y[1] - S(y[0])), std::abs(y[3] * y[3] - (K - a2 * sv * sv))});
    if (!std::isfinite(y[0]) || !std::isfinite(y[2])) return Flight::kTrapped;
    if (y[0] <= 1e-14 && y[1] < 0.0) return Flight::kEscaped;
    if (y[0] >= u_plus * (1.0 - 1e-9)) return Flight::kCaptured;
    if (y[0] > u_photon && y[1] > 0.0) return Flight::kCaptured;
    return Flight::kContinue;
  }
  double drift = 0.0;
};

}  // namespace

KerrMino::KerrMino(double a, double r_obs)
    : a_(a),
      r_obs_(r_obs),
      u_photon_(1.0 / kerrPolarPhotonOrbit(a)),
      u_plus_(1.0 / kerrOuterHorizon(a)),
      twist_offset_(kerrTwistOffset(a, r_obs)) {
  const double delta = kerrDelta(a, r_obs);
  ratio_ = std::sqrt((r_obs * r_obs + a * a) / delta);
}

RayResult KerrMino::eval(double theta_obs, const IntegratorConfig& cfg) const {
  const double ro = r_obs_, a2 = a_ * a_;
  const double w = ro * ro + a2;
  const double delta = kerrDelta(a_, ro);
  const double st = std::sin(theta_obs), ct = std::cos(theta_obs);
  MinoSystem sys{a2, w * w * st * st / delta, 2.0 * kM * a_, u_photon_, u_plus_};
  const double uo = 1.0 / ro;
  std::array<double, 5> y{uo, -uo * uo * w * ct, 0.0, w * st / std::sqrt(delta), 0.0};
  IntegrationStats stats;
  // First step: a small fraction of the Mino time to infinity (~ u_o / |u'|).
  const double h0 = 1e-3 * uo / std::max(std::abs(y[1]) + std::abs(y[3]) * uo, 1e-300);
  const Flight fl = integrate(sys, y, h0, cfg, stats);
  RayResult r = rayFromIntegration(fl, stats);
  r.hamiltonian_drift = sys.drift;
  if (!r.escaped()) return r;
  // Landing leaves u = O(1e-16); the remaining sweep is v' * u / |u'|.
  r.theta_src = y[2] + y[3] * y[0] / std::abs(y[1]);
  r.delta_phi = y[4] - twist_offset_;
  r.freq_ratio = ratio_;
  return r;
}

}  // namespace relcam::physics
