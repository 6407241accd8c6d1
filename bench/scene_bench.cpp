// Model only what a scene needs (issue 7; docs/planning.md), measured. For the paper's views
// (figures 4-7) and two black-hole views: what planning the capture from the render saves
// against the paper's way (a full sphere, one panorama resolution, a geodesic-integrated table)
// and what each saving costs in PSNR against the exact image.
//
//   relcam_scene_bench [--fast] [--out DIR] [--rig FILE] [--size WxH]
//
// Per view, one frame (pinhole, 90 deg across, WxH; default 320x180):
// - capture: the render-planned shots (rig/capture_plan.h, the rig's lens and overlap 0.25)
//   against the full sphere, and the capture time the rig's speeds and settle time predict;
// - panorama: the recommended width W (render/visibility.h) and the pixels inside the mask,
//   against a full sphere at W and at the stitch's default width (the lens' own resolution);
// - PSNR against the truth (8 x 8 samples a pixel of the exact map and the exact procedural
//   grid): renders with 2 x 2 and with 4 x 4 samples a pixel through the renderer's GPU table
//   (its CPU mirror), each sample bilinear in a grid panorama of width 2W, W, W / 2 and the
//   default width, or in the exact content itself (the best any panorama could do), and in the
//   W panorama with every texel outside the mask painted magenta (what an uncaptured direction
//   would show);
// - table: the job's table (closed form where one exists, else the reduced ODE, sized to 0.05
//   output pixels) against the general geodesic tracer (Dormand-Prince 5(4)) at the same
//   budget, the paper's method; its PSNR cost is the render through the exact map against the
//   render through the table, both from the W panorama.
//
// Writes DIR/scene.csv and DIR/SCENE.md.
#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/physics/lut.h"
#include "relcam/render/pipeline.h"
#include "relcam/render/visibility.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/rig_config.h"

using namespace relcam;
using namespace relcam::render;
using physics::MetricParams;
using relcam::bench::machine;
using relcam::bench::median;
using relcam::bench::msSince;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

struct Config {
  bool fast = false;
  std::string out = "bench";
  std::string rig = std::string(RELCAM_SOURCE_DIR) + "/config/rig-maestro-uvc.yaml";
  int width = 320, height = 180;
  /// Panoramas wider than this are not rasterised (a 32768 clamp would take 8 GiB): a wider W
  /// is measured at this width, and 2W only where it fits.
  int max_measured_width = 18432;
};

struct View {
  std::string name, title;
  MetricParams metric;
  double yaw_deg;
};

std::vector<View> views(bool fast) {
  using M = MetricParams;
  std::vector<View> v = {
      {"fig4a", "fig. 4a: special relativity, 0.8c, front", M::minkowski(0.8), 0},
      {"fig4b", "fig. 4b: warp, v = 0.8, front", M::alcubierre(0.8), 0},
      {"fig5a", "fig. 5a: special relativity, 0.8c, back", M::minkowski(0.8), 180},
      {"fig5b", "fig. 5b: warp, v = 0.8, back", M::alcubierre(0.8), 180},
      {"fig6a", "fig. 6a: warp, v = 5, front", M::alcubierre(5), 0},
      {"fig6b", "fig. 6b: warp, v = 10, front", M::alcubierre(10), 0},
      {"fig7a", "fig. 7a: warp, v = 1, back", M::alcubierre(1), 180},
      {"fig7b", "fig. 7b: warp, v = 1.2, back", M::alcubierre(1.2), 180},
      {"schw6", "Schwarzschild r = 6, looking away from the hole", M::schwarzschild(6), 0},
      {"kerr10", "Kerr a = 0.9, r = 10 on the axis, looking 90 deg from the hole", M::kerr(0.9, 10),
       90}};
  if (fast) return {v[0], v[4]};
  return v;
}

FrameRenderer::Frame frameFor(const Config& c, const View& v) {
  FrameRenderer::Frame f;
  f.view.metric = v.metric;
  f.settings.camera.width = c.width;
  f.settings.camera.height = c.height;
  f.settings.camera.fov_deg = 90.0;
  f.settings.camera.yaw = degToRad(v.yaw_deg);
  return f;
}

