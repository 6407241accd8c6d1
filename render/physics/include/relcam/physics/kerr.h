#pragma once
// Kerr spacetime, static observer on the spin axis at r_obs > r_+ (physics.md section 3).
// M = 1, spin a in [-1, 1], spin along +z for a > 0; the case's axis a is +z.
//
// Cartesian ingoing Kerr-Schild coordinates (t, x, y, z), regular on the axis and at the
// horizon: g = eta + F l l, F = 2 M r^3 / (r^4 + a^2 z^2),
//   l_mu = (1, (r x + a y)/(r^2 + a^2), (r y - a x)/(r^2 + a^2), z / r),
//   r^2 = [rho^2 - a^2 + sqrt((rho^2 - a^2)^2 + 4 a^2 z^2)] / 2.
// Tetrad at (0, 0, r_obs): e_0 = (1-F)^{-1/2} d_t, e1 = d_x, e2 = d_y,
// a = (1-F)^{1/2} (d_z + F/(1-F) d_t). delta_phi is reported in this KS frame, so it tends to 0
// as theta_obs -> 0 and is negative for a > 0 (images rotate with the hole).
// Capture: r < r_p (the L_z = 0 spherical photon orbit) moving inward. Escape: r >= r_m moving
// outward; s = k_i / |k_i| there.

#include <memory>

#include "relcam/physics/integrator.h"
#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

/// Outer horizon r_+ = M + sqrt(M^2 - a^2).
[[nodiscard]] double kerrOuterHorizon(double a);
/// Delta = r^2 - 2Mr + a^2, formed as (r - r_+)(r - r_-) so it keeps its digits near the
/// horizon.
[[nodiscard]] double kerrDelta(double a, double r);
/// Radius of the L_z = 0 spherical photon orbit: largest root of r^3 - 3Mr^2 + a^2 r + M a^2.
[[nodiscard]] double kerrPolarPhotonOrbit(double a);
/// Escape edge for the on-axis static observer: rays escape iff theta_obs < theta_c.
[[nodiscard]] double kerrCriticalAngle(double a, double r_obs);
/// h(r) = atan(a/r) + [a/(r_+ - r_-)] ln((r - r_+)/(r - r_-)): BL-to-KS azimuth offset.
[[nodiscard]] double kerrTwistOffset(double a, double r);

class KerrAxis final : public Spacetime {
 public:
  /// \param a spin a/M, |a| <= 1.  \param r_obs observer radius (> r_+), units of M.
  /// \param tolerance target read-off error, rad: sets the cut-off radius.
  KerrAxis(double a, double r_obs, double tolerance = 1e-12);

  [[nodiscard]] std::string_view name() const override { return "kerr"; }
  void metric(const Vec4& x, Mat4& g) const override;
  void inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const override;
  void hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const override;
  [[nodiscard]] Vec4 observerPosition() const override { return {0.0, 0.0, 0.0, r_obs_}; }
  [[nodiscard]] Mat4 observerTetrad() const override;
  [[nodiscard]] Flight classify(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double maxStep(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double escapeEvent(const PhasePoint& p) const override;
  [[nodiscard]] double lengthScale() const override { return r_obs_; }
  [[nodiscard]] Vec3 lensFramePosition(const Vec4& x) const override { return {x[1], x[2], x[3]}; }
  [[nodiscard]] bool windsAroundLens() const override { return true; }
  [[nodiscard]] Asymptote asymptote(const PhasePoint& p) const override;
  [[nodiscard]] std::optional<double> criticalAngle() const override;

  /// Kerr-Schild radius r(x, y, z) (exposed for tests).
  [[nodiscard]] double ksRadius(double x, double y, double z) const;
  [[nodiscard]] double cutoffRadius() const { return r_m_; }

 private:
  struct Geometry;
  void geometry(const Vec4& x, bool derivatives, Geometry& g) const;

  double a_;
  double r_obs_;
  double r_plus_;
  double r_photon_;
  double r_m_;
  double b_max_ = 0.0;  ///< largest impact parameter of any pixel
};

/// The reduced path for the on-axis Kerr observer (physics.md section 3, cure (i)): Mino time
/// tau with u = 1/r and the signed polar angle v of the rotating meridional plane, in
/// second-order form
///   u'' = S'(u)/2,  S(u) = (1 + a^2 u^2)^2 - K u^2 (1 - 2Mu + a^2 u^2),
///   v'' = -a^2 sin v cos v,  phi_BL' = -2 M a u / (1 - 2Mu + a^2 u^2),
/// with u(0) = 1/r_o, u'(0) = -u_o^2 (r_o^2 + a^2) cos(theta_obs), v(0) = 0,
/// v'(0) = sqrt(K), K = (r_o^2 + a^2)^2 sin^2(theta_obs) / Delta_o (k_t = 1). No turning-point
/// logic, no axis singularity, and r = infinity is the regular point u = 0, where the
/// integrator lands exactly: theta_src = v there (no cut-off radius, no tail), and
/// delta_phi = phi_BL - h(r_o) in the Kerr-Schild frame.
class KerrMino {
 public:
  KerrMino(double a, double r_obs);
  [[nodiscard]] RayResult eval(double theta_obs, const IntegratorConfig& cfg) const;

 private:
  double a_, r_obs_, u_photon_, u_plus_, twist_offset_, ratio_;
};

/// The on-axis Kerr map from physics.md's closed form: the Mino-time integrals
///   tau_tot = int du / sqrt(S(u)),  phi_BL = -int 2 M a u du / ((1 - 2Mu + a^2 u^2) sqrt(S(u)))
/// along the path (0..u_o outgoing; 0..u_t and u_o..u_t around the turning point u_t, with
/// u = u_t - s^2 and S(u)/s^2 expanded exactly about u_t, so the integrands stay smooth),
/// evaluated by tanh-sinh quadrature (Boost.Math), then
///   theta_src = am(sqrt(K) tau | a^2/K) (K > a^2), arcsin((sqrt(K)/a) sn(a tau | K/a^2))
///   (K < a^2), sqrt(K) tau (a = 0), with Boost.Math's Jacobi functions, and
///   delta_phi = phi_BL - h(r_o).
/// Independent of every ODE path; the tests compare it with the Mino and Kerr-Schild tracers.
class KerrQuadrature {
 public:
  KerrQuadrature(double a, double r_obs);
  ~KerrQuadrature();
  KerrQuadrature(KerrQuadrature&&) noexcept;
  KerrQuadrature& operator=(KerrQuadrature&&) noexcept;
  [[nodiscard]] RayResult eval(double theta_obs) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace relcam::physics
