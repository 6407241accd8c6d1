#include "relcam/physics/minkowski.h"

#include <cmath>

namespace relcam::physics {

double dopplerFactor(double beta) {
  // 1 - beta and 1 + beta are exact or correctly rounded; their ratio is correctly rounded.
  return std::sqrt((1.0 + beta) / (1.0 - beta));
}

RayResult specialRelativityMap(double theta_obs, double doppler_d) {
  const double s = std::sin(0.5 * theta_obs), c = std::cos(0.5 * theta_obs);
  RayResult r;
  r.status = RayStatus::kEscaped;
  r.theta_src = 2.0 * std::atan2(doppler_d * s, c);
  r.delta_phi = 0.0;
  r.freq_ratio = doppler_d / (c * c + doppler_d * doppler_d * s * s);
  return r;
}

double specialRelativitySlope(double theta_obs, double doppler_d) {
  // d/dtheta [2 atan2(D s, c)] = D / (c^2 + D^2 s^2): the Doppler ratio (conformal map).
  return specialRelativityMap(theta_obs, doppler_d).freq_ratio;
}

BoostedMinkowski::BoostedMinkowski(double beta)
    : beta_(beta), gamma_(1.0 / std::sqrt((1.0 - beta) * (1.0 + beta))) {}

void BoostedMinkowski::metric(const Vec4& x, Mat4& g) const {
  (void)x;
  g = {};
  g[0][0] = -1.0;
  g[1][1] = g[2][2] = g[3][3] = 1.0;
}

void BoostedMinkowski::inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const {
  metric(x, ginv);
  if (dginv != nullptr) *dginv = {};
}

void BoostedMinkowski::hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx,
                                           Vec4& dHdk) const {
  (void)x;
  dHdx = {0, 0, 0, 0};
  dHdk = {-k[0], k[1], k[2], k[3]};
}

Mat4 BoostedMinkowski::observerTetrad() const {
  Mat4 e{};
  e[0] = {gamma_, gamma_ * beta_, 0, 0};  // four-velocity
  e[1] = {0, 0, 1, 0};                    // e1 = d_y
  e[2] = {0, 0, 0, 1};                    // e2 = d_z
  e[3] = {gamma_ * beta_, gamma_, 0, 0};  // axis a: boosted d_x
  return e;
}

Flight BoostedMinkowski::classify(const PhasePoint& p, const Vec4& dxdl) const {
  (void)p;
  (void)dxdl;
  return Flight::kEscaped;  // flat everywhere: the first point is already in the far zone
}

Asymptote BoostedMinkowski::asymptote(const PhasePoint& p) const {
  // Backward ray: spatial k^i = k_i points along the ray's travel, toward the source.
  const double norm = std::sqrt(p.k[1] * p.k[1] + p.k[2] * p.k[2] + p.k[3] * p.k[3]);
  Asymptote a;
  a.s = {p.k[2] / norm, p.k[3] / norm, p.k[1] / norm};
  a.freq_ratio = 1.0 / p.k[0];
  return a;
}

}  // namespace relcam::physics
