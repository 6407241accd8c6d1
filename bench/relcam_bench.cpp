// Speed against error for the relativistic core (issue: "Speed against error").
//
// In one run, per metric: time and right-hand-side evaluations per ray against the max error
// (from the closed form, or from a tight-tolerance general-tracer run) for each integrator over
// tolerances 1e-4 .. 1e-12 (1 and 3 per decade), each ray alone (eval) and all rays in one
// batch (evalMany: the warp integrates four rays at a time in lanes); and per table budget (1, 0.1,
// 0.01 px at 1920 px over 60 deg) the samples, build time and achieved error for uniform vs
// adaptive sampling and linear vs cubic. Writes integrators.csv, tables.csv, speed_vs_error.png and
// REPORT.md into --out.
//
//   relcam_bench [--fast] [--out DIR]
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/plot.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/kerr.h"
#include "relcam/physics/lut.h"
#include "relcam/physics/schwarzschild.h"

using namespace relcam;
using relcam::bench::csvToMarkdownRows;
using relcam::bench::machine;
using relcam::bench::median;
using namespace relcam::physics;
using Clock = std::chrono::steady_clock;

namespace {

constexpr double kPi = std::numbers::pi;

struct Case {
  std::string name;
  MetricParams p;
  bool closed;  // reference from the closed form
};

std::vector<Case> cases() {
  MetricParams sr, sc, kr, al;
  sr.kind = MetricKind::kMinkowski;
  sr.beta = 0.9;
  sc.kind = MetricKind::kSchwarzschild;
  sc.r_obs = 10;
  kr.kind = MetricKind::kKerr;
  kr.a = 0.998;
  kr.r_obs = 3;
  al.kind = MetricKind::kAlcubierre;
  al.v = 2;
  return {{"minkowski beta=0.9", sr, true},
          {"schwarzschild r_obs=10", sc, true},
          {"kerr a=0.998 r_obs=3", kr, true},
          {"alcubierre v=2 sigma=8 R=1", al, false}};
}

/// Rays over the escaping domain, the near-critical rays up to theta_c (1 - 1e-3) included.
std::vector<double> rays(const MetricParams& p, int n) {
  double hi = kPi;
  if (p.kind == MetricKind::kSchwarzschild) hi = schwarzschildCriticalAngle(p.r_obs) * (1 - 1e-3);
  if (p.kind == MetricKind::kKerr) hi = kerrCriticalAngle(p.a, p.r_obs) * (1 - 1e-3);
  std::vector<double> v;
  for (int i = 0; i < n; ++i) v.push_back(hi * i / (n - 1));
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  bool fast = false;
  std::string out = "bench";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--fast")
      fast = true;
    else if (a == "--out" && i + 1 < argc)
      out = argv[++i];
    else {
      std::fprintf(stderr, "usage: relcam_bench [--fast] [--out DIR]\n");
      return 2;
    }
  }
  std::filesystem::create_directories(out);
  const int nrays = fast ? 64 : 1024;
  const int repeats = fast ? 1 : 5;
  std::vector<double> tols = {1e-6, 1e-10};
  if (!fast) {
    tols.clear();
    for (int d = 4; d <= 12; ++d) {
      tols.push_back(std::pow(10.0, -d));
      if (d < 12) tols.push_back(3.0 * std::pow(10.0, -d - 1));
    }
  }
  const std::vector<double> budgets_px =
      fast ? std::vector<double>{1.0} : std::vector<double>{1.0, 0.1, 0.01};

