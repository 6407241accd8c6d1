#pragma once
// Per-ray results of the generalized aberration map g: viewing direction -> panorama direction.
//
// Conventions (physics.md section 0): theta_obs is the polar angle of the viewing direction n
// (toward where the light appears to come from) measured from the case's axis a in the
// observer's tetrad, in radians. theta_src is the polar angle of the asymptotic source direction s
// in the distant scene's rest frame, unwrapped (it may exceed pi for rays that wind around a
// hole). delta_phi is the azimuthal twist (s lies at azimuth phi_pix + delta_phi), radians.
// freq_ratio = nu_obs / nu_src. Units G = c = M = 1.

#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>

namespace relcam::physics {

/// How a backward ray ended.
enum class RayStatus : std::uint8_t {
  kEscaped = 0,   ///< reached the flat far zone: theta_src, delta_phi and freq_ratio are valid
  kCaptured = 1,  ///< fell into the hole (crossed inside the photon sphere moving inward)
  kTrapped = 2,   ///< piled up at a horizon or exhausted its work budget (warp rear cone)
};

[[nodiscard]] std::string_view rayStatusName(RayStatus s);

/// The map's value for one viewing polar angle.
struct RayResult {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  double theta_src = kNaN;   ///< radians, unwrapped
  double delta_phi = kNaN;   ///< radians
  double freq_ratio = kNaN;  ///< nu_obs / nu_src, dimensionless
  RayStatus status = RayStatus::kTrapped;
  double slope = kNaN;  ///< dtheta_src/dtheta_obs where the producer knows it (tables)

  // Diagnostics of the numerical path (zero for closed forms).
  std::uint32_t steps = 0;         ///< accepted integrator steps
  std::uint32_t rejected = 0;      ///< rejected integrator steps
  std::uint32_t rhs_evals = 0;     ///< right-hand-side evaluations
  double hamiltonian_drift = 0.0;  ///< max |H| seen along the ray (H = 0 exactly on shell)
  double conserved_drift = 0.0;    ///< max relative drift of the Killing energy k_t

  [[nodiscard]] bool escaped() const { return status == RayStatus::kEscaped; }

  /// A ray that did not escape carries NaN in its value fields.
  static RayResult notEscaped(RayStatus s) {
    RayResult r;
    r.status = s;
    return r;
  }
};

}  // namespace relcam::physics
