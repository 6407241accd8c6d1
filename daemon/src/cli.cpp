#include "relcam/daemon/cli.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <istream>
#include <numbers>
#include <ostream>
#include <span>
#include <string>
#include <vector>

#include "cli_cluster.h"
#include "cli_figures.h"
#include "cli_jobs.h"
#include "cli_plan.h"
#include "cli_render.h"
#include "cli_rig.h"
#include "data_dirs.h"
#include "metric_options.h"
#include "relcam/calib/cli.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/plot.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/lut.h"

namespace relcam::cli {
namespace {

using detail::MetricOptions;
using physics::MetricKind;
using physics::MetricParams;

constexpr double kPi = std::numbers::pi;

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string num(double v) { return fmt::format("{:.17g}", v); }

int runMap(const MetricOptions& mo, std::istream& in, std::ostream& out, std::ostream& err) {
  auto map = mo.makeMap();
  if (!map) {
    fmt::print(err, "relcam map: {}\n", map.error().describe());
    return 2;
  }
  // Read and validate all input before printing anything.
  std::vector<double> thetas;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const std::string t = trim(line);
    if (t.empty()) continue;
    double v = 0;
    const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
    if (ec != std::errc() || ptr != t.data() + t.size()) {
      fmt::print(err, "relcam map: stdin:{}: cannot read '{}' as theta_obs (radians)\n", lineno, t);
      return 2;
    }
    if (!(v >= 0.0 && v <= kPi)) {
      fmt::print(err, "relcam map: stdin:{}: theta_obs {} is outside [0, pi] radians\n", lineno, t);
      return 2;
    }
    thetas.push_back(v);
  }
  std::string buf = "theta_obs,theta_src,delta_phi,freq_ratio,status\n";
  // In blocks: the map integrates many rays at once where it can (the warp's lanes), and the
  // output streams out as it goes.
  constexpr std::size_t kBlock = 256;
  std::vector<physics::RayResult> rs(kBlock);
  for (std::size_t i = 0; i < thetas.size(); ++i) {
    const double th = thetas[i];
    if (i % kBlock == 0) {
      const std::size_t n = std::min(kBlock, thetas.size() - i);
      (*map)->evalMany(std::span<const double>(thetas).subspan(i, n),
                       std::span<physics::RayResult>(rs).first(n));
    }
    const physics::RayResult& r = rs[i % kBlock];
    buf += fmt::format("{},{},{},{},{}\n", num(th), num(r.theta_src), num(r.delta_phi),
                       num(r.freq_ratio), physics::rayStatusName(r.status));
    if (buf.size() > (1u << 16)) {
      out << buf;
      buf.clear();
    }
  }
  out << buf;
  out.flush();
  return out ? 0 : 1;
}

struct LutOptions {
  double budget_px = 0, fov_deg = 0, budget_rad = 0;
  int width = 0;
  std::string out, info, interpolation = "cubic", sampling = "adaptive";
  CLI::Option *o_px = nullptr, *o_fov = nullptr, *o_width = nullptr, *o_rad = nullptr;
};

int runLut(const MetricOptions& mo, const LutOptions& lo, std::ostream& out, std::ostream& err) {
  if (!lo.info.empty()) {
    auto t = physics::AberrationTable::load(lo.info);
    if (!t) {
      fmt::print(err, "relcam lut: {}\n", t.error().describe());
      return 1;
    }
    out << t->headerJson(2) << "\n";
    return 0;
  }
  if (lo.out.empty()) {
    fmt::print(err, "relcam lut: --out FILE is required (or --info FILE)\n");
    return 2;
  }
  physics::LutBuildOptions bo;
  const bool px = lo.o_px->count() + lo.o_fov->count() + lo.o_width->count() > 0;
  if (px == (lo.o_rad->count() > 0)) {
    fmt::print(err,
               "relcam lut: give either --budget-px P --fov-deg F --width W, or --budget-rad E\n");
    return 2;
  }
  if (px) {
    if (lo.o_px->count() == 0 || lo.o_fov->count() == 0 || lo.o_width->count() == 0) {
      fmt::print(err, "relcam lut: --budget-px needs --fov-deg and --width too\n");
      return 2;
    }
    if (!(lo.budget_px > 0 && lo.fov_deg > 0 && lo.fov_deg <= 360 && lo.width > 0)) {
      fmt::print(err, "relcam lut: need --budget-px > 0, 0 < --fov-deg <= 360, --width > 0\n");
      return 2;
    }
    bo.budget_rad = physics::pixelBudgetToRadians(lo.budget_px, lo.fov_deg, lo.width);
    bo.budget_px = lo.budget_px;
    bo.fov_deg = lo.fov_deg;
    bo.width = lo.width;
  } else {
    bo.budget_rad = lo.budget_rad;
  }
  if (lo.interpolation != "linear" && lo.interpolation != "cubic") {
    fmt::print(err, "relcam lut: --interpolation must be linear or cubic\n");
    return 2;
  }
  if (lo.sampling != "adaptive" && lo.sampling != "uniform") {
    fmt::print(err, "relcam lut: --sampling must be adaptive or uniform\n");
    return 2;
  }
  bo.interpolation = lo.interpolation == "linear" ? physics::Interpolation::kLinear
                                                  : physics::Interpolation::kCubic;
  bo.sampling =
      lo.sampling == "uniform" ? physics::Sampling::kUniform : physics::Sampling::kAdaptive;
  // Without --tolerance the integrator tolerance follows from the budget.
  auto map = mo.makeMap(physics::toleranceForBudget(bo.budget_rad));
  if (!map) {
    fmt::print(err, "relcam lut: {}\n", map.error().describe());
    return 2;
  }
  auto t = physics::AberrationTable::build(**map, bo);
  if (!t) {
    fmt::print(err, "relcam lut: {}\n", t.error().describe());
    return 1;
  }
  if (auto s = t->save(lo.out); !s) {
    fmt::print(err, "relcam lut: {}\n", s.error().describe());
    return 1;
  }
  const auto& i = t->info();
  fmt::print(err,
             "relcam lut: wrote {} ({}, {} samples, max error {:.3g} rad of budget {:.3g}, "
             "{} evaluations, {:.1f} ms)\n",
             lo.out, i.params.describe(), t->samples().size(), i.max_error_rad,
             i.options.budget_rad, i.evaluations, i.build_ms);
  return 0;
}

int runFigure1(const std::string& dir, int points, std::ostream& out, std::ostream& err) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    fmt::print(err, "relcam figure1: cannot create {}: {}\n", dir, ec.message());
    return 1;
  }
  struct Curve {
    std::string name;
    MetricParams p;
  };
  std::vector<Curve> curves;
  {
    MetricParams sr;
    sr.kind = MetricKind::kMinkowski;
    sr.beta = 0.8;
    curves.push_back({"sr_beta_0.8", sr});
    for (double v : {0.8, 1.0, 5.0}) {
      MetricParams w;
      w.kind = MetricKind::kAlcubierre;
      w.v = v;
      curves.push_back({fmt::format("warp_v_{:g}", v), w});
    }
  }
  std::vector<std::unique_ptr<physics::AberrationMap>> maps;
  for (const Curve& c : curves) {
    auto m = physics::makeAberrationMap(c.p);
    if (!m) {
      fmt::print(err, "relcam figure1: {}\n", m.error().describe());
      return 1;
    }
    maps.push_back(std::move(*m));
  }
  std::string csv = "theta_obs_deg";
  for (const Curve& c : curves) csv += "," + c.name;
  csv += "\n";
  for (int i = 0; i < points; ++i) {
    const double deg = 180.0 * i / (points - 1);
    csv += fmt::format("{:.17g}", deg);
    for (const auto& m : maps) {
      const auto r = m->eval(deg * kPi / 180.0);
      csv += "," + fmt::format("{:.17g}", r.theta_src * 180.0 / kPi);
    }
    csv += "\n";
    if (i % std::max(1, points / 10) == 0) {
      fmt::print(err, "\rrelcam figure1: {:3d}%", 100 * i / points);
      err.flush();
    }
  }
  fmt::print(err, "\rrelcam figure1: 100%\n");
  const std::filesystem::path csv_path = std::filesystem::path(dir) / "figure1.csv";
  const std::filesystem::path png_path = std::filesystem::path(dir) / "figure1.png";
  if (auto w = writeFileAtomic(csv_path, csv); !w) {
    fmt::print(err, "relcam figure1: {}\n", w.error().describe());
    return 1;
  }
  const std::string q = gnuplotQuote(csv_path.string());
  const std::string script = fmt::format(
      R"(set datafile separator ','
set key top left
set grid
set xrange [0:180]
set yrange [0:180]
set xtics 30
set ytics 30
set size ratio -1
set multiplot layout 1,2 title 'relcam: generalized aberration theta_{{src}}(theta_{{obs}}) (Kobras, Weiskopf and Ruder, fig. 1)'
set title '(a) special relativity, {{/Symbol b}} = 0.8'
set xlabel 'theta_{{obs}} (deg, observer frame)'
set ylabel 'theta_{{src}} (deg, scene frame)'
plot {0} using 1:2 with lines lw 2 title 'SR {{/Symbol b}} = 0.8', x with lines dt 2 lc 'gray' title 'identity'
set title '(b) Alcubierre warp, {{/Symbol s}} = 8, R = 1'
plot {0} using 1:3 with lines lw 2 title 'v = 0.8c', {0} using 1:4 with lines lw 2 title 'v = 1c', {0} using 1:5 with lines lw 2 title 'v = 5c', x with lines dt 2 lc 'gray' title 'identity'
unset multiplot)",
      q);
  if (auto p = plotPng(png_path, script, 1400, 720); !p) {
    fmt::print(err, "relcam figure1: {}\n", p.error().describe());
    return 1;
  }
  fmt::print(out, "{}\n{}\n", csv_path.string(), png_path.string());
  return 0;
}

}  // namespace