  std::string icsv =
      "metric,method,tolerance,us_per_ray,us_per_ray_alone,rhs_per_ray,max_error_rad,escaped\n";
  struct Best {
    std::string method;
    double tol = 0, us = 1e300, err = 0, us_alone = 0;
  };
  std::map<std::string, Best> best;  // fastest setting with max error <= 1e-8 rad, per metric
  for (const Case& c : cases()) {
    const auto th = rays(c.p, nrays);
    // Reference values.
    // Reference: the closed form, else the general (affine Hamiltonian) tracer with
    // Dormand-Prince at 1e-13, a formulation independent of the warp's reduced path.
    auto ref_map = c.closed ? makeAberrationMap(c.p, MapMethod::kClosedForm)
                            : makeAberrationMap(c.p, MapMethod::kGeodesicDopri5, 1e-13);
    std::vector<RayResult> ref;
    for (double t : th) ref.push_back((*ref_map)->eval(t));
    std::vector<std::pair<std::string, double>> methods;
    if (c.closed) methods.push_back({"closed-form", 1e-12});
    for (const char* m : {"rk4", "dopri5", "rkf78", "dop853"}) {
      for (double tol : tols) methods.push_back({m, tol});
    }
    if (c.p.kind != MetricKind::kMinkowski) {  // the general 8-variable tracer, for comparison
      for (double tol : tols) methods.push_back({"geodesic-dopri5", tol});
    }
    for (const auto& [mname, tol] : methods) {
      auto map = makeAberrationMap(c.p, *parseMapMethod(mname), tol);
      if (!map) continue;
      std::vector<double> per_ray, per_ray_alone;
      double max_err = 0, evals = 0;
      int escaped = 0;
      std::vector<RayResult> alone(th.size()), many(th.size());
      for (int rep = 0; rep < repeats; ++rep) {
        auto t0 = Clock::now();
        for (std::size_t i = 0; i < th.size(); ++i) alone[i] = (*map)->eval(th[i]);
        per_ray_alone.push_back(
            std::chrono::duration<double, std::micro>(Clock::now() - t0).count() / th.size());
        t0 = Clock::now();
        (*map)->evalMany(th, many);
        per_ray.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count() /
                          th.size());
      }
      evals = 0;
      for (std::size_t i = 0; i < th.size(); ++i) {
        const RayResult& r = many[i];
        const RayResult& a = alone[i];
        // The batch must reproduce the single-ray results bit for bit.
        const auto same = [](double x, double y) {
          return x == y || (std::isnan(x) && std::isnan(y));
        };
        if (r.status != a.status || !same(r.theta_src, a.theta_src) ||
            !same(r.delta_phi, a.delta_phi) || !same(r.freq_ratio, a.freq_ratio) ||
            r.rhs_evals != a.rhs_evals) {
          std::fprintf(stderr, "%s %s tol %.0e: evalMany differs from eval at theta %.17g\n",
                       c.name.c_str(), mname.c_str(), tol, th[i]);
          return 1;
        }
        evals += r.rhs_evals;
        if (r.escaped() && ref[i].escaped()) {
          ++escaped;
          max_err = std::max({max_err, std::abs(r.theta_src - ref[i].theta_src),
                              std::abs(r.delta_phi - ref[i].delta_phi)});
        }
      }
      const double us = median(per_ray), us_alone = median(per_ray_alone);
      icsv += fmt::format("{},{},{:.0e},{:.3f},{:.3f},{:.1f},{:.3e},{}\n", c.name, mname, tol, us,
                          us_alone, evals / th.size(), max_err, escaped);
      if (max_err <= 1e-8 && us < best[c.name].us) {
        best[c.name] = {mname, tol, us, max_err, us_alone};
      }
      std::fprintf(stderr,
                   "%-28s %-12s tol %.0e: %8.2f us/ray (%8.2f alone) %7.0f rhs/ray max err %.2e\n",
                   c.name.c_str(), mname.c_str(), tol, us, us_alone, evals / th.size(), max_err);
    }
  }

  std::map<std::string, double> table_ms;  // adaptive cubic at the smallest budget, per metric
  std::string tcsv =
      "metric,budget_px,budget_rad,sampling,interpolation,samples,evaluations,build_ms,max_error_"
      "rad\n";
  for (const Case& c : cases()) {
    for (double px : budgets_px) {
      // As `relcam lut` does: the integrator tolerance follows from the budget.
      auto map = makeAberrationMap(c.p, MapMethod::kAuto,
                                   toleranceForBudget(pixelBudgetToRadians(px, 60, 1920)));
      for (Sampling s : {Sampling::kUniform, Sampling::kAdaptive}) {
        // The fast form (CI smoke run) skips uniform tables of traced metrics: seconds each.
        if (fast && s == Sampling::kUniform && !c.closed) continue;
        for (Interpolation in : {Interpolation::kLinear, Interpolation::kCubic}) {
          LutBuildOptions o;
          o.budget_rad = pixelBudgetToRadians(px, 60, 1920);
          o.budget_px = px;
          o.fov_deg = 60;
          o.width = 1920;
          o.sampling = s;
          o.interpolation = in;
          std::vector<double> ms;
          std::size_t samples = 0;
          std::uint64_t evals = 0;
          double err = 0;
          bool ok = true;
          for (int rep = 0; rep < (fast ? 1 : 3); ++rep) {
            auto t = AberrationTable::build(**map, o);
            if (!t) {
              std::fprintf(stderr, "%s: %s\n", c.name.c_str(), t.error().message.c_str());
              ok = false;
              break;
            }
            ms.push_back(t->info().build_ms);
            samples = t->samples().size();
            evals = t->info().evaluations;
            err = t->info().max_error_rad;
          }
          if (!ok) continue;
          tcsv +=
              fmt::format("{},{},{:.4e},{},{},{},{},{:.3f},{:.3e}\n", c.name, px, o.budget_rad,
                          samplingName(s), interpolationName(in), samples, evals, median(ms), err);
          if (s == Sampling::kAdaptive && in == Interpolation::kCubic)
            table_ms[c.name] = median(ms);
          std::fprintf(stderr, "%-28s %5.2f px %-8s %-6s: %6zu samples %7.2f ms err %.2e\n",
                       c.name.c_str(), px, std::string(samplingName(s)).c_str(),
                       std::string(interpolationName(in)).c_str(), samples, median(ms), err);
        }
      }
    }
  }
  const std::filesystem::path dir(out);
  if (!writeFileAtomic(dir / "integrators.csv", icsv) ||
      !writeFileAtomic(dir / "tables.csv", tcsv)) {
    std::fprintf(stderr, "cannot write results into %s\n", out.c_str());
    return 1;
  }
  // Plot: time per ray against max error, one panel per metric.
  std::string script =
      "set datafile separator ','\nset logscale xy\nset grid\nset key bottom left\n"
      "set format x '10^{%L}'\nset multiplot layout 2,2 title 'relcam: time per ray against max "
      "error (single thread)'\n";
  const std::string q = gnuplotQuote((dir / "integrators.csv").string());
  struct Style {
    const char* method;
    const char* color;
    const char* label;
  };
  const Style styles[] = {
      {"closed-form", "#000000", "closed form (the reference: plotted at 1e-17)"},
      {"rk4", "#1b9e77", "rk4 (step doubling)"},
      {"dopri5", "#d95f02", "dopri5"},
      {"rkf78", "#7570b3", "rkf78"},
      {"dop853", "#66a61e", "dop853"},
      {"geodesic-dopri5", "#e7298a", "geodesic-dopri5 (general tracer)"}};
  for (const Case& c : cases()) {
    script += fmt::format(
        "set title '{}' noenhanced\nset xlabel 'max error (rad)'\nset ylabel 'us per ray'\nplot ",
        c.name);
    bool first = true;
    for (const Style& st : styles) {
      const std::string m = st.method;
      if (!c.closed && m == "closed-form") continue;
      if (c.p.kind == MetricKind::kMinkowski && m == "geodesic-dopri5") continue;
      if (!first) script += ", ";
      first = false;
      script += fmt::format(
          "{} using ((strcol(1) eq '{}' && strcol(2) eq '{}') ? ($7 > 0 ? $7 : 1e-17) : NaN):4 "
          "with linespoints pt 7 lc rgb '{}' title '{}' noenhanced",
          q, c.name, m, st.color, st.label);
    }
    script += "\n";
  }
  script += "unset multiplot\n";
  if (auto p = plotPng(dir / "speed_vs_error.png", script, 1400, 1000); !p) {
    std::fprintf(stderr, "plot: %s\n", p.error().message.c_str());
  }
  // REPORT.md.
  std::string rep = "# relcam benchmark: speed against error\n\n";
  rep += fmt::format(
      "Machine: {} ({} hardware threads), single thread. Command: `relcam_bench{}{}`.\n", machine(),
      std::thread::hardware_concurrency(), fast ? " --fast" : "", " --out " + out);
  rep += fmt::format(
      "Rays per metric: {} over the escaping domain (black holes up to theta_c (1 - 1e-3)); "
      "time per ray is the median of {} repeats. Errors are max |theta_src| or |delta_phi| "
      "deviations from the closed form (Minkowski, Schwarzschild, Kerr) or, for the warp, from "
      "the general affine tracer with Dormand-Prince at 1e-13 (independent of the warp's reduced "
      "coordinate-time path; the two agree to ~2e-11, the floor of the warp errors below). "
      "rk4/dopri5/rkf78/dop853 integrate the reduced ODE for Kerr (Mino time) and the warp, the "
      "general tracer for Minkowski and Schwarzschild; geodesic-dopri5 is the general "
      "8-variable tracer. us/ray is the time per ray of one evalMany over all rays (the warp's "
      "reduced path integrates four rays at a time in lock-step lanes, dopri5 and dop853; every "
      "other path loops), us/ray alone that of eval one ray at a time; the bench checks that "
      "both give the same results bit for bit. The targets use us/ray. Machine noise: shared "
      "2-core VM, medians of repeats; compare ratios within one run.\n\n",
      nrays, repeats);
  // The targets, judged from the figures below (single thread).
  {
    rep += "## Targets\n\n| target | metric | measured | verdict |\n|---|---|---|---|\n";
    for (const Case& c : cases()) {
      const auto it = best.find(c.name);
      if (it == best.end()) {
        rep += fmt::format(
            "| <= 8 us per ray at <= 1e-8 rad | {} | no setting reached 1e-8 | MISS |\n", c.name);
        continue;
      }
      const Best& b = it->second;
      rep += fmt::format(
          "| <= 8 us per ray at <= 1e-8 rad | {} | {:.2f} us ({} tol {:.0e}, error {:.1e}; "
          "{:.2f} us one ray at a time) | {} |\n",
          c.name, b.us, b.method, b.tol, b.err, b.us_alone, b.us <= 8.0 ? "met" : "MISS");
    }
    for (const auto& [name, b] : best) {
      if (name.rfind("schwarzschild", 0) == 0 && b.method == "closed-form") {
        rep += fmt::format(
            "| Schwarzschild closed form <= 2 us at <= 1e-12 rad | {} | {:.2f} us (its error: "
            "tests/accuracy, 50-digit references) | {} |\n",
            name, b.us, b.us <= 2.0 ? "met" : "MISS");
      }
    }
    for (const auto& [name, ms] : table_ms) {
      rep += fmt::format(
          "| table at {} px (1920 px over 60 deg) <= 20 ms | {} | {:.2f} ms (adaptive, cubic) "
          "| {} |\n",
          budgets_px.back(), name, ms, ms <= 20.0 ? "met" : "MISS");
    }
    rep +=
        "\nClosed forms are their own reference here (error 0 below); their accuracy is "
        "asserted in tests/accuracy against 50-digit quadrature (Schwarzschild) and against "
        "the Mino-time and Kerr-Schild tracers (Kerr).\n\n";
  }
  rep +=
      "## Integrators\n\n| metric | method | tolerance | us/ray | us/ray alone | rhs/ray | max "
      "error (rad) |\n|---|---|---|---|---|---|---|\n";
  rep += csvToMarkdownRows(icsv, 7);
  rep +=
      "\n![speed against error](speed_vs_error.png)\n\n## Tables (1920 px over 60 deg)\n\n"
      "| metric | budget px | budget rad | sampling | interpolation | samples | evaluations | "
      "build ms | max error rad |\n|---|---|---|---|---|---|---|---|---|\n";
  rep += csvToMarkdownRows(tcsv, 9);
  if (!writeFileAtomic(dir / "REPORT.md", rep)) return 1;
  std::fprintf(stderr, "wrote %s/{integrators.csv,tables.csv,speed_vs_error.png,REPORT.md}\n",
               out.c_str());
  return 0;
}
