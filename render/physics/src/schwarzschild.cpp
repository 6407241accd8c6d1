#include "relcam/physics/schwarzschild.h"

#include <algorithm>
#include <boost/math/special_functions/ellint_rf.hpp>
#include <cmath>
#include <numbers>

#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

constexpr double kM = 1.0;  // mass, the unit of length
constexpr double kPi = std::numbers::pi;
const double kBc = 3.0 * std::sqrt(3.0) * kM;  // critical impact parameter 3 sqrt(3) M

double rf(double x, double y, double z) { return boost::math::ellint_rf(x, y, z); }

/// Incomplete F(chi|m) for chi in [0, pi/2] given sin^2 chi and cos^2 chi, and 1 - m exactly.
double ellF(double sin2, double cos2, double one_minus_m) {
  const double y = cos2 + one_minus_m * sin2;  // = 1 - m sin^2 chi without cancellation
  return std::sqrt(sin2) * rf(cos2, y, 1.0);
}

}  // namespace

double schwarzschildCriticalAngle(double r_obs) {
  const double f = (r_obs - 2.0 * kM) / r_obs;  // exact near the horizon, unlike 1 - 2M/r
  return std::atan2(kBc * std::sqrt(f) / r_obs,
                    -(1.0 - 3.0 * kM / r_obs) * std::sqrt(1.0 + 6.0 * kM / r_obs));
}

