#pragma once
// Schwarzschild spacetime, static observer at r_obs > 2M; the axis a points radially outward
// (physics.md section 2). M = 1.
//
// Coordinates (t, r, th, ph). The observer sits on the equator at ph = 0 and every traced ray
// is launched in the equatorial plane (phi_pix = 0; the map is axisymmetric), so th stays pi/2
// and the swept azimuth ph is the unwrapped theta_src. Tetrad: e_0 = f^{-1/2} d_t,
// e1 = d_ph / r, e2 = -d_th / r, a = f^{1/2} d_r with f = 1 - 2M/r.
//
// Escape: r >= r_m moving outward, where the weak-field tail
//   theta_src = ph(r) + arcsin(b/r) - (M/b)(1 - c)^2/c,  c = sqrt(1 - b^2/r^2)
// is added; capture: r < 3M moving inward.

#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

/// theta_c: rays escape iff theta_obs < theta_c (stable form for all r_obs > 2M).
[[nodiscard]] double schwarzschildCriticalAngle(double r_obs);

/// Exact map through Legendre/Carlson elliptic integrals (Boost.Math R_F), radians.
/// Independent of the integrator; exact to about 1e-15 + 1e-16 |slope|.
[[nodiscard]] RayResult schwarzschildExactMap(double theta_obs, double r_obs);

class Schwarzschild final : public Spacetime {
 public:
  /// \param r_obs observer radius in units of M (> 2).
  /// \param tolerance target error of the read-off, rad: sets the cut-off radius r_m.
  explicit Schwarzschild(double r_obs, double tolerance = 1e-12);

  [[nodiscard]] std::string_view name() const override { return "schwarzschild"; }
  void metric(const Vec4& x, Mat4& g) const override;
  void inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const override;
  void hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const override;
  [[nodiscard]] Vec4 observerPosition() const override;
  [[nodiscard]] Mat4 observerTetrad() const override;
  [[nodiscard]] Flight classify(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double maxStep(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double lengthScale() const override { return r_obs_; }
  [[nodiscard]] Vec3 lensFramePosition(const Vec4& x) const override;
  [[nodiscard]] bool windsAroundLens() const override { return true; }
  [[nodiscard]] Asymptote asymptote(const PhasePoint& p) const override;
  [[nodiscard]] std::optional<double> criticalAngle() const override;

  /// Cut-off radius for a ray of impact parameter b.
  [[nodiscard]] double cutoffRadius(double b) const;
  /// r - r_m: crosses zero upward when the ray reaches the cut-off radius.
  [[nodiscard]] double escapeEvent(const PhasePoint& p) const override;

 private:
  double r_obs_;
  double tolerance_;
};

}  // namespace relcam::physics
