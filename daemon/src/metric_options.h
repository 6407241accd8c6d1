#pragma once
// Metric options shared by the subcommands that take a metric (map, lut, render).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "relcam/common/error.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/metric_params.h"

namespace relcam::cli::detail {

using physics::MetricKind;
using physics::MetricParams;

/// --metric and its parameters.
struct MetricOptions {
  std::string metric;
  double beta = 0, r_obs = 0, a = 0, v = 0, sigma = 8.0, radius = 1.0;
  double tolerance = physics::kDefaultTolerance;
  std::string integrator = "auto";
  CLI::Option *o_beta = nullptr, *o_r = nullptr, *o_a = nullptr, *o_v = nullptr, *o_sigma = nullptr,
              *o_radius = nullptr, *o_tol = nullptr;

  void add(CLI::App& app) {
    app.add_option("--metric", metric,
                   "minkowski | schwarzschild | kerr | alcubierre (G = c = M = 1)");
    o_beta =
        app.add_option("--beta", beta, "minkowski: observer speed v/c along the axis, |B| < 1");
    o_r = app.add_option("--r-obs", r_obs,
                         "schwarzschild, kerr: observer radius in units of M (> horizon)");
    o_a = app.add_option("--a", a, "kerr: spin a/M in [-1, 1]; observer on the spin axis");
    o_v = app.add_option("--v", v, "alcubierre: bubble speed v/c (>= 0, may exceed 1)");
    o_sigma = app.add_option("--sigma", sigma, "alcubierre: wall sharpness, 1/length (default 8)");
    o_radius =
        app.add_option("--radius", radius, "alcubierre: bubble radius R, length (default 1)");
    o_tol = app.add_option(
        "--tolerance", tolerance,
        "integrator local tolerance (rtol = atol) and read-off target, rad (default: map "
        "1e-11; lut 1e-4 of the budget, within [1e-13, 1e-9])");
    app.add_option("--integrator", integrator,
                   "auto | closed-form | rk4 | dopri5 | rkf78 | dop853 | geodesic-rk4 | "
                   "geodesic-dopri5 | geodesic-rkf78 | geodesic-dop853. auto: closed form "
                   "(minkowski, schwarzschild, kerr), else the reduced ODE (alcubierre: planar "
                   "coordinate-time form, dop853; kerr with rk4/dopri5/rkf78/dop853: Mino time); "
                   "rk4/dopri5/rkf78/dop853 pick the integrator of that path (dop853: "
                   "Dormand-Prince 8(5,3)); geodesic-* integrate the general 8-variable "
                   "Hamiltonian through the Spacetime interface");
  }

  Expected<MetricParams> params() const {
    auto kind = physics::parseMetricKind(metric);
    if (!kind) return std::unexpected(kind.error());
    MetricParams p;
    p.kind = *kind;
    // Which options belong to which metric: anything else is an error, not silently ignored.
    struct Use {
      CLI::Option* opt;
      const char* name;
      bool allowed;
      bool required;
    };
    const bool mk = p.kind == MetricKind::kMinkowski, sc = p.kind == MetricKind::kSchwarzschild,
               kr = p.kind == MetricKind::kKerr, al = p.kind == MetricKind::kAlcubierre;
    const Use uses[] = {{o_beta, "--beta", mk, mk},
                        {o_r, "--r-obs", sc || kr, sc || kr},
                        {o_a, "--a", kr, kr},
                        {o_v, "--v", al, al},
                        {o_sigma, "--sigma", al, false},
                        {o_radius, "--radius", al, false}};
    for (const Use& u : uses) {
      if (u.opt->count() > 0 && !u.allowed) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("{} is not an option of --metric {}", u.name, metric));
      }
      if (u.required && u.opt->count() == 0) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("--metric {} needs {}", metric, u.name));
      }
    }
    p.beta = beta;
    p.r_obs = r_obs;
    p.a = a;
    p.v = v;
    p.sigma = sigma;
    p.radius = radius;
    if (auto ok = p.validate(); !ok) return std::unexpected(ok.error());
    return p;
  }

  /// \param default_tolerance used when --tolerance was not given (0: kDefaultTolerance).
  Expected<std::unique_ptr<physics::AberrationMap>> makeMap(double default_tolerance = 0) const {
    auto p = params();
    if (!p) return std::unexpected(p.error());
    auto m = physics::parseMapMethod(integrator);
    if (!m) return std::unexpected(m.error());
    const double tol = o_tol->count() > 0 || default_tolerance <= 0 ? tolerance : default_tolerance;
    return physics::makeAberrationMap(*p, *m, tol);
  }
};

}  // namespace relcam::cli::detail