RayResult schwarzschildExactMap(double theta_obs, double r_obs) {
  const double f = (r_obs - 2.0 * kM) / r_obs;  // exact near the horizon, unlike 1 - 2M/r
  if (!(theta_obs < schwarzschildCriticalAngle(r_obs))) {
    return RayResult::notEscaped(RayStatus::kCaptured);
  }
  RayResult res;
  res.status = RayStatus::kEscaped;
  res.delta_phi = 0.0;
  res.freq_ratio = 1.0 / std::sqrt(f);
  const double uo = 1.0 / r_obs;
  const double b = r_obs * std::sin(theta_obs) / std::sqrt(f);
  const bool outgoing = theta_obs <= 0.5 * kPi;

  if (outgoing && b * uo < 1e-4) {
    // Series of b * int_0^uo du / sqrt(1 - b^2 u^2 + 2 M b^2 u^3) in b (error ~ (b uo)^5).
    const double b2 = b * b;
    res.theta_src = b * uo + b * b2 * (uo * uo * uo / 6.0 - kM * uo * uo * uo * uo / 4.0);
    return res;
  }

  // Roots of 2M u^3 - u^2 + 1/b^2 via the depressed cubic: u = s + 2 s cos(...) (three real
  // roots) or u = s - 2 s cosh(eta) (one real root), s = 1/(6M). Differences that decide the
  // result near a turning point or the photon sphere are formed without cancellation: from
  // 2s - u = (r - 3M)/(3M r) and from P(u_o) = f cot^2(theta_obs) / r_o^2.
  const double s = 1.0 / (6.0 * kM);
  const double two_s_minus_uo = (r_obs - 3.0 * kM) / (3.0 * kM * r_obs);
  const double ct = std::cos(theta_obs), st = std::sin(theta_obs);
  const double p_uo = f * (ct / st) * (ct / st) / (r_obs * r_obs);  // (du/dphi)^2 at the observer
  // b_c^2 - b^2: directly where sin(theta_obs) is steep, and as
  // [r^3 cos^2(theta) - (r - 3)^2 (r + 6)] / (r - 2) where sin(theta) is flat (theta near pi/2,
  // where b - b_c would cancel; the photon-sphere observer r_o = 3M has theta_c = pi/2).
  const double rm3 = r_obs - 3.0 * kM;
  const double bc2_minus_b2 =
      std::abs(ct) > 0.5
          ? (kBc - b) * (kBc + b)
          : (r_obs * r_obs * r_obs * ct * ct - rm3 * rm3 * (r_obs + 6.0 * kM)) / (r_obs - 2.0 * kM);
  if (bc2_minus_b2 < 0.0) {
    // Three real roots e1 < 0 < e2 <= e3, e2 = 2s - s (2 sin^2(eps/2) + sqrt3 sin eps),
    // e3 = 2s - s (2 sin^2(eps/2) - sqrt3 sin eps), eps -> 0 at b = b_c.
    const double delta = -2.0 * bc2_minus_b2 / (b * b);
    const double eps = (2.0 / 3.0) * std::asin(std::min(1.0, std::sqrt(0.5 * delta)));
    const double phi = kPi / 3.0 - eps;
    const double sq3 = std::sqrt(3.0);
    const double sh = std::sin(0.5 * eps);
    const double e2 = 2.0 * s - s * (2.0 * sh * sh + sq3 * std::sin(eps));
    const double e1 = s * (1.0 + 2.0 * std::cos(phi + 2.0 * kPi / 3.0));
    const double d32 = 2.0 * s * sq3 * std::sin(eps);            // e3 - e2
    const double d21 = 2.0 * s * sq3 * std::sin(phi);            // e2 - e1
    const double d31 = 2.0 * s * sq3 * std::sin(phi + kPi / 3);  // e3 - e1
    const double e3_minus_uo = two_s_minus_uo + s * (sq3 * std::sin(eps) - 2.0 * sh * sh);
    const double e2_minus_uo = p_uo / (2.0 * kM * (1.0 / r_obs - e1) * e3_minus_uo);
    const double one_minus_m = d32 / d31;
    const double norm = 2.0 / std::sqrt(2.0 * kM * d31);
    // G(u) = 2 F(chi|m) / sqrt(2M (e3 - e1)), sin^2 chi = (u - e1)/(e2 - e1).
    auto G = [&](double u, double e2_minus_u) {
      const double sin2 = std::clamp((u - e1) / d21, 0.0, 1.0);
      const double cos2 = std::clamp(e2_minus_u / d21, 0.0, 1.0);
      return norm * ellF(sin2, cos2, one_minus_m);
    };
    const double g0 = G(0.0, e2);
    const double go = G(uo, e2_minus_uo);
    if (outgoing) {
      res.theta_src = go - g0;
    } else {
      const double gk = norm * rf(0.0, one_minus_m, 1.0);  // 2 K(m) / sqrt(2M(e3-e1))
      res.theta_src = 2.0 * gk - g0 - go;
    }
    return res;
  }

  // b <= b_c: one real root e1 < 0 and a complex pair mu +- i nu (b = b_c is the double root).
  const double dp = 2.0 * bc2_minus_b2 / (b * b);  // C - 1, C = 54 M^2 / b^2 - 1
  const double eta = std::log1p(dp + std::sqrt(dp * (2.0 + dp))) / 3.0;  // arccosh(C) / 3
  const double she = std::sinh(0.5 * eta);
  const double e1 = s - 2.0 * s * std::cosh(eta);
  const double mu = s + s * std::cosh(eta);
  const double nu = std::sqrt(3.0) * s * std::sinh(eta);
  const double dme = mu - e1;  // = 3 s cosh(eta) > 0
  const double A = std::hypot(dme, nu);
  const double one_minus_m = nu * nu / (2.0 * A * (A + dme));  // 1 - (A + mu - e1)/(2A)
  const double norm = 1.0 / std::sqrt(2.0 * kM * A);
  const double kc = rf(0.0, one_minus_m, 1.0);  // K(m)
  // G(u) = F(psi|m) / sqrt(2 M A), cos psi = (A - d)/(A + d), d = u - e1 >= 0, with
  // A - d = [(mu - u)(mu + u - 2 e1) + nu^2] / (A + d) and mu - u = (2s - u) + 2 s sinh^2(eta/2).
  auto G = [&](double u, double two_s_minus_u) {
    const double d = u - e1;
    const double mu_minus_u = two_s_minus_u + 2.0 * s * she * she;
    const double a_minus_d = (mu_minus_u * (mu + u - 2.0 * e1) + nu * nu) / (A + d);
    const double cpsi = a_minus_d / (A + d);
    const double sin2 = 4.0 * A * d / ((A + d) * (A + d));
    const double cos2 = cpsi * cpsi;
    const double fpart = ellF(sin2, cos2, one_minus_m);
    return norm * (cpsi >= 0.0 ? fpart : 2.0 * kc - fpart);
  };
  res.theta_src = G(uo, two_s_minus_uo) - G(0.0, 2.0 * s);
  return res;
}

Schwarzschild::Schwarzschild(double r_obs, double tolerance)
    : r_obs_(r_obs), tolerance_(tolerance) {}

void Schwarzschild::metric(const Vec4& x, Mat4& g) const {
  const double r = x[1], st = std::sin(x[2]);
  const double f = (r - 2.0 * kM) / r;
  g = {};
  g[0][0] = -f;
  g[1][1] = 1.0 / f;
  g[2][2] = r * r;
  g[3][3] = r * r * st * st;
}

void Schwarzschild::inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const {
  const double r = x[1], st = std::sin(x[2]), ct = std::cos(x[2]);
  const double f = (r - 2.0 * kM) / r, fp = 2.0 * kM / (r * r);
  ginv = {};
  ginv[0][0] = -1.0 / f;
  ginv[1][1] = f;
  ginv[2][2] = 1.0 / (r * r);
  ginv[3][3] = 1.0 / (r * r * st * st);
  if (dginv != nullptr) {
    *dginv = {};
    auto& dr = (*dginv)[1];
    dr[0][0] = fp / (f * f);
    dr[1][1] = fp;
    dr[2][2] = -2.0 / (r * r * r);
    dr[3][3] = -2.0 / (r * r * r * st * st);
    (*dginv)[2][3][3] = -2.0 * ct / (r * r * st * st * st);
  }
}

