#include "relcam/physics/spacetime.h"

#include <cmath>
#include <limits>

#include "relcam/physics/ray.h"

namespace relcam::physics {

std::string_view rayStatusName(RayStatus s) {
  switch (s) {
    case RayStatus::kEscaped: return "escaped";
    case RayStatus::kCaptured: return "captured";
    case RayStatus::kTrapped: return "trapped";
  }
  return "trapped";
}

void Spacetime::hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const {
  Mat4 ginv;
  std::array<Mat4, 4> dginv;
  inverseMetric(x, ginv, &dginv);
  for (int mu = 0; mu < 4; ++mu) {
    double s = 0.0;
    for (int nu = 0; nu < 4; ++nu) s += ginv[mu][nu] * k[nu];
    dHdk[mu] = s;
  }
  for (int al = 0; al < 4; ++al) {
    double s = 0.0;
    for (int mu = 0; mu < 4; ++mu) {
      for (int nu = 0; nu < 4; ++nu) s += dginv[al][mu][nu] * k[mu] * k[nu];
    }
    dHdx[al] = 0.5 * s;
  }
}

double Spacetime::hamiltonian(const Vec4& x, const Vec4& k) const {
  Mat4 ginv;
  inverseMetric(x, ginv, nullptr);
  double h = 0.0;
  for (int mu = 0; mu < 4; ++mu) {
    for (int nu = 0; nu < 4; ++nu) h += ginv[mu][nu] * k[mu] * k[nu];
  }
  return 0.5 * h;
}

double Spacetime::maxStep(const PhasePoint& p, const Vec4& dxdl) const {
  (void)p;
  (void)dxdl;
  return std::numeric_limits<double>::infinity();
}

PhasePoint Spacetime::backwardRay(double theta_obs, double phi_pix) const {
  const Mat4 e = observerTetrad();
  const double st = std::sin(theta_obs), ct = std::cos(theta_obs);
  const double n1 = st * std::cos(phi_pix), n2 = st * std::sin(phi_pix), na = ct;
  Vec4 kup{};
  for (int mu = 0; mu < 4; ++mu) {
    kup[mu] = -e[0][mu] + n1 * e[1][mu] + n2 * e[2][mu] + na * e[3][mu];
  }
  PhasePoint p;
  p.x = observerPosition();
  Mat4 g;
  metric(p.x, g);
  for (int mu = 0; mu < 4; ++mu) {
    double s = 0.0;
    for (int nu = 0; nu < 4; ++nu) s += g[mu][nu] * kup[nu];
    p.k[mu] = s;
  }
  return p;
}

}  // namespace relcam::physics
