#include "relcam/physics/aberration.h"

#include <fmt/format.h>

#include "relcam/physics/alcubierre.h"
#include "relcam/physics/kerr.h"
#include "relcam/physics/minkowski.h"
#include "relcam/physics/schwarzschild.h"
#include "relcam/physics/tracer.h"

namespace relcam::physics {

std::string_view mapMethodName(MapMethod m) {
  switch (m) {
    case MapMethod::kAuto: return "auto";
    case MapMethod::kClosedForm: return "closed-form";
    case MapMethod::kRk4: return "rk4";
    case MapMethod::kDopri5: return "dopri5";
    case MapMethod::kRkf78: return "rkf78";
    case MapMethod::kDop853: return "dop853";
    case MapMethod::kGeodesicRk4: return "geodesic-rk4";
    case MapMethod::kGeodesicDopri5: return "geodesic-dopri5";
    case MapMethod::kGeodesicRkf78: return "geodesic-rkf78";
    case MapMethod::kGeodesicDop853: return "geodesic-dop853";
  }
  return "auto";
}

Expected<MapMethod> parseMapMethod(std::string_view name) {
  for (MapMethod m :
       {MapMethod::kAuto, MapMethod::kClosedForm, MapMethod::kRk4, MapMethod::kDopri5,
        MapMethod::kRkf78, MapMethod::kDop853, MapMethod::kGeodesicRk4, MapMethod::kGeodesicDopri5,
        MapMethod::kGeodesicRkf78, MapMethod::kGeodesicDop853}) {
    if (name == mapMethodName(m)) return m;
  }
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("unknown integrator '{}' (expected auto, closed-form, rk4, dopri5, "
                          "rkf78, dop853, geodesic-rk4, geodesic-dopri5, geodesic-rkf78 or "
                          "geodesic-dop853)",
                          name));
}

void AberrationMap::evalMany(std::span<const double> theta_obs, std::span<RayResult> out) const {
  for (std::size_t i = 0; i < theta_obs.size(); ++i) out[i] = eval(theta_obs[i]);
}

namespace {

class SpecialRelativityClosedForm final : public AberrationMap {
 public:
  SpecialRelativityClosedForm(const MetricParams& p, double tol)
      : AberrationMap(p, tol), d_(dopplerFactor(p.beta)) {}
  [[nodiscard]] RayResult eval(double theta_obs) const override {
    return specialRelativityMap(theta_obs, d_);
  }
  [[nodiscard]] std::string method() const override { return "closed-form"; }

 private:
  double d_;
};

class SchwarzschildClosedForm final : public AberrationMap {
 public:
  SchwarzschildClosedForm(const MetricParams& p, double tol) : AberrationMap(p, tol) {}
  [[nodiscard]] RayResult eval(double theta_obs) const override {
    return schwarzschildExactMap(theta_obs, params().r_obs);
  }
  [[nodiscard]] std::optional<double> criticalAngle() const override {
    return schwarzschildCriticalAngle(params().r_obs);
  }
  [[nodiscard]] std::string method() const override { return "closed-form"; }
};

IntegratorConfig configFor(IntegratorKind k, double tol) {
  IntegratorConfig c;
  c.kind = k;
  c.rtol = tol;
  c.atol = tol;
  return c;
}

class KerrClosedForm final : public AberrationMap {
 public:
  KerrClosedForm(const MetricParams& p, double tol) : AberrationMap(p, tol), q_(p.a, p.r_obs) {}
  [[nodiscard]] RayResult eval(double theta_obs) const override { return q_.eval(theta_obs); }
  [[nodiscard]] std::optional<double> criticalAngle() const override {
    return kerrCriticalAngle(params().a, params().r_obs);
  }
  [[nodiscard]] std::string method() const override { return "closed-form"; }

 private:
  KerrQuadrature q_;
};

/// A metric's reduced ODE path (KerrMino, AlcubierrePlane: anything with eval(theta, cfg)).
template <class Path>
class ReducedOdeMap final : public AberrationMap {
 public:
  ReducedOdeMap(const MetricParams& p, double tol, IntegratorKind k, Path path,
                std::optional<double> critical)
      : AberrationMap(p, tol),
        path_(std::move(path)),
        cfg_(configFor(k, tol)),
        critical_(critical) {}
  [[nodiscard]] RayResult eval(double theta_obs) const override {
    return path_.eval(theta_obs, cfg_);
  }
  void evalMany(std::span<const double> theta_obs, std::span<RayResult> out) const override {
    if constexpr (requires { path_.evalMany(theta_obs, out, cfg_); }) {
      path_.evalMany(theta_obs, out, cfg_);
    } else {
      AberrationMap::evalMany(theta_obs, out);
    }
  }
  [[nodiscard]] std::optional<double> criticalAngle() const override { return critical_; }
  [[nodiscard]] std::string method() const override {
    return std::string(integratorName(cfg_.kind));
  }

