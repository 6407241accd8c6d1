#include "relcam/physics/alcubierre.h"

#include <algorithm>
#include <cmath>

#include "relcam/physics/norm.h"

namespace relcam::physics {
namespace {

/// sech^2(x) without overflow: 4 e^{-2|x|} / (1 + e^{-2|x|})^2.
double sech2(double x) {
  const double e = std::exp(-2.0 * std::abs(x));
  const double d = 1.0 + e;
  return 4.0 * e / (d * d);
}

}  // namespace

Alcubierre::Alcubierre(double v, double sigma, double radius, double tolerance)
    : v_(v), sigma_(sigma), radius_(radius), inv_2tanh_(0.5 / std::tanh(sigma * radius)) {
  // Beyond the wall f ~ e^{-2 sigma (r - R)} / tanh(sigma R) and the remaining deflection is
  // ~ v f: stop where v f < tolerance / 100.
  const double need =
      std::log(std::max(1.0, 100.0 * std::max(v, 1e-3) * 2.0 * inv_2tanh_ / tolerance));
  r_esc_ = radius + std::max(2.0, 0.5 * need) / sigma;
}

void Alcubierre::shape(double r, double& f, double& fp) const {
  const double s = sigma_, R = radius_;
  f = (std::tanh(s * (r + R)) - std::tanh(s * (r - R))) * inv_2tanh_;
  fp = s * (sech2(s * (r + R)) - sech2(s * (r - R))) * inv_2tanh_;
}

void Alcubierre::metric(const Vec4& x, Mat4& g) const {
  const double r = norm3(x[1], x[2], x[3]);
  double f, fp;
  shape(r, f, fp);
  const double w = v_ * (1.0 - f);
  g = {};
  g[0][0] = -1.0 + w * w;
  g[0][1] = g[1][0] = w;
  g[1][1] = g[2][2] = g[3][3] = 1.0;
}

void Alcubierre::inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const {
  const double r = norm3(x[1], x[2], x[3]);
  double f, fp;
  shape(r, f, fp);
  const double w = v_ * (1.0 - f);
  ginv = {};
  ginv[0][0] = -1.0;
  ginv[0][1] = ginv[1][0] = w;
  ginv[1][1] = 1.0 - w * w;
  ginv[2][2] = ginv[3][3] = 1.0;
  if (dginv == nullptr) return;
  *dginv = {};
  if (r == 0.0) return;  // grad f = 0 at the centre
  for (int i = 1; i < 4; ++i) {
    const double dw = -v_ * fp * x[i] / r;
    auto& d = (*dginv)[i];
    d[0][1] = d[1][0] = dw;
    d[1][1] = -2.0 * w * dw;
  }
}

void Alcubierre::hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const {
  const double r = norm3(x[1], x[2], x[3]);
  double f, fp;
  shape(r, f, fp);
  const double w = v_ * (1.0 - f);
  const double E = k[0] - w * k[1];  // Eulerian energy
  dHdk = {-E, E * w + k[1], k[2], k[3]};
  dHdx[0] = 0.0;
  if (r == 0.0) {
    dHdx[1] = dHdx[2] = dHdx[3] = 0.0;
    return;
  }
  const double c = E * k[1] * (-v_ * fp / r);  // E k_xi d_i w = E k_xi (-v f' x_i / r)
  dHdx[1] = c * x[1];
  dHdx[2] = c * x[2];
  dHdx[3] = c * x[3];
}

Mat4 Alcubierre::observerTetrad() const {
  Mat4 e{};
  e[0] = {1, 0, 0, 0};
  e[1] = {0, 0, 1, 0};
  e[2] = {0, 0, 0, 1};
  e[3] = {0, 1, 0, 0};
  return e;
}

PhasePoint Alcubierre::launch(double theta_obs, double phi_pix) const {
  PhasePoint p = backwardRay(theta_obs, phi_pix);
  const double sr = sigma_ * radius_;
  if (sr > 20.0) {
    // The interior r < R - 20/sigma is flat to e^-40: move along the straight line (unit speed:
    // dx/dl = k_i there, |k_i| = 1).
    const double d = radius_ - 20.0 / sigma_;
    for (int i = 1; i < 4; ++i) p.x[i] = d * p.k[i];
    p.x[0] = -d;
  }
  return p;
}

Flight Alcubierre::classify(const PhasePoint& p, const Vec4& dxdl) const {
  const double r = norm3(p.x[1], p.x[2], p.x[3]);
  double f, fp;
  shape(r, f, fp);
  const double E = p.k[0] - v_ * (1.0 - f) * p.k[1];
  if (!std::isfinite(E) || E > kTrapEnergy) return Flight::kTrapped;
  const double outward = p.x[1] * dxdl[1] + p.x[2] * dxdl[2] + p.x[3] * dxdl[3];
  if (r >= r_esc_ * (1.0 - 1e-12) && outward > 0.0) return Flight::kEscaped;
  return Flight::kContinue;
}

double Alcubierre::maxStep(const PhasePoint& p, const Vec4& dxdl) const {
  // Spatial step <= 0.5/sigma inside the wall, and never long enough to jump into it from
  // outside: max(0.5/sigma, |r - R| - 3/sigma).
  const double r = norm3(p.x[1], p.x[2], p.x[3]);
  const double cap = std::max(0.5 / sigma_, std::abs(r - radius_) - 3.0 / sigma_);
  const double speed = norm3(dxdl[1], dxdl[2], dxdl[3]);
  return cap / std::max(speed, 1e-300);
}

double Alcubierre::escapeEvent(const PhasePoint& p) const {
  return norm3(p.x[1], p.x[2], p.x[3]) - r_esc_;
}

Asymptote Alcubierre::asymptote(const PhasePoint& p) const {
  const double n = norm3(p.k[1], p.k[2], p.k[3]);
  Asymptote a;
  a.s = {p.k[2] / n, p.k[3] / n, p.k[1] / n};
  a.freq_ratio = 1.0 / (p.k[0] - v_ * p.k[1]);  // k_t in the star frame is k_t - v k_xi
  return a;
}

}  // namespace relcam::physics