/// Rows [0, n) split over the machine's threads.
template <class F>
void parallelRows(int n, F&& body) {
  const int nt = int(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::jthread> pool;
  for (int t = 0; t < nt; ++t) {
    pool.emplace_back([&, t] {
      for (int j = n * t / nt; j < n * (t + 1) / nt; ++j) body(j);
    });
  }
}

/// A grid panorama of width w, each texel the mean of 2 x 2 samples of the exact content.
Image gridPanorama(int w, const GridSpec& g) { return makeGridPanorama(w, g, 2); }

/// The panorama with every texel whose centre lies outside `mask` magenta.
Image maskedPanorama(const Image& pano, const SphereMask& mask, std::size_t* painted) {
  Image out = pano;
  std::vector<std::size_t> per_row(std::size_t(pano.height), 0);
  parallelRows(pano.height, [&](int j) {
    for (int i = 0; i < pano.width; ++i) {
      const Vec3 d = directionFromEquirect((i + 0.5) / pano.width, (j + 0.5) / double(pano.height));
      if (mask.test(d)) continue;
      float* p = out.px(i, j);
      p[0] = 1, p[1] = 0, p[2] = 1, p[3] = 1;
      ++per_row[std::size_t(j)];
    }
  });
  *painted = 0;
  for (std::size_t n : per_row) *painted += n;
  return out;
}

using PsnrPair = std::array<double, 2>;

struct Row {
  View view;
  double coverage = 0, plan_ms = 0;
  bool full_sphere = false;
  std::size_t shots = 0, full_shots = 0;
  double t_plan = 0, t_full = 0;
  double magnification = 0, max_magnification = 0, dense_magnification = 0;
  int w_rec = 0, w_used = 0, w_default = 0;
  bool clamped = false, partial = false;
  double px_plan = 0, px_full_w = 0, px_default = 0;
  /// PSNR (dB) against the truth, renders of 2 x 2 and of 4 x 4 samples a pixel.
  PsnrPair pinf{}, p2{std::nan(""), std::nan("")}, p1{}, ph{}, pd{}, pmask{}, pexact{};
  double mask_max_diff = 0;
  std::size_t painted = 0;
  std::string table_method;
  double table_ms = 0, base_ms = 0;
  int table_texels = 0, base_texels = 0;
  double seconds = 0;
};

/// The paper's way: the general geodesic tracer (Dormand-Prince 5(4)) for every metric, flat
/// space included, into an adaptive table at half the budget, resampled for the GPU within the
/// other half (as makeGpuTable does for the job's own method).
Expected<GpuTable> geodesicTable(const MetricParams& params, double budget_rad, double* ms) {
  const auto t0 = Clock::now();
  physics::LutBuildOptions bo;
  bo.budget_rad = budget_rad / 2.0;
  auto map = physics::makeAberrationMap(params, physics::MapMethod::kGeodesicDopri5,
                                        physics::toleranceForBudget(bo.budget_rad));
  if (!map) return std::unexpected(map.error());
  auto table = physics::AberrationTable::build(**map, bo);
  if (!table) return std::unexpected(table.error());
  auto gpu = buildGpuTable(*table, budget_rad / 2.0);
  *ms = msSince(t0);
  return gpu;
}

/// The largest magnification (1 / the smaller singular value of the map's Jacobian, output pixels
/// per source radian) over every pixel of the frame, by central differences half a pixel
/// across: a dense check of the planner's estimate, which differences across its leaves.
double denseMagnification(const FrameRenderer::Frame& f) {
  auto fm = FrameMap::make(f);
  if (!fm) return std::nan("");
  const int w = f.settings.camera.width, h = f.settings.camera.height;
  std::vector<double> row_max(std::size_t(h), 0.0);
  parallelRows(h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      const double cx = x + 0.5, cy = y + 0.5;
      const SourceSample l = fm->at(cx - 0.5, cy), r = fm->at(cx + 0.5, cy);
      const SourceSample u = fm->at(cx, cy - 0.5), d = fm->at(cx, cy + 0.5);
      if (!l.escaped() || !r.escaped() || !u.escaped() || !d.escaped()) continue;
      Eigen::Matrix<double, 3, 2> J;
      J.col(0) = r.direction - l.direction;
      J.col(1) = d.direction - u.direction;
      const Eigen::JacobiSVD<Eigen::Matrix<double, 3, 2>> svd(J);
      const double smin = svd.singularValues()(1);
      if (smin > 0) row_max[std::size_t(y)] = std::max(row_max[std::size_t(y)], 1.0 / smin);
    }
  });
  return *std::max_element(row_max.begin(), row_max.end());
}

