#pragma once
// The Spacetime interface: what the geodesic tracer needs from a metric and its observer.
//
// Conventions (physics.md section 0):
//  * Coordinates x^mu, mu = 0..3, x^0 = t. Signature (-,+,+,+), G = c = M = 1.
//  * Photons are traced as Hamiltonian flow: H = 1/2 g^{mu nu} k_mu k_nu,
//    dx^mu/dl = dH/dk_mu, dk_mu/dl = -dH/dx^mu. k is stored covariant (lower index).
//  * The observer's tetrad is e[a][mu], a = 0 the four-velocity, a = 1, 2 the transverse
//    axes e1, e2 and a = 3 the case's axis a, with e2 = a x e1 (right-handed (e1, e2, a)).
//  * The backward ray for the viewing direction n is k^mu = -e_0 + n^i e_i (past-directed,
//    moving spatially along n), lowered with g_{mu nu}; on shell H = 0.

#include <array>
#include <optional>
#include <string_view>

namespace relcam::physics {

using Vec3 = std::array<double, 3>;
using Vec4 = std::array<double, 4>;
using Mat4 = std::array<Vec4, 4>;

/// A point of photon phase space: position x^mu and covariant momentum k_mu.
struct PhasePoint {
  Vec4 x{};
  Vec4 k{};
};

/// What the stopping test says about a ray in flight.
enum class Flight { kContinue, kEscaped, kCaptured, kTrapped };

/// Read-off of an escaped ray in the distant scene's rest frame.
struct Asymptote {
  /// Direction toward the source, components along (e1, e2, a) of the scene frame.
  Vec3 s{};
  /// nu_obs / nu_src.
  double freq_ratio = 1.0;
  /// When true, theta_src is the tracked polar angle of the *position* plus `theta_offset`
  /// (the analytic weak-field tail); `s` is then used only for the azimuth.
  bool position_based = false;
  double theta_offset = 0.0;
};

class Spacetime {
 public:
  virtual ~Spacetime() = default;

  [[nodiscard]] virtual std::string_view name() const = 0;

  /// Covariant metric g_{mu nu}(x).
  virtual void metric(const Vec4& x, Mat4& g) const = 0;
  /// Inverse metric g^{mu nu}(x) and, when `dginv` is not null, its analytic partial
  /// derivatives (*dginv)[alpha][mu][nu] = d g^{mu nu} / d x^alpha.
  virtual void inverseMetric(const Vec4& x, Mat4& ginv, std::array<Mat4, 4>* dginv) const = 0;
  /// dH/dx^alpha and dH/dk_mu. The default contracts inverseMetric(); metrics override it with
  /// an equivalent cheaper form (tests check the two agree).
  virtual void hamiltonianGradient(const Vec4& x, const Vec4& k, Vec4& dHdx, Vec4& dHdk) const;
  /// H = 1/2 g^{mu nu} k_mu k_nu.
  [[nodiscard]] double hamiltonian(const Vec4& x, const Vec4& k) const;

  /// Observer event x^mu.
  [[nodiscard]] virtual Vec4 observerPosition() const = 0;
  /// Observer tetrad e[a][mu] (see the file comment for the order).
  [[nodiscard]] virtual Mat4 observerTetrad() const = 0;
  /// Backward photon for the viewing direction (theta_obs, phi_pix), radians.
  [[nodiscard]] PhasePoint backwardRay(double theta_obs, double phi_pix) const;
  /// Where integration starts: backwardRay() by default; a metric may move the start along the
  /// straight line through a region it knows to be flat (the warp bubble's interior).
  [[nodiscard]] virtual PhasePoint launch(double theta_obs, double phi_pix) const {
    return backwardRay(theta_obs, phi_pix);
  }

  /// Stopping test, called after every accepted step. `dxdl` is dx^mu/dl at `p`.
  [[nodiscard]] virtual Flight classify(const PhasePoint& p, const Vec4& dxdl) const = 0;
  /// Largest affine step allowed at `p` (default: unlimited).
  [[nodiscard]] virtual double maxStep(const PhasePoint& p, const Vec4& dxdl) const;
  /// Event function for landing the ray exactly on the cut-off sphere: negative inside, crossing
  /// zero upward where read-off happens (default: no event).
  [[nodiscard]] virtual double escapeEvent(const PhasePoint& p) const {
    (void)p;
    return -1.0;
  }
  /// A typical affine length for the first step.
  [[nodiscard]] virtual double lengthScale() const = 0;

  /// Position relative to the lens centre, as components along (e1, e2, a). Used to unwrap
  /// theta_src for rays that wind around a hole.
  [[nodiscard]] virtual Vec3 lensFramePosition(const Vec4& x) const = 0;
  /// True when the observer sits off the lens centre and rays can wind (Schwarzschild, Kerr).
  [[nodiscard]] virtual bool windsAroundLens() const = 0;
  /// Read-off of an escaped ray (call only after classify() returned kEscaped).
  [[nodiscard]] virtual Asymptote asymptote(const PhasePoint& p) const = 0;

  /// Closed-form escape edge theta_c (rays escape iff theta_obs < theta_c), when one exists.
  [[nodiscard]] virtual std::optional<double> criticalAngle() const { return std::nullopt; }
};

}  // namespace relcam::physics
