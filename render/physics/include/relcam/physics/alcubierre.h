#pragma once
// Alcubierre warp bubble, observer at the bubble centre (physics.md section 4). The axis a is
// the direction of motion +x; v = bubble speed (may exceed 1); the wall shape is
//   f(r) = [tanh(sigma (r + R)) - tanh(sigma (r - R))] / (2 tanh(sigma R)).
// Comoving coordinates (t, xi, y, z), xi = x - v t, in ADM form with lapse 1 and shift
// w = v (1 - f(r_s)): H = 1/2 [-(k_t - w k_xi)^2 + |k|^2]. The observer's tetrad is
// (d_t, d_y, d_z, d_xi) = (e_0, e1, e2, a).
// Numerical musts: spatial steps are capped at 0.5/sigma in the wall; for sigma R > 20 the ray
// starts on the straight line at r = R - 20/sigma; a ray whose Eulerian energy E = k_t - w k_xi
// exceeds 1e12 (ratio < 1e-12) is flagged trapped. Escape once r_s is past the wall by the
// distance where v f < tolerance/100 and the ray moves outward; there
// nu_obs/nu_src = 1/(k_t - v k_xi).

#include <array>
#include <span>

#include "relcam/physics/integrator.h"
#include "relcam/physics/ray.h"
#include "relcam/physics/spacetime.h"

namespace relcam::physics {

class Alcubierre final : public Spacetime {
 public:
  /// \param v bubble speed v/c (>= 0).  \param sigma wall sharpness, 1/length.
  /// \param radius bubble radius R, length.  \param tolerance target read-off error, rad.
  Alcubierre(double v, double sigma, double radius, double tolerance = 1e-12);

  [[nodiscard]] std::string_view name() const override { return "alcubierre"; }
  void metric(const Vec4& x, Mat4& g) const override;
  void inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const override;
  void hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const override;
  [[nodiscard]] Vec4 observerPosition() const override { return {0, 0, 0, 0}; }
  [[nodiscard]] Mat4 observerTetrad() const override;
  [[nodiscard]] PhasePoint launch(double theta_obs, double phi_pix) const override;
  [[nodiscard]] Flight classify(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double maxStep(const PhasePoint& p, const Vec4& dxdl) const override;
  [[nodiscard]] double escapeEvent(const PhasePoint& p) const override;
  [[nodiscard]] double lengthScale() const override { return 1.0 / sigma_; }
  [[nodiscard]] Vec3 lensFramePosition(const Vec4& x) const override { return {x[2], x[3], x[1]}; }
  [[nodiscard]] bool windsAroundLens() const override { return false; }
  [[nodiscard]] Asymptote asymptote(const PhasePoint& p) const override;

  /// Wall shape f(r) and its derivative f'(r) (exposed for tests).
  void shape(double r, double& f, double& fp) const;
  [[nodiscard]] double escapeRadius() const { return r_esc_; }

  /// Eulerian energy E = k_t - w k_xi at which a ray is flagged trapped.
  static constexpr double kTrapEnergy = 1e12;

 private:
  double v_;
  double sigma_;
  double radius_;
  double inv_2tanh_;
  double r_esc_;
};

/// The reduced path for the warp: every ray stays in the plane (a, n); physics.md's
/// independent coordinate-time form (xi, y, (cos psi, sin psi), ln eps), integrated backward in
/// t, with the same step cap, straight-line start, trap (ratio < 1e-12) and escape rules as
/// Alcubierre (the affine Hamiltonian form, which stays the general path and the check).
class AlcubierrePlane {
 public:
  AlcubierrePlane(double v, double sigma, double radius, double tolerance = 1e-12);
  [[nodiscard]] RayResult eval(double theta_obs, const IntegratorConfig& cfg) const;
  /// eval for many rays at once (out.size() == theta_obs.size()), in the integrator's lanes:
  /// the same results, about twice the throughput.
  void evalMany(std::span<const double> theta_obs, std::span<RayResult> out,
                const IntegratorConfig& cfg) const;

 private:
  [[nodiscard]] std::array<double, 5> start(double theta_obs, double& h0) const;
  [[nodiscard]] RayResult finish(Flight fl, const std::array<double, 5>& y,
                                 const IntegrationStats& st) const;

  double v_, sigma_, radius_, tanh_sr_, r_esc_;
};

}  // namespace relcam::physics
