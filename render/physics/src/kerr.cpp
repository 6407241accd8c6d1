#include "relcam/physics/kerr.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {
constexpr double kM = 1.0;
constexpr double kPi = std::numbers::pi;
}  // namespace

double kerrOuterHorizon(double a) { return kM + std::sqrt((kM - a) * (kM + a)); }

double kerrDelta(double a, double r) {
  const double rp = kerrOuterHorizon(a);
  const double rm = a * a / rp;  // r_+ r_- = a^2, without the cancellation of M - sqrt(M^2 - a^2)
  return (r - rp) * (r - rm);
}

double kerrPolarPhotonOrbit(double a) {
  // p(r) = r^3 - 3 M r^2 + a^2 r + M a^2 is convex for r > M and p(3M) = 4 a^2 >= 0, so Newton
  // from r = 3M descends monotonically onto the largest root.
  const double a2 = a * a;
  double r = 3.0 * kM;
  for (int i = 0; i < 60; ++i) {
    const double p = ((r - 3.0 * kM) * r + a2) * r + kM * a2;
    const double dp = (3.0 * r - 6.0 * kM) * r + a2;
    const double step = p / dp;
    r -= step;
    if (std::abs(step) < 1e-16 * r) break;
  }
  return r;
}

double kerrCriticalAngle(double a, double r_obs) {
  const double rp = kerrPolarPhotonOrbit(a);
  const double a2 = a * a;
  const double kc = 2.0 * rp * (rp * rp + a2) / (rp - kM);
  const double delta = kerrDelta(a, r_obs);
  const double w = r_obs * r_obs + a2;
  const double s = std::sqrt(std::min(1.0, kc * delta / (w * w)));
  const double th = std::asin(s);
  return r_obs > rp ? kPi - th : th;
}

double kerrTwistOffset(double a, double r) {
  if (a == 0.0) return 0.0;
  const double root = std::sqrt((kM - a) * (kM + a));
  const double rm = kM - root;
  const double diff = 2.0 * root;  // r_+ - r_-
  // [a/(r_+ - r_-)] ln((r - r_+)/(r - r_-)) = [a/diff] log1p(-diff/(r - r_-)); limit -a/(r - M).
  const double logterm = diff > 1e-8 ? (a / diff) * std::log1p(-diff / (r - rm)) : -a / (r - kM);
  return std::atan(a / r) + logterm;
}

struct KerrAxis::Geometry {
  double r = 0, F = 0;
  double l[4] = {};      // covariant l_mu
  double dr[3] = {};     // d r / d x^i
  double dF[3] = {};     // d F / d x^i
  double dl[3][3] = {};  // dl[i][j] = d l_j / d x^i (spatial j = x, y, z)
};

KerrAxis::KerrAxis(double a, double r_obs, double tolerance)
    : a_(a), r_obs_(r_obs), r_plus_(kerrOuterHorizon(a)), r_photon_(kerrPolarPhotonOrbit(a)) {
  // Largest impact parameter of a pixel: sqrt(K) with K = (r^2 + a^2)^2 / Delta at theta = pi/2.
  const double delta = kerrDelta(a, r_obs);
  b_max_ = (r_obs * r_obs + a * a) / std::sqrt(delta);
  const double b_max = b_max_;
  // The direction still bends by ~ M b / r_m^2 beyond r_m.
  r_m_ = std::max({1000.0 * kM, 100.0 * b_max, 3.0 * std::sqrt(kM * b_max / tolerance)});
}

double KerrAxis::ksRadius(double x, double y, double z) const {
  const double a2 = a_ * a_;
  const double q = x * x + y * y + z * z - a2;
  const double D = std::sqrt(q * q + 4.0 * a2 * z * z);
  const double r2 = q >= 0.0 ? 0.5 * (q + D) : 2.0 * a2 * z * z / (D - q);
  return std::sqrt(r2);
}

void KerrAxis::geometry(const Vec4& X, bool derivatives, Geometry& g) const {
  const double x = X[1], y = X[2], z = X[3];
  const double a = a_, a2 = a * a;
  const double q = x * x + y * y + z * z - a2;
  const double D = std::sqrt(q * q + 4.0 * a2 * z * z);
  const double r2 = q >= 0.0 ? 0.5 * (q + D) : 2.0 * a2 * z * z / (D - q);
  const double r = std::sqrt(r2);
  const double r4 = r2 * r2;
  const double den = r4 + a2 * z * z;
  const double ra = r2 + a2;
  g.r = r;
  g.F = 2.0 * kM * r2 * r / den;
  g.l[0] = 1.0;
  g.l[1] = (r * x + a * y) / ra;
  g.l[2] = (r * y - a * x) / ra;
  g.l[3] = z / r;
  if (!derivatives) return;
  const double xs[3] = {x, y, z};
  for (int i = 0; i < 3; ++i) {
    g.dr[i] = (xs[i] * r2 + (i == 2 ? a2 * z : 0.0)) / (r * D);
  }
  const double den2 = den * den;
  for (int i = 0; i < 3; ++i) {
    g.dF[i] = 2.0 * kM * r2 *
              (g.dr[i] * (3.0 * a2 * z * z - r4) - (i == 2 ? 2.0 * a2 * z * r : 0.0)) / den2;
  }
  const double ra2 = ra * ra;
  for (int i = 0; i < 3; ++i) {
    const double dix = i == 0 ? 1.0 : 0.0, diy = i == 1 ? 1.0 : 0.0, diz = i == 2 ? 1.0 : 0.0;
    g.dl[i][0] =
        ((g.dr[i] * x + r * dix + a * diy) * ra - (r * x + a * y) * 2.0 * r * g.dr[i]) / ra2;
    g.dl[i][1] =
        ((g.dr[i] * y + r * diy - a * dix) * ra - (r * y - a * x) * 2.0 * r * g.dr[i]) / ra2;
    g.dl[i][2] = diz / r - z * g.dr[i] / r2;
  }
}

