#pragma once
// The generalized aberration map g(theta_obs) for one metric and observer, by the cheapest
// method that meets the requested tolerance: a closed form where physics.md gives one
// (special relativity; Schwarzschild through Carlson's R_F; Kerr on the axis through its
// Mino-time integrals by tanh-sinh quadrature and Jacobi functions), otherwise the metric's
// reduced ODE (Kerr: Mino time in u = 1/r; warp: the 4-variable planar system). The general
// 8-variable Hamiltonian tracer through the Spacetime interface stays available for every metric
// (geodesic-*) as the independent check.

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "relcam/common/error.h"
#include "relcam/physics/integrator.h"
#include "relcam/physics/metric_params.h"
#include "relcam/physics/ray.h"

namespace relcam::physics {

enum class MapMethod {
  kAuto,            ///< closed form where one exists, else the reduced ODE with its best integrator
  kClosedForm,      ///< closed form only (an error for metrics without one)
  kRk4,             ///< reduced ODE (general tracer where none) with RK4 + step doubling
  kDopri5,          ///< reduced ODE (general tracer where none) with Dormand-Prince 5(4)
  kRkf78,           ///< reduced ODE (general tracer where none) with Fehlberg 7(8)
  kDop853,          ///< reduced ODE (general tracer where none) with Dormand-Prince 8(5,3)
  kGeodesicRk4,     ///< general 8-variable Hamiltonian tracer, RK4 + step doubling
  kGeodesicDopri5,  ///< general tracer, Dormand-Prince 5(4)
  kGeodesicRkf78,   ///< general tracer, Fehlberg 7(8)
  kGeodesicDop853,  ///< general tracer, Dormand-Prince 8(5,3)
};

[[nodiscard]] std::string_view mapMethodName(MapMethod m);
/// Accepts auto, closed-form, rk4, dopri5, rkf78, dop853 and geodesic- followed by one of the
/// four integrators.
[[nodiscard]] Expected<MapMethod> parseMapMethod(std::string_view name);

class AberrationMap {
 public:
  virtual ~AberrationMap() = default;
  /// g at theta_obs in [0, pi] (radians).
  [[nodiscard]] virtual RayResult eval(double theta_obs) const = 0;
  /// eval for each of theta_obs into out (the same size): the same results, and where a path
  /// integrates rays in lanes (the warp) about twice the throughput. The default loops.
  virtual void evalMany(std::span<const double> theta_obs, std::span<RayResult> out) const;
  /// Closed-form escape edge, when one exists.
  [[nodiscard]] virtual std::optional<double> criticalAngle() const { return std::nullopt; }
  /// The method actually used, e.g. "closed-form" or "rkf78".
  [[nodiscard]] virtual std::string method() const = 0;
  [[nodiscard]] const MetricParams& params() const { return params_; }
  [[nodiscard]] double tolerance() const { return tolerance_; }

 protected:
  AberrationMap(const MetricParams& p, double tol) : params_(p), tolerance_(tol) {}

 private:
  MetricParams params_;
  double tolerance_;
};

/// Default integrator tolerance (rtol = atol) of the general path.
inline constexpr double kDefaultTolerance = 1e-11;

/// Builds the map. `tolerance` is the integrator's local rtol = atol and the read-off target.
[[nodiscard]] Expected<std::unique_ptr<AberrationMap>> makeAberrationMap(
    const MetricParams& params, MapMethod method = MapMethod::kAuto,
    double tolerance = kDefaultTolerance);

}  // namespace relcam::physics
