#pragma once
// Special relativity: an observer moving with velocity beta along the axis a = +x through a
// static scene in flat space (physics.md section 1).
//
// theta_obs is measured in the observer's frame from the velocity to the viewing direction n
// (toward the source); theta_src is the same direction in the scene's frame. Stars crowd
// forward: cos theta_src = (cos theta_obs - beta) / (1 - beta cos theta_obs).
// Stable form used here: theta_src = 2 atan2(D sin(theta_obs/2), cos(theta_obs/2)) with the
// Doppler factor D = sqrt((1+beta)/(1-beta)), and nu_obs/nu_src = D / (cos^2(theta_obs/2) +
// D^2 sin^2(theta_obs/2)), which lies in [1/D, D].

#include <string_view>

#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

/// D = sqrt((1+beta)/(1-beta)), computed from 1 - beta (exact in binary for beta >= 1/2),
/// never through 1 - beta^2.
[[nodiscard]] double dopplerFactor(double beta);

/// Closed-form special-relativistic aberration and Doppler ratio for Doppler factor D.
/// theta_obs in [0, pi] radians. Exact to a few ulp for every D (no cancellation).
[[nodiscard]] RayResult specialRelativityMap(double theta_obs, double doppler_d);

/// dtheta_src/dtheta_obs of the closed form (equals the frequency ratio: the map is conformal).
[[nodiscard]] double specialRelativitySlope(double theta_obs, double doppler_d);

/// Flat spacetime in Cartesian (t, x, y, z) seen by an observer boosted along +x. Rays are
/// straight; this spacetime exists to check the general tracer against the closed form.
class BoostedMinkowski final : public Spacetime {
 public:
  explicit BoostedMinkowski(double beta);

  [[nodiscard]] std::string_view name() const override { return "minkowski"; }
  void metric(const Vec4& x, Mat4& g) const override;
  void inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const override;
  void hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const override;
  [[nodiscard]] Vec4 observerPosition() const override { return {0, 0, 0, 0}; }
  [[nodiscard]] Mat4 observerTetrad() const override;
  [[nodiscard]] Flight classify(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double lengthScale() const override { return 1.0; }
  [[nodiscard]] Vec3 lensFramePosition(const Vec4& x) const override { return {x[2], x[3], x[1]}; }
  [[nodiscard]] bool windsAroundLens() const override { return false; }
  [[nodiscard]] Asymptote asymptote(const PhasePoint& p) const override;

 private:
  double beta_;
  double gamma_;
};

}  // namespace relcam::physics
