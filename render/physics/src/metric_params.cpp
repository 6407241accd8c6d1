#include "relcam/physics/metric_params.h"

#include <fmt/format.h>

#include <cmath>

#include "relcam/physics/integrator.h"
#include "relcam/physics/kerr.h"

namespace relcam::physics {

std::string_view metricKindName(MetricKind k) {
  switch (k) {
    case MetricKind::kMinkowski: return "minkowski";
    case MetricKind::kSchwarzschild: return "schwarzschild";
    case MetricKind::kKerr: return "kerr";
    case MetricKind::kAlcubierre: return "alcubierre";
  }
  return "minkowski";
}

Expected<MetricKind> parseMetricKind(std::string_view name) {
  for (MetricKind k : {MetricKind::kMinkowski, MetricKind::kSchwarzschild, MetricKind::kKerr,
                       MetricKind::kAlcubierre}) {
    if (name == metricKindName(k)) return k;
  }
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("unknown metric '{}' (expected minkowski, schwarzschild, kerr or "
                          "alcubierre)",
                          name));
}

Expected<void> MetricParams::validate() const {
  auto bad = [](std::string msg) { return fail(ErrorCode::kInvalidArgument, std::move(msg)); };
  switch (kind) {
    case MetricKind::kMinkowski:
      if (!(std::abs(beta) < 1.0))
        return bad(fmt::format("--beta {} must satisfy |beta| < 1", beta));
      break;
    case MetricKind::kSchwarzschild:
      if (!(r_obs > 2.0 && std::isfinite(r_obs)))
        return bad(fmt::format("--r-obs {} must exceed the horizon 2M = 2", r_obs));
      if (r_obs > 1e8) return bad(fmt::format("--r-obs {} exceeds the supported 1e8 M", r_obs));
      break;
    case MetricKind::kKerr:
      if (!(std::abs(a) <= 1.0)) return bad(fmt::format("--a {} must satisfy |a| <= 1", a));
      if (!(r_obs > kerrOuterHorizon(a) && std::isfinite(r_obs)))
        return bad(fmt::format("--r-obs {} must exceed the outer horizon r_+ = {:.17g}", r_obs,
                               kerrOuterHorizon(a)));
      if (r_obs > 1e8) return bad(fmt::format("--r-obs {} exceeds the supported 1e8 M", r_obs));
      break;
    case MetricKind::kAlcubierre:
      if (!(v >= 0.0 && v <= 1e3)) return bad(fmt::format("--v {} must lie in [0, 1000]", v));
      if (!(radius > 0.0 && std::isfinite(radius)))
        return bad(fmt::format("--radius {} must be positive", radius));
      if (!(sigma > 0.0 && std::isfinite(sigma)))
        return bad(fmt::format("--sigma {} must be positive", sigma));
      if (!(sigma * radius >= 0.5 && sigma * radius <= 1e5))
        return bad(fmt::format("--sigma * --radius = {} must lie in [0.5, 1e5]", sigma * radius));
      break;
  }
  return {};
}

std::string MetricParams::describe() const {
  switch (kind) {
    case MetricKind::kMinkowski: return fmt::format("minkowski beta={:.17g}", beta);
    case MetricKind::kSchwarzschild: return fmt::format("schwarzschild r_obs={:.17g}", r_obs);
    case MetricKind::kKerr: return fmt::format("kerr a={:.17g} r_obs={:.17g}", a, r_obs);
    case MetricKind::kAlcubierre:
      return fmt::format("alcubierre v={:.17g} sigma={:.17g} radius={:.17g}", v, sigma, radius);
  }
  return "";
}

std::string_view integratorName(IntegratorKind k) {
  switch (k) {
    case IntegratorKind::kRk4: return "rk4";
    case IntegratorKind::kDopri5: return "dopri5";
    case IntegratorKind::kRkf78: return "rkf78";
    case IntegratorKind::kDop853: return "dop853";
  }
  return "rkf78";
}

Expected<IntegratorKind> parseIntegrator(std::string_view name) {
  for (IntegratorKind k : {IntegratorKind::kRk4, IntegratorKind::kDopri5, IntegratorKind::kRkf78,
                           IntegratorKind::kDop853}) {
    if (name == integratorName(k)) return k;
  }
  return fail(ErrorCode::kInvalidArgument, fmt::format("unknown integrator '{}'", name));
}

}  // namespace relcam::physics
