#pragma once
// The aberration table: g(theta_obs) sampled over [0, pi] so that interpolation stays within an
// error budget, stored in a versioned binary file (docs/lut-format.md).
//
// Axes and sampling. [0, pi] is split into segments of one status (escaped, captured, trapped)
// at the edges (shadow edge theta_c, the warp's trapped cone), located by bisection or taken
// from the closed form; no interpolation crosses an edge. Escaped segments hold samples in a
// segment coordinate x: x = theta_obs, or x = -ln(edge - theta_obs) when the segment ends at an
// edge, where theta_src diverges like -ln|theta_obs - theta_c| and is nearly linear in x.
// Samples are placed by recursive bisection until the interpolant matches the map at every
// midpoint to within the budget, then checked at two further points per interval.
// Interpolation: linear (the paper) or monotone cubic Hermite on stored derivatives dy/dx
// (Fritsch-Carlson limiter). The frequency ratio is interpolated as ln(ratio).
// Errors: |theta_src| and |delta_phi| within budget_rad; ln(ratio) within kRatioBudget.
// Within kEdgeGuard of an edge the last interval is extrapolated linearly in x.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/ray.h"

namespace relcam::physics {

enum class Interpolation : std::uint8_t { kLinear = 0, kCubic = 1 };
enum class Sampling : std::uint8_t { kAdaptive = 0, kUniform = 1 };

[[nodiscard]] std::string_view interpolationName(Interpolation i);
[[nodiscard]] std::string_view samplingName(Sampling s);

/// Budget of ln(freq_ratio), i.e. of its relative error. Frames are stored as half-float EXR
/// (11-bit mantissa: relative step 2^-11 = 4.9e-4) and radiance scales up to ratio^4, so a ratio
/// error of 1e-4 moves a pixel by at most 4e-4, below one half-float step.
inline constexpr double kRatioBudget = 1e-4;
/// Distance to an edge (rad) inside which the table extrapolates instead of sampling.
inline constexpr double kEdgeGuard = 1e-9;

struct LutBuildOptions {
  double budget_rad = 1e-6;  ///< max |error| of theta_src and delta_phi, radians
  Interpolation interpolation = Interpolation::kCubic;
  Sampling sampling = Sampling::kAdaptive;
  std::uint32_t max_samples = 1u << 20;  ///< refuse to build beyond this many samples
  /// Informational: the pixel budget the radian budget was derived from (0 if given in rad).
  double budget_px = 0.0, fov_deg = 0.0;
  int width = 0;
};

/// Integrator tolerance derived from a table budget (design.md: every tolerance follows from one
/// error budget): 1e-4 of the budget, within [1e-13, 1e-9], so integration error and the noise
/// of the finite-difference derivatives stay far below the interpolation error.
[[nodiscard]] double toleranceForBudget(double budget_rad);

/// Radian budget for an error of `px` output pixels at `width` pixels across `fov_deg`.
[[nodiscard]] double pixelBudgetToRadians(double px, double fov_deg, int width);

struct LutSegment {
  double begin = 0.0, end = 0.0;  ///< theta_obs range, rad
  RayStatus status = RayStatus::kEscaped;
  std::uint8_t log_coord = 0;          ///< 1: x = -ln(end - theta_obs)
  std::uint32_t first = 0, count = 0;  ///< samples of an escaped segment
};

struct LutSample {
  double x = 0.0;  ///< segment coordinate
  double theta_obs = 0.0, theta_src = 0.0, delta_phi = 0.0, log_ratio = 0.0;
  double d_src = 0.0, d_phi = 0.0, d_log_ratio = 0.0;  ///< derivatives with respect to x
};

/// What the builder records about itself (the file header).
struct LutInfo {
  MetricParams params;
  std::string method;    ///< closed-form, rk4, dopri5, rkf78, dop853
  double tolerance = 0;  ///< integrator tolerance
  LutBuildOptions options;
  std::uint64_t evaluations = 0;  ///< map evaluations spent (build + check)
  std::uint32_t check_points = 0;
  double max_error_rad = 0;    ///< achieved max |error| at the check points
  double max_ratio_error = 0;  ///< achieved max |error| of ln(ratio)
  double build_ms = 0;
  std::string param_hash;  ///< cache key: hash of metric, parameters, method, budget
  std::string created_utc;
};

class AberrationTable {
 public:
  /// Builds a table of `map` (see the file comment).
  [[nodiscard]] static Expected<AberrationTable> build(const AberrationMap& map,
                                                       const LutBuildOptions& options);

  /// Interpolated map value; `slope` is filled for escaped rays.
  [[nodiscard]] RayResult eval(double theta_obs) const;

  [[nodiscard]] const LutInfo& info() const { return info_; }
  [[nodiscard]] const std::vector<LutSegment>& segments() const { return segments_; }
  [[nodiscard]] const std::vector<LutSample>& samples() const { return samples_; }

  /// Binary file (docs/lut-format.md); save() writes atomically.
  [[nodiscard]] std::vector<std::byte> serialize() const;
  [[nodiscard]] static Expected<AberrationTable> parse(std::span<const std::byte> bytes);
  [[nodiscard]] Expected<void> save(const std::filesystem::path& path) const;
  [[nodiscard]] static Expected<AberrationTable> load(const std::filesystem::path& path);
  /// Header as JSON text (what `relcam lut --info` prints).
  [[nodiscard]] std::string headerJson(int indent = 2) const;

  static constexpr std::uint32_t kFormatVersion = 1;
  static constexpr std::size_t kMaxFileBytes = std::size_t{1} << 30;

 private:
  LutInfo info_;
  std::vector<LutSegment> segments_;
  std::vector<LutSample> samples_;
};

/// Cache key of a table request: hex xxh3-64 of the canonical request string.
[[nodiscard]] std::string lutParamHash(const MetricParams& p, std::string_view method,
                                       double tolerance, const LutBuildOptions& o);

}  // namespace relcam::physics
