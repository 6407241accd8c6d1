#include "relcam/physics/tracer.h"

#include <cmath>
#include <numbers>

#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;

/// Wraps an angle into (-pi, pi].
double wrapPi(double a) { return a - kTwoPi * std::floor((a + kPi) / kTwoPi); }

/// Signed angle and half-plane of (q1, q2, qa) relative to half-plane azimuth psi.
void signedPolar(const Vec3& q, double psi, double& raw, double& new_psi) {
  const double rho = norm2(q[0], q[1]);
  if (rho <= 1e-14 * std::abs(q[2])) {
    new_psi = psi;
    raw = q[2] >= 0.0 ? 0.0 : kPi;
    return;
  }
  const double alpha = std::atan2(q[1], q[0]);
  const double d = wrapPi(alpha - psi);
  double sign = 1.0;
  if (std::abs(d) <= 0.5 * kPi) {
    new_psi = psi + d;
  } else {
    new_psi = psi + wrapPi(d - kPi);
    sign = -1.0;
  }
  raw = std::atan2(sign * rho, q[2]);
}

/// The Hamiltonian flow of a Spacetime as an 8-dimensional ODE system for integrate().
class GeodesicSystem {
 public:
  using State = std::array<double, 8>;

  GeodesicSystem(const Spacetime& st, double phi_pix, double kt0)
      : st_(st), tracker_(phi_pix), kt0_(kt0) {}

  void rhs(const State& y, State& dy) const {
    Vec4 x{y[0], y[1], y[2], y[3]}, k{y[4], y[5], y[6], y[7]}, dHdx, dHdk;
    st_.hamiltonianGradient(x, k, dHdx, dHdk);
    for (int i = 0; i < 4; ++i) {
      dy[i] = dHdk[i];
      dy[4 + i] = -dHdx[i];
    }
  }
  [[nodiscard]] double maxStep(const State& y, const State& dy) const {
    return st_.maxStep(point(y), Vec4{dy[0], dy[1], dy[2], dy[3]});
  }
  [[nodiscard]] double event(const State& y) const { return st_.escapeEvent(point(y)); }
  Flight check(const State& y, const State& dy) {
    const PhasePoint p = point(y);
    if (st_.windsAroundLens()) tracker_.update(st_.lensFramePosition(p.x));
    h_max_ = std::max(h_max_, std::abs(st_.hamiltonian(p.x, p.k)));
    kt_drift_ = std::max(kt_drift_, std::abs(p.k[0] - kt0_) / std::abs(kt0_));
    for (double v : y) {
      if (!std::isfinite(v)) return Flight::kTrapped;
    }
    return st_.classify(p, Vec4{dy[0], dy[1], dy[2], dy[3]});
  }

  static PhasePoint point(const State& y) {
    return PhasePoint{{y[0], y[1], y[2], y[3]}, {y[4], y[5], y[6], y[7]}};
  }
  [[nodiscard]] const MeridianTracker& tracker() const { return tracker_; }
  [[nodiscard]] double hMax() const { return h_max_; }
  [[nodiscard]] double ktDrift() const { return kt_drift_; }

 private:
  const Spacetime& st_;
  MeridianTracker tracker_;
  double kt0_;
  double h_max_ = 0.0;
  double kt_drift_ = 0.0;
};

}  // namespace

void MeridianTracker::update(const Vec3& p) {
  double raw, new_psi;
  signedPolar(p, psi_, raw, new_psi);
  psi_ = new_psi;
  v_ = raw + kTwoPi * std::round((v_ - raw) / kTwoPi);
}

void MeridianTracker::direction(const Vec3& s, double& polar, double& azimuth) const {
  double raw;
  signedPolar(s, psi_, raw, azimuth);
  polar = raw + kTwoPi * std::round((v_ - raw) / kTwoPi);
}

RayResult traceRay(const Spacetime& st, double theta_obs, const IntegratorConfig& cfg,
                   double phi_pix) {
  const PhasePoint p0 = st.launch(theta_obs, phi_pix);
  GeodesicSystem sys(st, phi_pix, p0.k[0]);
  std::array<double, 8> y{p0.x[0], p0.x[1], p0.x[2], p0.x[3], p0.k[0], p0.k[1], p0.k[2], p0.k[3]};
  IntegrationStats stats;
  const double h0 = 1e-2 * st.lengthScale();
  const Flight fl = integrate(sys, y, h0, cfg, stats);

  RayResult res = rayFromIntegration(fl, stats);
  res.hamiltonian_drift = sys.hMax();
  res.conserved_drift = sys.ktDrift();
  if (!res.escaped()) return res;

  const PhasePoint p = GeodesicSystem::point(y);
  const Asymptote as = st.asymptote(p);
  res.freq_ratio = as.freq_ratio;
  if (!st.windsAroundLens()) {
    res.theta_src = std::atan2(norm2(as.s[0], as.s[1]), as.s[2]);
    res.delta_phi = 0.0;  // no twist without rotation
  } else if (as.position_based) {
    res.theta_src = sys.tracker().polar() + as.theta_offset;
    res.delta_phi = sys.tracker().azimuth() - phi_pix;
  } else {
    double polar, azimuth;
    sys.tracker().direction(as.s, polar, azimuth);
    res.theta_src = polar + as.theta_offset;
    res.delta_phi = azimuth - phi_pix;
  }
  if (!std::isfinite(res.theta_src) || !std::isfinite(res.delta_phi) ||
      !std::isfinite(res.freq_ratio)) {
    RayResult bad = RayResult::notEscaped(RayStatus::kTrapped);
    bad.steps = res.steps;
    bad.rhs_evals = res.rhs_evals;
    return bad;
  }
  return res;
}

}  // namespace relcam::physics