 private:
  Path path_;
  IntegratorConfig cfg_;
  std::optional<double> critical_;
};

class TracedMap final : public AberrationMap {
 public:
  TracedMap(const MetricParams& p, double tol, std::unique_ptr<Spacetime> st, IntegratorKind k)
      : AberrationMap(p, tol), st_(std::move(st)) {
    cfg_.kind = k;
    cfg_.rtol = tol;
    cfg_.atol = tol;
  }
  [[nodiscard]] RayResult eval(double theta_obs) const override {
    return traceRay(*st_, theta_obs, cfg_);
  }
  [[nodiscard]] std::optional<double> criticalAngle() const override {
    return st_->criticalAngle();
  }
  [[nodiscard]] std::string method() const override {
    return "geodesic-" + std::string(integratorName(cfg_.kind));
  }

 private:
  std::unique_ptr<Spacetime> st_;
  IntegratorConfig cfg_;
};

std::unique_ptr<Spacetime> makeSpacetime(const MetricParams& p, double tol) {
  switch (p.kind) {
    case MetricKind::kMinkowski: return std::make_unique<BoostedMinkowski>(p.beta);
    case MetricKind::kSchwarzschild: return std::make_unique<Schwarzschild>(p.r_obs, tol);
    case MetricKind::kKerr: return std::make_unique<KerrAxis>(p.a, p.r_obs, tol);
    case MetricKind::kAlcubierre: return std::make_unique<Alcubierre>(p.v, p.sigma, p.radius, tol);
  }
  return nullptr;
}

}  // namespace

Expected<std::unique_ptr<AberrationMap>> makeAberrationMap(const MetricParams& params,
                                                           MapMethod method, double tolerance) {
  if (auto ok = params.validate(); !ok) return std::unexpected(ok.error());
  if (!(tolerance >= 1e-15 && tolerance <= 1e-2)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("--tolerance {} is outside [1e-15, 1e-2]", tolerance));
  }
  const bool has_closed = params.kind != MetricKind::kAlcubierre;
  if (method == MapMethod::kClosedForm && !has_closed) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("metric {} has no closed form; use rk4, dopri5, rkf78 or dop853",
                            metricKindName(params.kind)));
  }
  if (method == MapMethod::kAuto || method == MapMethod::kClosedForm) {
    if (params.kind == MetricKind::kMinkowski) {
      return std::make_unique<SpecialRelativityClosedForm>(params, tolerance);
    }
    if (params.kind == MetricKind::kSchwarzschild) {
      return std::make_unique<SchwarzschildClosedForm>(params, tolerance);
    }
    if (params.kind == MetricKind::kKerr) {
      return std::make_unique<KerrClosedForm>(params, tolerance);
    }
  }
  // Default integrators, chosen by bench/REPORT.md: Dormand-Prince 8(5,3) for the warp (at its
  // tolerances, 1e-9 and below, the fastest for a given error), 5(4) for Kerr's Mino-time path.
  // Fehlberg 7(8)'s error estimate is blind to pure-quadrature components (phi_BL for Kerr,
  // ln eps and the position for the warp), so its error exceeds its tolerance there.
  IntegratorKind kind = params.kind == MetricKind::kAlcubierre ? IntegratorKind::kDop853
                        : params.kind == MetricKind::kKerr     ? IntegratorKind::kDopri5
                                                               : IntegratorKind::kRkf78;
  bool general = false;
  switch (method) {
    case MapMethod::kRk4: kind = IntegratorKind::kRk4; break;
    case MapMethod::kDopri5: kind = IntegratorKind::kDopri5; break;
    case MapMethod::kRkf78: kind = IntegratorKind::kRkf78; break;
    case MapMethod::kDop853: kind = IntegratorKind::kDop853; break;
    case MapMethod::kGeodesicRk4:
      kind = IntegratorKind::kRk4;
      general = true;
      break;
    case MapMethod::kGeodesicDopri5:
      kind = IntegratorKind::kDopri5;
      general = true;
      break;
    case MapMethod::kGeodesicRkf78:
      kind = IntegratorKind::kRkf78;
      general = true;
      break;
    case MapMethod::kGeodesicDop853:
      kind = IntegratorKind::kDop853;
      general = true;
      break;
    default: break;
  }
  if (!general && params.kind == MetricKind::kKerr) {
    return std::make_unique<ReducedOdeMap<KerrMino>>(params, tolerance, kind,
                                                     KerrMino(params.a, params.r_obs),
                                                     kerrCriticalAngle(params.a, params.r_obs));
  }
  if (!general && params.kind == MetricKind::kAlcubierre) {
    return std::make_unique<ReducedOdeMap<AlcubierrePlane>>(
        params, tolerance, kind, AlcubierrePlane(params.v, params.sigma, params.radius, tolerance),
        std::nullopt);
  }
  return std::make_unique<TracedMap>(params, tolerance, makeSpacetime(params, tolerance), kind);
}

}  // namespace relcam::physics
