#pragma once
// The general path: integrate the backward photon of one viewing direction through any
// Spacetime and read off (theta_src, delta_phi, freq_ratio, status).
//
// theta_src is unwrapped by tracking the signed polar angle of the ray's position in the
// meridional half-plane that contains it (that plane rotates for Kerr): when the ray passes
// through the axis the half-plane flips by pi and the signed angle runs on past 0 or pi.

#include "relcam/physics/integrator.h"
#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

/// Signed polar angle of a position about the axis a, in a tracked meridional half-plane.
class MeridianTracker {
 public:
  explicit MeridianTracker(double phi_pix) : psi_(phi_pix) {}
  /// Feed the next position (components along e1, e2, a). Positions must be dense enough that
  /// the half-plane turns by less than pi/2 between calls, except across the axis.
  void update(const Vec3& p);
  /// Unwrapped signed polar angle of the last position.
  [[nodiscard]] double polar() const { return v_; }
  /// Azimuth of the tracked half-plane, unwrapped.
  [[nodiscard]] double azimuth() const { return psi_; }
  /// Signed polar angle of direction `s`, on the branch nearest polar(), and its half-plane
  /// azimuth (unwrapped near azimuth()).
  void direction(const Vec3& s, double& polar, double& azimuth) const;

 private:
  double psi_;
  double v_ = 0.0;
};

/// Traces one ray; phi_pix is the pixel azimuth (0 for the axisymmetric maps).
[[nodiscard]] RayResult traceRay(const Spacetime& st, double theta_obs, const IntegratorConfig& cfg,
                                 double phi_pix = 0.0);

}  // namespace relcam::physics