int runCli(int argc, const char* const* argv, std::istream& in, std::ostream& out,
           std::ostream& err) {
  CLI::App app{
      "relcam: what a real place looks like to an observer in a strong gravitational field or "
      "moving near or beyond the speed of light.\nUnits G = c = M = 1; angles in radians unless "
      "an option says degrees."};
  app.require_subcommand(1);

  MetricOptions map_opts;
  CLI::App* map = app.add_subcommand(
      "map",
      "Generalized aberration map. stdin: theta_obs values (radians, [0, pi]) one per line; "
      "stdout: CSV theta_obs,theta_src,delta_phi,freq_ratio,status (theta_src unwrapped; nan for "
      "rays that did not escape; %.17g).");
  map_opts.add(*map);

  MetricOptions lut_metric;
  LutOptions lut_opts;
  CLI::App* lut = app.add_subcommand(
      "lut",
      "Build an adaptive aberration table (--out FILE), or print a table's header (--info "
      "FILE).");
  lut_metric.add(*lut);
  lut_opts.o_px = lut->add_option("--budget-px", lut_opts.budget_px,
                                  "error budget in output pixels (with --fov-deg and --width)");
  lut_opts.o_fov =
      lut->add_option("--fov-deg", lut_opts.fov_deg, "output horizontal field of view, degrees");
  lut_opts.o_width = lut->add_option("--width", lut_opts.width, "output width, pixels");
  lut_opts.o_rad = lut->add_option("--budget-rad", lut_opts.budget_rad,
                                   "error budget of theta_src and delta_phi, radians");
  lut->add_option("--interpolation", lut_opts.interpolation, "linear | cubic (default cubic)");
  lut->add_option("--sampling", lut_opts.sampling, "adaptive | uniform (default adaptive)");
  lut->add_option("--out", lut_opts.out, "table file to write (atomically)");
  lut->add_option("--info", lut_opts.info, "print the header of an existing table file");

  std::string fig_dir = "out";
  int fig_points = 721;
  CLI::App* fig = app.add_subcommand(
      "figure1",
      "The paper's figure 1: special-relativistic (beta = 0.8) and warp (v = 0.8, 1, "
      "5) aberration curves as figure1.csv and figure1.png.");
  fig->add_option("--out", fig_dir, "output directory (default out)");
  fig->add_option("--points", fig_points, "samples over [0, 180] degrees (default 721)")
      ->check(CLI::Range(2, 100000));

  detail::RenderOptions render_opts;
  CLI::App* rnd = detail::addRenderCommand(app, render_opts);
  detail::RenderOptions preview_opts;
  CLI::App* prv = detail::addPreviewCommand(app, preview_opts);
  detail::FiguresOptions figures_opts;
  figures_opts.panorama = detail::dataDirs().default_panorama.string();
  CLI::App* figs = detail::addFiguresCommand(app, figures_opts);
  auto run_rig = addRigCommands(app, out, err);
  detail::PlanOptions plan_opts;
  CLI::App* pln = detail::addPlanCommand(app, plan_opts);
  auto run_jobs = addJobCommands(app, out, err);
  auto run_cluster = addClusterCommands(app, out, err);
  CLI::App* stitch = app.add_subcommand(
      "stitch",
      "Stitch a capture set into a 4-pi equirectangular EXR with the calibrated rig model: "
      "relcam stitch CAPTURE_DIR --calibration CAL.yaml --out PANO.exr [--report R.json] "
      "[--pto FILE.pto] (the same as relcam-calib stitch; docs/stitch.md, `relcam-calib stitch "
      "--help` lists every option).");
  stitch->prefix_command();
  stitch->set_help_flag();  // --help goes to relcam-calib stitch

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, out, err) == 0 ? 0 : 2;
  }
  if (map->parsed()) return runMap(map_opts, in, out, err);
  if (lut->parsed()) {
    if (lut_opts.info.empty() && lut_metric.metric.empty()) {
      fmt::print(err, "relcam lut: --metric is required to build a table\n");
      return 2;
    }
    return runLut(lut_metric, lut_opts, out, err);
  }
  if (fig->parsed()) return runFigure1(fig_dir, fig_points, out, err);
  if (rnd->parsed()) return detail::runRender(render_opts, out, err);
  if (prv->parsed()) return detail::runPreview(preview_opts, out, err);
  if (figs->parsed()) return detail::runFigures(figures_opts, out, err);
  if (auto rc = run_rig()) return *rc;
  if (pln->parsed()) return detail::runPlan(plan_opts, out, err);
  if (auto rc = run_jobs()) return *rc;
  if (auto rc = run_cluster()) return *rc;
  if (stitch->parsed()) {
    std::vector<std::string> args = {"stitch"};
    for (const auto& a : stitch->remaining()) args.push_back(a);
    return calib::calibMain(args, out, err);
  }
  return 2;
}

}  // namespace relcam::cli