void Schwarzschild::hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx,
                                        Vec4& dHdk) const {
  const double r = x[1], st = std::sin(x[2]), ct = std::cos(x[2]);
  const double ir = 1.0 / r, ir2 = ir * ir;
  const double f = (r - 2.0 * kM) * ir, fp = 2.0 * kM * ir2;
  const double is2 = 1.0 / (st * st);
  dHdk = {-k[0] / f, f * k[1], k[2] * ir2, k[3] * ir2 * is2};
  dHdx[0] = 0.0;
  dHdx[1] = 0.5 * fp * (k[0] * k[0] / (f * f) + k[1] * k[1]) -
            (k[2] * k[2] + k[3] * k[3] * is2) * ir2 * ir;
  dHdx[2] = -k[3] * k[3] * ct * is2 / st * ir2;
  dHdx[3] = 0.0;
}

Vec4 Schwarzschild::observerPosition() const { return {0.0, r_obs_, 0.5 * kPi, 0.0}; }

Mat4 Schwarzschild::observerTetrad() const {
  const double f = (r_obs_ - 2.0 * kM) / r_obs_;
  Mat4 e{};
  e[0] = {1.0 / std::sqrt(f), 0, 0, 0};
  e[1] = {0, 0, 0, 1.0 / r_obs_};   // e1 = d_ph / (r sin th), th = pi/2
  e[2] = {0, 0, -1.0 / r_obs_, 0};  // e2 = a x e1 = -d_th / r
  e[3] = {0, std::sqrt(f), 0, 0};   // a = f^{1/2} d_r
  return e;
}

double Schwarzschild::cutoffRadius(double b) const {
  // Tail residual < 1e-11 rad for r_m >= max(10 b, 100 M) (physics.md); the residual falls
  // like r_m^-3, so tighter tolerances move r_m out by (1e-11 / tol)^(1/3).
  const double scale = std::max(1.0, std::cbrt(1e-11 / tolerance_));
  return std::max({10.0 * b, 100.0 * kM, 2.0 * r_obs_}) * scale;
}

double Schwarzschild::escapeEvent(const PhasePoint& p) const {
  const double st = std::sin(p.x[2]);
  const double L = std::sqrt(p.k[2] * p.k[2] + p.k[3] * p.k[3] / (st * st));
  return p.x[1] - cutoffRadius(L / p.k[0]);
}

Flight Schwarzschild::classify(const PhasePoint& p, const Vec4& dxdl) const {
  const double r = p.x[1];
  if (!std::isfinite(r) || r <= 2.0 * kM * (1.0 + 1e-12)) return Flight::kCaptured;
  if (r < 3.0 * kM && dxdl[1] < 0.0) return Flight::kCaptured;
  if (dxdl[1] > 0.0 && escapeEvent(p) >= -1e-9 * r) return Flight::kEscaped;
  return Flight::kContinue;
}

double Schwarzschild::maxStep(const PhasePoint& p, const Vec4& dxdl) const {
  // Keep each step under ~0.3 rad of swept angle: 0.3 r near the hole; far out (r >> b) a step
  // of length h sweeps only ~ b h / r^2, so allow up to 0.3 r^2 / (10 b).
  const double r = p.x[1];
  const double st = std::sin(p.x[2]);
  const double b = std::sqrt(p.k[2] * p.k[2] + p.k[3] * p.k[3] / (st * st)) / p.k[0];
  const double speed = norm3(dxdl[1], r * dxdl[3], r * dxdl[2]);
  return 0.3 * r * std::max(1.0, r / (10.0 * (b + kM))) / std::max(speed, 1e-300);
}

Vec3 Schwarzschild::lensFramePosition(const Vec4& x) const {
  const double r = x[1], st = std::sin(x[2]), ct = std::cos(x[2]);
  return {r * st * std::sin(x[3]), r * ct, r * st * std::cos(x[3])};
}

Asymptote Schwarzschild::asymptote(const PhasePoint& p) const {
  const double r = p.x[1], st = std::sin(p.x[2]);
  const double L = std::sqrt(p.k[2] * p.k[2] + p.k[3] * p.k[3] / (st * st));
  const double b = L / p.k[0];
  Asymptote a;
  a.position_based = true;
  a.freq_ratio = 1.0 / p.k[0];
  a.s = {0.0, 0.0, 1.0};
  if (b > 0.0) {
    const double c = std::sqrt((1.0 - b / r) * (1.0 + b / r));
    a.theta_offset = std::asin(b / r) - (kM / b) * (1.0 - c) * (1.0 - c) / c;
  }
  return a;
}

std::optional<double> Schwarzschild::criticalAngle() const {
  return schwarzschildCriticalAngle(r_obs_);
}

}  // namespace relcam::physics