void KerrAxis::metric(const Vec4& x, Mat4& g) const {
  Geometry G;
  geometry(x, false, G);
  for (int m = 0; m < 4; ++m) {
    for (int n = 0; n < 4; ++n) {
      const double eta = m == n ? (m == 0 ? -1.0 : 1.0) : 0.0;
      g[m][n] = eta + G.F * G.l[m] * G.l[n];
    }
  }
}

void KerrAxis::inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const {
  Geometry G;
  geometry(x, dginv != nullptr, G);
  const double lu[4] = {-G.l[0], G.l[1], G.l[2], G.l[3]};  // l^mu
  for (int m = 0; m < 4; ++m) {
    for (int n = 0; n < 4; ++n) {
      const double eta = m == n ? (m == 0 ? -1.0 : 1.0) : 0.0;
      ginv[m][n] = eta - G.F * lu[m] * lu[n];
    }
  }
  if (dginv == nullptr) return;
  (*dginv)[0] = {};
  for (int i = 0; i < 3; ++i) {
    const double dlu[4] = {0.0, G.dl[i][0], G.dl[i][1], G.dl[i][2]};
    auto& d = (*dginv)[i + 1];
    for (int m = 0; m < 4; ++m) {
      for (int n = 0; n < 4; ++n) {
        d[m][n] = -(G.dF[i] * lu[m] * lu[n] + G.F * (dlu[m] * lu[n] + lu[m] * dlu[n]));
      }
    }
  }
}

void KerrAxis::hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const {
  Geometry G;
  geometry(x, true, G);
  // H = 1/2 [eta^{mu nu} k_mu k_nu - F L^2], L = l^mu k_mu.
  const double L = -k[0] + G.l[1] * k[1] + G.l[2] * k[2] + G.l[3] * k[3];
  const double FL = G.F * L;
  dHdk[0] = -k[0] + FL;
  dHdk[1] = k[1] - FL * G.l[1];
  dHdk[2] = k[2] - FL * G.l[2];
  dHdk[3] = k[3] - FL * G.l[3];
  dHdx[0] = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double dL = G.dl[i][0] * k[1] + G.dl[i][1] * k[2] + G.dl[i][2] * k[3];
    dHdx[i + 1] = -0.5 * G.dF[i] * L * L - FL * dL;
  }
}

Mat4 KerrAxis::observerTetrad() const {
  const double w = r_obs_ * r_obs_ + a_ * a_;
  const double F = 2.0 * kM * r_obs_ / w;
  const double s = std::sqrt(kerrDelta(a_, r_obs_) / w);  // sqrt(1 - F), 1 - F = Delta / w
  Mat4 e{};
  e[0] = {1.0 / s, 0, 0, 0};
  e[1] = {0, 1, 0, 0};
  e[2] = {0, 0, 1, 0};
  e[3] = {F / s, 0, 0, s};  // sqrt(1-F) (d_z + F/(1-F) d_t)
  return e;
}

Flight KerrAxis::classify(const PhasePoint& p, const Vec4& dxdl) const {
  Geometry G;
  geometry(p.x, true, G);
  const double rdot = G.dr[0] * dxdl[1] + G.dr[1] * dxdl[2] + G.dr[2] * dxdl[3];
  if (!std::isfinite(G.r) || G.r <= r_plus_ * (1.0 + 1e-9)) return Flight::kCaptured;
  if (G.r < r_photon_ && rdot < 0.0) return Flight::kCaptured;
  if (rdot > 0.0 && G.r >= r_m_ * (1.0 - 1e-12)) return Flight::kEscaped;
  return Flight::kContinue;
}

double KerrAxis::maxStep(const PhasePoint& p, const Vec4& dxdl) const {
  // As for Schwarzschild: 0.3 r near the hole, up to 0.3 r^2 / (10 b_max) far out.
  const double r = ksRadius(p.x[1], p.x[2], p.x[3]);
  const double speed = norm3(dxdl[1], dxdl[2], dxdl[3]);
  return 0.3 * r * std::max(1.0, r / (10.0 * (b_max_ + kM))) / std::max(speed, 1e-300);
}

double KerrAxis::escapeEvent(const PhasePoint& p) const {
  return ksRadius(p.x[1], p.x[2], p.x[3]) - r_m_;
}

Asymptote KerrAxis::asymptote(const PhasePoint& p) const {
  const double n = norm3(p.k[1], p.k[2], p.k[3]);
  Asymptote as;
  as.s = {p.k[1] / n, p.k[2] / n, p.k[3] / n};
  as.freq_ratio = 1.0 / p.k[0];
  return as;
}

std::optional<double> KerrAxis::criticalAngle() const { return kerrCriticalAngle(a_, r_obs_); }

}  // namespace relcam::physics
