#pragma once
// The metric and observer a map is computed for, exactly as physics.md defines them.
// G = c = M = 1; lengths in units of M (Schwarzschild and Kerr) or of the bubble radius scale
// (Alcubierre: R and 1/sigma are lengths in the same units).

#include <string>
#include <string_view>

#include "relcam/common/error.h"

namespace relcam::physics {

enum class MetricKind {
  kMinkowski,      ///< flat space, observer boosted with velocity beta along +a
  kSchwarzschild,  ///< static observer at r_obs > 2M; a points radially outward
  kKerr,           ///< static observer on the spin axis at r_obs > r_+; a = +z (spin axis)
  kAlcubierre,     ///< observer at the warp bubble's centre; a = direction of motion
};

struct MetricParams {
  MetricKind kind = MetricKind::kMinkowski;
  double beta = 0.0;    ///< Minkowski: observer speed v/c, |beta| < 1
  double r_obs = 10.0;  ///< Schwarzschild/Kerr: observer radius, units of M
  double a = 0.0;       ///< Kerr: spin parameter a/M, |a| <= 1
  double v = 0.0;       ///< Alcubierre: bubble speed v/c (may exceed 1; v >= 0)
  double sigma = 8.0;   ///< Alcubierre: wall sharpness, 1/length
  double radius = 1.0;  ///< Alcubierre: bubble radius R, length

  [[nodiscard]] static MetricParams minkowski(double beta) {
    MetricParams p;
    p.kind = MetricKind::kMinkowski;
    p.beta = beta;
    return p;
  }
  [[nodiscard]] static MetricParams schwarzschild(double r_obs) {
    MetricParams p;
    p.kind = MetricKind::kSchwarzschild;
    p.r_obs = r_obs;
    return p;
  }
  [[nodiscard]] static MetricParams kerr(double a, double r_obs) {
    MetricParams p;
    p.kind = MetricKind::kKerr;
    p.a = a;
    p.r_obs = r_obs;
    return p;
  }
  [[nodiscard]] static MetricParams alcubierre(double v, double sigma = 8.0, double radius = 1.0) {
    MetricParams p;
    p.kind = MetricKind::kAlcubierre;
    p.v = v;
    p.sigma = sigma;
    p.radius = radius;
    return p;
  }

  /// Checks the domain of every parameter of this kind; the message names the option.
  [[nodiscard]] Expected<void> validate() const;
  /// Short canonical description, e.g. "schwarzschild r_obs=10"; %.17g for each number.
  [[nodiscard]] std::string describe() const;
};

[[nodiscard]] std::string_view metricKindName(MetricKind k);
[[nodiscard]] Expected<MetricKind> parseMetricKind(std::string_view name);

}  // namespace relcam::physics