double maxAbsDiff(const Image& a, const Image& b) {
  double m = 0;
  for (std::size_t i = 0; i < a.rgba.size(); ++i) {
    m = std::max(m, double(std::abs(a.rgba[i] - b.rgba[i])));
  }
  return m;
}

int run(const Config& c) {
  const auto t_all = Clock::now();
  auto rc = rig::loadRigConfig(c.rig);
  if (!rc) return std::fprintf(stderr, "%s\n", rc.error().describe().c_str()), 1;
  rig::CaptureTimeModel tm;
  if (rc->mount.pan.max_speed > 0) tm.pan_deg_per_s = rc->mount.pan.max_speed;
  if (rc->mount.tilt.max_speed > 0) tm.tilt_deg_per_s = rc->mount.tilt.max_speed;
  tm.settle_s = std::chrono::duration<double>(rc->mount.settle).count();
  rig::PlanRequest rq;
  rq.hfov_deg = rc->camera.hfov_deg;
  rq.vfov_deg = rig::verticalFov(rc->camera.hfov_deg, rc->camera.width, rc->camera.height);
  rq.overlap = 0.25;
  auto full = rig::CapturePlan::make(rq);
  if (!full) return std::fprintf(stderr, "%s\n", full.error().describe().c_str()), 1;
  const int w_default =
      std::min(8192, rig::lensPanoramaWidth(rc->camera.hfov_deg, rc->camera.width));

  GridSpec g;
  // Lines about an output pixel wide at the frame's centre (0.2 deg at 320 pixels over 90 deg).
  g.spacing_deg = 3.0 * 320.0 / c.width;
  g.line_sigma_deg = 0.2 * 320.0 / c.width;
  auto identity_map =
      makeReferenceMap(MetricParams::minkowski(0.0), physics::MapMethod::kAuto, 1e-9);
  if (!identity_map) return 1;
  ViewSpec identity_spec;
  identity_spec.metric = MetricParams::minkowski(0.0);
  const ExactView identity(identity_spec, *identity_map);

  std::vector<Row> rows;
  std::string csv =
      "view,coverage,full_sphere,shots,full_shots,capture_s,full_capture_s,plan_ms,"
      "magnification,max_magnification,dense_magnification,recommended_width,clamped,measured_"
      "width,default_width,"
      "pixels_plan,pixels_full_at_w,pixels_default,psnr_exact_content_ss2,psnr_exact_content_ss4,"
      "psnr_2w_ss2,psnr_2w_ss4,psnr_w_ss2,psnr_w_ss4,psnr_half_ss2,psnr_half_ss4,"
      "psnr_default_ss2,psnr_default_ss4,psnr_masked_ss2,psnr_masked_ss4,psnr_exact_map_ss2,"
      "psnr_exact_map_ss4,masked_max_diff,painted_texels,table_method,table_ms,table_texels,"
      "geodesic_table_ms,geodesic_texels\n";
  for (const View& v : views(c.fast)) {
    const auto t_view = Clock::now();
    Row r;
    r.view = v;
    const FrameRenderer::Frame f = frameFor(c, v);
    auto vis = computeVisibility({f});
    if (!vis) return std::fprintf(stderr, "%s\n", vis.error().describe().c_str()), 1;
    r.coverage = vis->coverage;
    r.full_sphere = vis->full_sphere;
    r.plan_ms = vis->ms;
    rig::PlanRequest mq = rq;
    mq.mask = vis->mask;
    auto plan = rig::CapturePlan::make(mq);
    if (!plan) return std::fprintf(stderr, "%s\n", plan.error().describe().c_str()), 1;
    r.shots = plan->shots().size();
    r.full_shots = full->shots().size();
    r.t_plan = rig::estimateCaptureSeconds(*plan, tm);
    r.t_full = rig::estimateCaptureSeconds(*full, tm);
    r.magnification = vis->sizing_magnification;
    r.max_magnification = vis->max_magnification;
    r.dense_magnification = denseMagnification(f);
    r.w_rec = vis->recommended_width;
    r.clamped = vis->width_clamped;
    r.partial = vis->width_from_partial_scan;
    r.w_used = std::min(r.w_rec, c.max_measured_width / 64 * 64);
    r.w_default = w_default;
    r.px_full_w = double(r.w_rec) * (r.w_rec / 2);
    r.px_plan = r.coverage * r.px_full_w;
    r.px_default = double(w_default) * (w_default / 2);

    // Tables: the job's and the paper's method at the same budget.
    const double budget = cameraBudgetRad(f.settings.camera, f.budget_px);
    std::vector<double> ms;
    TableReport tr;
    std::optional<GpuTable> table;
    for (int k = 0; k < 3; ++k) {
      tr = {};
      auto t = makeGpuTable(v.metric, physics::MapMethod::kAuto, budget, &tr);
      if (!t) return std::fprintf(stderr, "%s\n", t.error().describe().c_str()), 1;
      ms.push_back(tr.table_ms + tr.resample_ms);
      table = std::move(*t);
    }
    r.table_method = tr.method;
    r.table_ms = median(ms);
    r.table_texels = table->texelCount();
    auto base = geodesicTable(v.metric, budget, &r.base_ms);
    if (!base) return std::fprintf(stderr, "%s\n", base.error().describe().c_str()), 1;
    r.base_texels = base->texelCount();

    // Renders, with 2 x 2 and with 4 x 4 samples a pixel (index 0 and 1).
    auto ref_map = makeReferenceMap(v.metric, physics::MapMethod::kAuto, 1e-7);
    if (!ref_map) return std::fprintf(stderr, "%s\n", ref_map.error().describe().c_str()), 1;
    const ExactView exact(f.view, *ref_map);
    ReferenceSettings truth_rs;
    truth_rs.samples_per_axis = 8;
    truth_rs.seed = 99;
    std::array<ReferenceSettings, 2> rs;
    rs[0].samples_per_axis = 2;
    rs[1].samples_per_axis = 4;
    const OutputCamera& cam = f.settings.camera;
    const Image truth = renderReference(
        cam, exact, [&](const Vec3& d) { return gridColour(d, g); }, truth_rs);
    const MetricFrame mf = MetricFrame::fromAxis(f.view.axis_yaw, f.view.axis_pitch);
    const GpuTable& T = *table;
    const Rgba none = truth_rs.no_source;
    auto through_table = [&](const Environment& env, const ReferenceSettings& s) {
      return renderReference(
          cam, identity,
          [&](const Vec3& d) {
            const SourceSample src = evalGpuTable(T, f.view, mf, d);
            return src.escaped() ? env(src.direction) : none;
          },
          s);
    };
    auto psnr = [&](const Image& img) { return compareImages(img, truth).psnr_db; };
    auto both = [&](const Environment& env) {
      return PsnrPair{psnr(through_table(env, rs[0])), psnr(through_table(env, rs[1]))};
    };
    auto of = [](const Image& pano) -> Environment {
      return [&pano](const Vec3& d) { return sampleEquirect(pano, d); };
    };
    r.pinf = both([&](const Vec3& d) { return gridColour(d, g); });
    if (2 * r.w_used <= c.max_measured_width) {
      const Image pano = gridPanorama(2 * r.w_used, g);
      r.p2 = both(of(pano));
    }
    const Image pano_w = gridPanorama(r.w_used, g);
    r.p1 = both(of(pano_w));
    for (int k = 0; k < 2; ++k) {
      r.pexact[k] = psnr(renderReference(cam, exact, of(pano_w), rs[k]));
    }
    {
      const Image masked = maskedPanorama(pano_w, vis->mask, &r.painted);
      for (int k = 0; k < 2; ++k) {
        const Image img = through_table(of(masked), rs[k]);
        r.pmask[k] = psnr(img);
        r.mask_max_diff =
            std::max(r.mask_max_diff, maxAbsDiff(img, through_table(of(pano_w), rs[k])));
      }
    }
    {
      const Image half = gridPanorama(r.w_used / 2, g);
      r.ph = both(of(half));
    }
    {
      const Image def = gridPanorama(w_default, g);
      r.pd = both(of(def));
    }
    r.seconds = msSince(t_view) / 1000.0;
    std::fprintf(stderr,
                 "%s: %zu of %zu shots, coverage %.1f%%, magnification %.1f (largest %.1f, dense "
                 "%.1f), W %d%s, "
                 "PSNR ss2/ss4: exact %.2f/%.2f 2W %.2f/%.2f W %.2f/%.2f W/2 %.2f/%.2f default "
                 "%.2f/%.2f masked %.2f/%.2f (max diff %.3g), table %s %.2f ms, geodesic %.1f ms "
                 "(%.1f s)\n",
                 v.name.c_str(), r.shots, r.full_shots, 100 * r.coverage, r.magnification,
                 r.max_magnification, r.dense_magnification, r.w_rec, r.clamped ? " (clamped)" : "",
                 r.pinf[0], r.pinf[1], r.p2[0], r.p2[1], r.p1[0], r.p1[1], r.ph[0], r.ph[1],
                 r.pd[0], r.pd[1], r.pmask[0], r.pmask[1], r.mask_max_diff, r.table_method.c_str(),
                 r.table_ms, r.base_ms, r.seconds);
    csv += fmt::format(
        "{},{:.4f},{},{},{},{:.1f},{:.1f},{:.0f},{:.1f},{:.1f},{:.1f},{},{},{},{},{:.0f},{:.0f},{:."
        "0f}",
        v.name, r.coverage, r.full_sphere, r.shots, r.full_shots, r.t_plan, r.t_full, r.plan_ms,
        r.magnification, r.max_magnification, r.dense_magnification, r.w_rec, r.clamped, r.w_used,
        r.w_default, r.px_plan, r.px_full_w, r.px_default);
    for (const PsnrPair* q : {&r.pinf, &r.p2, &r.p1, &r.ph, &r.pd, &r.pmask, &r.pexact}) {
      csv += fmt::format(",{:.2f},{:.2f}", (*q)[0], (*q)[1]);
    }
    csv += fmt::format(",{:.3g},{},{},{:.3f},{},{:.1f},{}\n", r.mask_max_diff, r.painted,
                       r.table_method, r.table_ms, r.table_texels, r.base_ms, r.base_texels);
    rows.push_back(r);
  }
  const double total_s = msSince(t_all) / 1000.0;

  std::error_code ec;
  fs::create_directories(c.out, ec);
  if (auto ok = writeFileAtomic(fs::path(c.out) / "scene.csv", csv); !ok) {
    return std::fprintf(stderr, "%s\n", ok.error().describe().c_str()), 1;
  }

  auto mpx = [](double px) { return fmt::format("{:.1f}", px / 1e6); };
  std::string md = fmt::format(
      "# Model only what a scene needs: what it saves, what it costs\n\n"
      "Measured on {}, {} x {} frames (pinhole, 90 deg across), one frame a view; the rig "
      "{} (lens {:.0f} x {:.1f} deg, overlap 0.25, pan {:.0f} deg/s, tilt {:.0f} deg/s, settle "
      "{:.2f} s, {:.1f} s a shot). Reproduce with\n\n"
      "    cmake --preset dev && cmake --build build/dev --target relcam_scene_bench\n"
      "    build/dev/bench/relcam_scene_bench --out bench\n\n"
      "Total run time {:.0f} s. What each column means, and the method: the comment at the top "
      "of bench/scene_bench.cpp; docs/planning.md describes the planner.\n\n",
      machine(), c.width, c.height, fs::path(c.rig).filename().string(), rq.hfov_deg, rq.vfov_deg,
      tm.pan_deg_per_s, tm.tilt_deg_per_s, tm.settle_s, tm.shot_s, total_s);

  {
    // The summary: ranges over the views.
    double shots_lo = 1, shots_hi = 0, time_lo = 1, time_hi = 0, px_lo = 1, px_hi = 0, tab_lo = 1,
           tab_hi = 0;
    std::string under;
    for (const Row& r : rows) {
      const double sh = 1.0 - double(r.shots) / double(r.full_shots);
      const double tt = 1.0 - r.t_plan / r.t_full, px = 1.0 - r.px_plan / r.px_default;
      const double tb = 1.0 - r.table_ms / std::max(r.base_ms, 1e-9);
      shots_lo = std::min(shots_lo, sh), shots_hi = std::max(shots_hi, sh);
      time_lo = std::min(time_lo, tt), time_hi = std::max(time_hi, tt);
      px_lo = std::min(px_lo, px), px_hi = std::max(px_hi, px);
      tab_lo = std::min(tab_lo, tb), tab_hi = std::max(tab_hi, tb);
      if (r.pd[1] < r.p1[1] - 0.5) {
        under += fmt::format("{}{} ({:.2f} dB below W with 4 x 4 samples)",
                             under.empty() ? "" : ", ", r.view.name, r.p1[1] - r.pd[1]);
      }
    }
    md += fmt::format(
        "## Summary\n\n"
        "- Shots saved against the full sphere: {:.0f}% to {:.0f}%; capture time saved {:.0f}% to "
        "{:.0f}%.\n"
        "- Panorama pixels saved against a full sphere at the stitch's default width: {:.1f}% to "
        "{:.1f}%{}.\n"
        "- Table build time saved against the general geodesic tracer: {:.0f}% to {:.0f}%.\n"
        "- Views the default width under-resolves: {}.\n"
        "- Renders that read a texel outside the capture mask: {}.\n\n",
        100 * shots_lo, 100 * shots_hi, 100 * time_lo, 100 * time_hi, 100 * px_lo, 100 * px_hi,
        px_lo < 0 ? " (negative: the view needs more than the default gives)" : "", 100 * tab_lo,
        100 * tab_hi, under.empty() ? "none" : under,
        std::any_of(rows.begin(), rows.end(), [](const Row& r) { return r.mask_max_diff > 0; })
            ? "SOME (see below)"
            : "none");
  }
  md +=
      "## Capture: shots and time\n\n"
      "The shots the render needs (its visible region, with the filter's reach and a 0.5 deg "
      "calibration margin) against the full sphere the paper shoots at every stop.\n\n"
      "| view | sphere seen | shots | full sphere | saved | capture s | full sphere s | time "
      "saved | plan ms |\n|---|---|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    md +=
        fmt::format("| {} | {:.1f}%{} | {} | {} | {:.0f}% | {:.1f} | {:.1f} | {:.0f}% | {:.0f} |\n",
                    r.view.title, 100 * r.coverage, r.full_sphere ? " (rays wind around)" : "",
                    r.shots, r.full_shots, 100.0 * (1.0 - double(r.shots) / double(r.full_shots)),
                    r.t_plan, r.t_full, 100.0 * (1.0 - r.t_plan / r.t_full), r.plan_ms);
  }
  // "ss2 / ss4" cells: the 2 x 2 and the 4 x 4 sample renders.
  auto db = [](double v) { return std::isnan(v) ? std::string("-") : fmt::format("{:.2f}", v); };
  auto pair = [&](const PsnrPair& q) { return fmt::format("{} / {}", db(q[0]), db(q[1])); };
  auto diff = [&](const PsnrPair& x, const PsnrPair& y) {
    return pair(PsnrPair{x[0] - y[0], x[1] - y[1]});
  };
  md += fmt::format(
      "\n## Panorama: resolution and pixels\n\n"
      "W: the recommended width, 1.5 texels per output pixel's footprint (the frames' bilinear "
      "filter) at the magnification that 95% of the frame's area stays below (output pixels "
      "per source radian; beside it the planner's largest, and the largest over every pixel by "
      "differences half a pixel across: unbounded where the map folds). Partial scan: the "
      "whole sphere was needed, which stops the planner's scan, and W comes from the part "
      "scanned until then. Mpx: the panorama "
      "pixels inside the mask at W, of a full sphere at W, and of a full sphere at the stitch's "
      "default width {} (the lens' own resolution: the paper's one resolution for every view). "
      "Saved: the mask's pixels against the default.\n\n"
      "| view | px/rad (95%) | largest | dense largest | W | Mpx (mask) | Mpx (sphere at W) | "
      "Mpx (default) | saved |\n|---|---|---|---|---|---|---|---|---|\n",
      w_default);
  for (const Row& r : rows) {
    md += fmt::format("| {} | {:.0f} | {:.3g} | {:.3g} | {}{}{} | {} | {} | {} | {:.1f}% |\n",
                      r.view.title, r.magnification, r.max_magnification, r.dense_magnification,
                      r.w_rec, r.clamped ? " (clamped)" : "", r.partial ? " (partial scan)" : "",
                      mpx(r.px_plan), mpx(r.px_full_w), mpx(r.px_default),
                      100.0 * (1.0 - r.px_plan / r.px_default));
  }
  md += fmt::format(
      "\nWhat the resolution costs. PSNR (dB) against the exact image (8 x 8 samples a pixel of "
      "the exact content), of renders through the renderer's table with 2 x 2 (the ss2 filter) "
      "/ 4 x 4 samples a pixel, each sample bilinear in a grid panorama of the width named "
      "(each texel the mean of 2 x 2 samples of the content; lines about an output pixel wide), "
      "or in the exact content itself (the best any panorama could do). A W wider than {} is "
      "measured at the width in brackets, and 2W only where it is at most that wide.\n\n"
      "| view | exact content | 2W | W | W/2 | default | 2W - W | exact - W |\n"
      "|---|---|---|---|---|---|---|---|\n",
      c.max_measured_width);
  for (const Row& r : rows) {
    md += fmt::format("| {} | {} | {} | {}{} | {} | {} | {} | {} |\n", r.view.title, pair(r.pinf),
                      pair(r.p2), r.w_used != r.w_rec ? fmt::format("({}) ", r.w_used) : "",
                      pair(r.p1), pair(r.ph), pair(r.pd), diff(r.p2, r.p1), diff(r.pinf, r.p1));
  }
  md +=
      "\n## What the smaller capture costs\n\n"
      "The W panorama with every texel outside the mask painted magenta: what a render "
      "from the planned capture would show wherever the plan missed a direction. Max diff: the "
      "largest difference of any pixel's channel from the render of the unpainted panorama, "
      "either sample count (0: no sample of the frame read an uncaptured texel).\n\n"
      "| view | texels painted | PSNR W | PSNR masked | max diff |\n|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    md += fmt::format("| {} | {:.0f}% | {} | {} | {:.3g} |\n", r.view.title,
                      100.0 * double(r.painted) / (double(r.w_used) * (r.w_used / 2)), pair(r.p1),
                      pair(r.pmask), r.mask_max_diff);
  }
  md +=
      "\n## Tables\n\n"
      "The job's table (closed form where one exists, else the reduced ODE, at 0.05 output "
      "pixels; median of 3 builds) against the general geodesic tracer (Dormand-Prince 5(4); one "
      "build) "
      "into a table at the same budget, the paper's method. PSNR cost: the render through the "
      "exact map against the one through the job's table, both from the W panorama.\n\n"
      "| view | method | ms | texels | geodesic ms | texels | time saved | PSNR exact map | PSNR "
      "table | cost |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    md += fmt::format("| {} | {} | {:.2f} | {} | {:.1f} | {} | {:.1f}% | {} | {} | {} |\n",
                      r.view.title, r.table_method, r.table_ms, r.table_texels, r.base_ms,
                      r.base_texels, 100.0 * (1.0 - r.table_ms / std::max(r.base_ms, 1e-9)),
                      pair(r.pexact), pair(r.p1), diff(r.pexact, r.p1));
  }
  if (auto ok = writeFileAtomic(fs::path(c.out) / "SCENE.md", md); !ok) {
    return std::fprintf(stderr, "%s\n", ok.error().describe().c_str()), 1;
  }
  std::fprintf(stderr, "wrote %s/SCENE.md (%.0f s)\n", c.out.c_str(), total_s);
  // The planner's promise: no sample of a frame reads a direction the planned capture lacks.
  int failed = 0;
  for (const Row& r : rows) {
    if (r.mask_max_diff > 0) {
      std::fprintf(stderr, "FAILED: %s reads texels outside its capture mask (max diff %g)\n",
                   r.view.name.c_str(), r.mask_max_diff);
      failed = 1;
    }
  }
  return failed;
}

}  // namespace

int main(int argc, char** argv) {
  Config c;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--fast") {
      c.fast = true;
      c.width = 160;
      c.height = 90;
      c.max_measured_width = 8192;
    } else if (a == "--out" && i + 1 < argc) {
      c.out = argv[++i];
    } else if (a == "--rig" && i + 1 < argc) {
      c.rig = argv[++i];
    } else if (a == "--size" && i + 1 < argc) {
      if (std::sscanf(argv[++i], "%dx%d", &c.width, &c.height) != 2 || c.width < 16 ||
          c.height < 16) {
        std::fprintf(stderr, "--size: WxH, at least 16x16\n");
        return 2;
      }
    } else {
      std::fprintf(stderr,
                   "usage: relcam_scene_bench [--fast] [--out DIR] [--rig FILE] [--size WxH]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  return run(c);
}
