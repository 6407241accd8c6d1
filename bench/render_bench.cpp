// Renderer speed against error: ms per frame and PSNR/SSIM against the CPU reference, per filter,
// for the OpenGL backend (OSMesa, or EGL on a GPU: --gl-platform, docs/egl.md) with 1 and 2
// llvmpipe rasterizer threads (each in its own process: llvmpipe reads LP_NUM_THREADS once; on
// a GPU the two runs are alike), beside the CPU baseline a user could pick instead (a per-pixel
// map build plus OpenCV cv::remap, bilinear), all in one run.
//
//   relcam_render_bench [--fast] [--out DIR] [--gl-platform auto|osmesa|egl]
//
// Writes DIR/render.csv, DIR/render_speed_vs_psnr.png and DIR/RENDER.md.
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/plot.h"
#include "relcam/common/process.h"
#include "relcam/render/pipeline.h"

using namespace relcam;
using namespace relcam::render;
using relcam::bench::csvToMarkdownRows;
using relcam::bench::machine;
using relcam::bench::median;
using relcam::bench::msSince;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

struct Config {
  bool fast = false;
  std::string out = "bench";
  GlPlatform gl_platform = GlPlatform::kAuto;
  int width = 1920, height = 1080, pano_width = 4096, frames = 9, ref_samples = 4;
};

struct Scene {
  std::string name, title;
  physics::MetricParams metric;
  double yaw0, yaw1, fov;
};

std::vector<Scene> scenes() {
  physics::MetricParams warp;
  warp.kind = physics::MetricKind::kAlcubierre;
  warp.v = 5.0;
  physics::MetricParams schw;
  schw.kind = physics::MetricKind::kSchwarzschild;
  schw.r_obs = 3.0;
  return {{"warp5", "warp v = 5, front view, camera turning", warp, -15.0, 15.0, 90.0},
          {"schw3", "Schwarzschild r_obs = 3 across the photon ring (lensed)", schw, 80.0, 100.0,
           90.0}};
}

const char* kFilters[] = {"nearest", "bilinear", "trilinear", "footprint", "ss2", "ss4"};

FrameSettings settingsFor(const Config& c, const Scene& s, int k) {
  FrameSettings f;
  f.camera.width = c.width;
  f.camera.height = c.height;
  f.camera.fov_deg = s.fov;
  const double t = c.frames > 1 ? double(k) / (c.frames - 1) : 0.0;
  f.camera.yaw = degToRad(s.yaw0 + t * (s.yaw1 - s.yaw0));
  return f;
}

fs::path refPath(const Config& c, const Scene& s) {
  return fs::path(c.out) / fmt::format("ref_{}.exr", s.name);
}

fs::path contextPath(const fs::path& csv) { return fs::path(csv.string() + ".context"); }

/// One process, one LP_NUM_THREADS: every scene and filter; CSV rows in `csv_out`, the context
/// (renderer, and which platform and why) in contextPath(csv_out).
int worker(const Config& c, int threads, const fs::path& csv_out) {
  auto t0 = Clock::now();
  GlContextOptions co;
  co.rasterizer_threads = threads;
  GlPlatformChoice choice;
  auto ctx = createGlContext(c.gl_platform, co, &choice);
  if (!ctx) return std::fprintf(stderr, "%s\n", ctx.error().describe().c_str()), 1;
  const double context_ms = msSince(t0);
  if (!writeFileAtomic(contextPath(csv_out),
                       fmt::format("{}, platform {}\n", (*ctx)->describe(), choice.describe()))) {
    return 1;
  }
  t0 = Clock::now();
  auto gl = GlRenderer::create();
  if (!gl) return std::fprintf(stderr, "%s\n", gl.error().describe().c_str()), 1;
  const double compile_ms = msSince(t0);
  auto pano = loadPanoramaSource(fmt::format("grid:{}", c.pano_width));
  t0 = Clock::now();
  const CubeFaces faces = pano->cube(pano->faceSize());
  const double cube_ms = msSince(t0);
  t0 = Clock::now();
  if (auto ok = (*gl)->setPanorama(faces); !ok) return 1;
  const double upload_ms = msSince(t0);
  std::string csv;
  bool first = true;
  for (const Scene& s : scenes()) {
    auto ref = loadImage(refPath(c, s));
    if (!ref) return std::fprintf(stderr, "%s\n", ref.error().describe().c_str()), 1;
    TableReport tr;
    const double budget = cameraBudgetRad(settingsFor(c, s, 0).camera, 0.05);
    auto table = makeGpuTable(s.metric, physics::MapMethod::kAuto, budget, &tr);
    if (!table) return std::fprintf(stderr, "%s\n", table.error().describe().c_str()), 1;
    ViewSpec view;
    view.metric = s.metric;
    if (auto ok = (*gl)->setView(*table, view); !ok) return 1;
    for (const char* name : kFilters) {
      FrameSettings f = settingsFor(c, s, 0);
      f.filter = *parseFilter(name);
      std::vector<double> ms, rb;
      Quality q;
      double first_draw_ms = 0;
      for (int k = 0; k < c.frames; ++k) {
        FrameSettings fk = settingsFor(c, s, k);
        fk.filter = f.filter;
        FrameTiming timing;
        auto img = (*gl)->render(fk, &timing);
        if (!img) return std::fprintf(stderr, "%s\n", img.error().describe().c_str()), 1;
        if (first) {
          first_draw_ms = timing.draw_ms + timing.readback_ms;
          first = false;
        }
        ms.push_back(timing.draw_ms + timing.readback_ms);
        rb.push_back(timing.readback_ms);
        if (k == 0) q = compareImages(*img, *ref, 1.0);
      }
      csv += fmt::format(
          "{},{},{},{:.2f},{:.2f},{:.2f},{:.2f},{:.2f},{:.4f},{:.1f},{:.1f},{:.1f},{:.1f}\n",
          s.name, name, threads, median(ms), *std::min_element(ms.begin(), ms.end()),
          *std::max_element(ms.begin(), ms.end()), median(rb), q.psnr_db, q.ssim, context_ms,
          compile_ms, cube_ms + upload_ms, first_draw_ms > 0 ? first_draw_ms : 0.0);
    }
  }
  if (auto ok = writeFileAtomic(csv_out, csv); !ok) return 1;
  return 0;
}

/// The CPU baseline: source (u, v) of every pixel from the same GPU table, scalar float over rows
/// on all cores (atan2/acos are libm calls; not hand-vectorised), then cv::remap (bilinear,
/// horizontal wrap) of the equirectangular panorama.
struct Baseline {
  double map_ms = 0, remap_ms = 0, psnr = 0, ssim = 0;
};

Baseline cpuBaseline(const Config& c, const Scene& s, const cv::Mat& pano) {
  TableReport tr;
  FrameSettings f0 = settingsFor(c, s, 0);
  auto table =
      makeGpuTable(s.metric, physics::MapMethod::kAuto, cameraBudgetRad(f0.camera, 0.05), &tr);
  ViewSpec view;
  view.metric = s.metric;
  const MetricFrame frame = MetricFrame::fromAxis(0, 0);
  cv::Mat mx(c.height, c.width, CV_32FC1), my(c.height, c.width, CV_32FC1), outm;
  std::vector<double> map_ms, remap_ms;
  Baseline b;
  for (int k = 0; k < c.frames; ++k) {
    const FrameSettings f = settingsFor(c, s, k);
    auto t0 = Clock::now();
    const Mat3 R = f.camera.toWorld();
    const double focal = f.camera.focalPx();
    // Float arithmetic throughout, the table lookup as the shader does it (branch-free run
    // selection, two fetches, a lerp), then atan2/acos for the equirectangular coordinates.
    const Eigen::Matrix3f Rf = R.cast<float>();
    const float fx = float(focal), cx = c.width / 2.0f, cy = c.height / 2.0f;
    const Eigen::Vector3f a = frame.a.cast<float>();
    const auto& T = *table;
    const int nseg = int(T.segments.size());
    std::vector<float> lo(nseg), e(nseg), c0(nseg), inv(nseg), first(nseg), count(nseg);
    std::vector<int> kind(nseg), esc(nseg);
    for (int r = 0; r < nseg; ++r) {
      const GpuSegment& g = T.segments[std::size_t(r)];
      lo[r] = float(g.c_lo);
      e[r] = float(g.edge_pole_distance);
      c0[r] = float(g.coord0);
      inv[r] = float(g.inv_step);
      first[r] = float(g.first);
      count[r] = float(g.count);
      kind[r] = g.coord == GpuCoord::kLogEdge ? (g.c_edge < 0 ? 2 : 3) : int(g.coord);
      esc[r] = g.status == physics::RayStatus::kEscaped;
    }
    const float* tex = T.texels.data();
    const float W = float(pano.cols), H = float(pano.rows);
    auto rows = [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        float* px = mx.ptr<float>(y);
        float* py = my.ptr<float>(y);
        for (int x = 0; x < c.width; ++x) {
          const Eigen::Vector3f n =
              (Rf * Eigen::Vector3f(fx, cx - (x + 0.5f), cy - (y + 0.5f))).normalized();
          const float cc = n.dot(a), omc = 0.5f * (n - a).squaredNorm(),
                      opc = 0.5f * (n + a).squaredNorm();
          int q = 0;
          for (int j = 0; j + 1 < nseg; ++j) q += cc < lo[j] ? 1 : 0;
          const float dist = std::max(kind[q] == 2 ? opc - e[q] : e[q] - omc, 1e-30f);
          const float coord = kind[q] == 0   ? std::sqrt(omc)
                              : kind[q] == 1 ? std::sqrt(opc)
                                             : -std::log(dist);
          const float t = std::clamp((coord - c0[q]) * inv[q], 0.0f, count[q] - 1.0f);
          const float i0 = std::min(std::floor(t), count[q] - 2.0f), fr = t - i0;
          const float* ta = tex + 4 * (int(first[q]) + int(i0));
          const float A = ta[0] + fr * (ta[4] - ta[0]), P = ta[1] + fr * (ta[5] - ta[1]),
                      Q = ta[2] + fr * (ta[6] - ta[2]);
          const Eigen::Vector3f tv = n - cc * a;
          const Eigen::Vector3f sv = A * a + P * tv + Q * a.cross(tv);
          if (!esc[q]) {
            px[x] = -1;
            py[x] = -1;
            continue;
          }
          const float sn = sv.norm();
          px[x] = (std::atan2(-sv.y(), sv.x()) * 0.15915494f + 0.5f) * W - 0.5f;
          py[x] = std::acos(std::clamp(sv.z() / sn, -1.0f, 1.0f)) * 0.31830989f * H - 0.5f;
        }
      }
    };
    const int nt = int(std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::jthread> pool;
    for (int t = 0; t < nt; ++t) {
      pool.emplace_back(rows, c.height * t / nt, c.height * (t + 1) / nt);
    }
    pool.clear();
    map_ms.push_back(msSince(t0));
    t0 = Clock::now();
    cv::remap(pano, outm, mx, my, cv::INTER_LINEAR, cv::BORDER_WRAP);
    remap_ms.push_back(msSince(t0));
    if (k == 0) {
      Image img(c.width, c.height);
      for (int y = 0; y < c.height; ++y) {
        for (int x = 0; x < c.width; ++x) {
          const cv::Vec3f v = outm.at<cv::Vec3f>(y, x);
          float* d = img.px(x, y);
          const bool dark = mx.at<float>(y, x) < 0;
          d[0] = dark ? 0 : v[0];
          d[1] = dark ? 0 : v[1];
          d[2] = dark ? 0 : v[2];
          d[3] = 1;
        }
      }
      auto ref = loadImage(refPath(c, s));
      const Quality q = compareImages(img, *ref, 1.0);
      b.psnr = q.psnr_db;
      b.ssim = q.ssim;
    }
  }
  b.map_ms = median(map_ms);
  b.remap_ms = median(remap_ms);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  Config c;
  int worker_threads = -1;
  std::string worker_csv;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--fast") {
      c.fast = true;
    } else if (a == "--out" && i + 1 < argc) {
      c.out = argv[++i];
    } else if (a == "--worker" && i + 2 < argc) {
      worker_threads = std::atoi(argv[++i]);
      worker_csv = argv[++i];
    } else if (a == "--gl-platform" && i + 1 < argc) {
      auto p = parseGlPlatform(argv[++i]);
      if (!p) return std::fprintf(stderr, "%s\n", p.error().describe().c_str()), 2;
      c.gl_platform = *p;
    } else {
      std::fprintf(stderr,
                   "usage: relcam_render_bench [--fast] [--out DIR] [--gl-platform "
                   "auto|osmesa|egl]\n");
      return 2;
    }
  }
  if (c.fast) {
    c.width = 320;
    c.height = 180;
    c.pano_width = 1024;
    c.frames = 3;
    c.ref_samples = 2;
  }
  if (worker_threads >= 0) return worker(c, worker_threads, worker_csv);
  fs::create_directories(c.out);
  const auto t_start = Clock::now();
  // 1. References: the CPU renderer with the exact map, N x N jittered samples per pixel, each
  //    looked up bilinearly in the same cube faces the GL backend uploads: the differences
  //    measure filtering and the table, not the texture's own resolution.
  auto pano = loadPanoramaSource(fmt::format("grid:{}", c.pano_width));
  const CubeFaces ref_faces = pano->cube(pano->faceSize());
  for (const Scene& s : scenes()) {
    auto map = makeReferenceMap(s.metric, physics::MapMethod::kAuto,
                                cameraBudgetRad(settingsFor(c, s, 0).camera, 0.05));
    if (!map) return 1;
    ExactView view(ViewSpec{s.metric, 0.0, 0.0, std::nullopt}, std::move(*map));
    ReferenceSettings rs;
    rs.samples_per_axis = c.ref_samples;
    const auto t0 = Clock::now();
    auto ref = std::optional<Image>(renderReference(
        settingsFor(c, s, 0).camera, view,
        [&ref_faces](const Vec3& d) { return sampleCube(ref_faces, d); }, rs));
    if (!ref || !writeExr(refPath(c, s), *ref, {}, false)) return 1;
    std::fprintf(stderr, "reference %s: %.1f s\n", s.name.c_str(), msSince(t0) / 1000.0);
  }
  // 2. GL with 1 and 2 rasterizer threads, one process each.
  std::string csv =
      "scene,filter,threads,median_ms,min_ms,max_ms,readback_ms,psnr_db,ssim,context_ms,"
      "compile_ms,panorama_ms,first_draw_ms\n";
  std::string gl_context;
  for (int threads : {1, 2}) {
    const fs::path part = fs::path(c.out) / fmt::format("gl_t{}.csv", threads);
    setenv("LP_NUM_THREADS", std::to_string(threads).c_str(), 1);
    std::vector<std::string> args = {"/proc/self/exe",
                                     "--worker",
                                     std::to_string(threads),
                                     part.string(),
                                     "--out",
                                     c.out,
                                     "--gl-platform",
                                     std::string(glPlatformName(c.gl_platform))};
    if (c.fast) args.push_back("--fast");
    auto rc = runProgram(args);
    if (!rc || *rc != 0) return std::fprintf(stderr, "worker with %d threads failed\n", threads), 1;
    auto text = readFile(part, 1 << 20);
    csv += *text;
    fs::remove(part);
    if (auto ctx = readFile(contextPath(part), 1 << 16); ctx && gl_context.empty()) {
      gl_context = *ctx;
      while (!gl_context.empty() && gl_context.back() == '\n') gl_context.pop_back();
    }
    fs::remove(contextPath(part));
  }
  // 3. The CPU baseline.
  Image eq = makeGridPanorama(c.pano_width);
  cv::Mat pm(eq.height, eq.width, CV_32FC3);
  for (int y = 0; y < eq.height; ++y) {
    for (int x = 0; x < eq.width; ++x) {
      const float* p = eq.px(x, y);
      pm.at<cv::Vec3f>(y, x) = cv::Vec3f(p[0], p[1], p[2]);
    }
  }
  std::string base_csv = "scene,map_ms,remap_ms,total_ms,psnr_db,ssim\n";
  std::vector<std::pair<std::string, Baseline>> base;
  for (const Scene& s : scenes()) {
    const Baseline b = cpuBaseline(c, s, pm);
    base.emplace_back(s.name, b);
    base_csv += fmt::format("{},{:.2f},{:.2f},{:.2f},{:.2f},{:.4f}\n", s.name, b.map_ms, b.remap_ms,
                            b.map_ms + b.remap_ms, b.psnr, b.ssim);
  }
  if (!writeFileAtomic(fs::path(c.out) / "render.csv", csv) ||
      !writeFileAtomic(fs::path(c.out) / "render_baseline.csv", base_csv)) {
    return 1;
  }
  // 4. The movie: the warp speed ramp through the command line a user runs, frames and MP4.
  const int movie_frames = c.fast ? 10 : 120;
  const fs::path movie_dir = fs::path(c.out) / "movie-frames";
  const auto tm = Clock::now();
  auto mrc = runProgram(
      {std::string(RELCAM_BINARY_DIR) + "/relcam", "render", "--panorama",
       std::string(RELCAM_SOURCE_DIR) + "/data/panoramas/city.exr", "--metric", "alcubierre", "--v",
       "0.8", "--keyframe", "v=0.8@0,v=5@1", "--frames", std::to_string(movie_frames), "--size",
       fmt::format("{}x{}", c.width, c.height), "--out", movie_dir.string() + "/", "--movie",
       (movie_dir / "ramp.mp4").string(), "--quiet"},
      true);
  const double movie_s = msSince(tm) / 1000.0;
  if (!mrc || *mrc != 0) std::fprintf(stderr, "movie run failed\n");
  fs::remove_all(movie_dir);

  // 5. Plot: ms per frame against PSNR, per scene and thread count.
  std::string script = fmt::format(
      "set datafile separator ','\nset key outside right\nset logscale x\nset grid\n"
      "set xlabel 'ms per {}x{} frame (median)'\nset ylabel 'PSNR against the CPU reference (dB)'\n"
      "set title 'relcam renderer: speed against error ({}; CPU baseline: map + "
      "cv::remap)'\nplot ",
      c.width, c.height,
      gl_context.find("EGL device") != std::string::npos ? "EGL" : "OSMesa llvmpipe");
  int idx = 0, scene_no = 0;
  for (const Scene& s : scenes()) {
    const int pt_base = scene_no++ == 0 ? 6 : 8;  // circles for the first scene, triangles next
    for (int threads : {1, 2}) {
      script += fmt::format(
          "{}'{}' skip 1 using ((stringcolumn(1) eq '{}' && $3 == {}) ? $4 : 1/0):8:2 with "
          "labels point pt {} ps 1.3 offset 1,0.6 font ',8' title '{} ({} thr)'",
          idx++ ? ", " : "", (fs::path(c.out) / "render.csv").string(), s.name, threads,
          threads == 1 ? pt_base : pt_base + 1, s.name, threads);
    }
    script += fmt::format(
        ", '{}' skip 1 using ((stringcolumn(1) eq '{}') ? $4 : 1/0):5 with "
        "points pt 5 ps 1.5 title '{} cv::remap'",
        (fs::path(c.out) / "render_baseline.csv").string(), s.name, s.name);
  }
  script += "\n";
  const fs::path png = fs::path(c.out) / "render_speed_vs_psnr.png";
  if (auto ok = plotPng(png, script, 1300, 700); !ok) {
    std::fprintf(stderr, "plot: %s\n", ok.error().describe().c_str());
  }
  // 6. The report, with the targets checked against this run.
  auto row = [&](const std::string& scene, const std::string& filter, int threads) {
    std::stringstream in(csv);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::stringstream f(line);
      std::vector<std::string> v;
      std::string x;
      while (std::getline(f, x, ',')) v.push_back(x);
      if (v[0] == scene && v[1] == filter && std::stoi(v[2]) == threads) return v;
    }
    return std::vector<std::string>{};
  };
  auto num = [](const std::vector<std::string>& v, int i) {
    return v.empty() ? 0.0 : std::stod(v[i]);
  };
  const auto bil2 = row("warp5", "bilinear", 2), bil_lens = row("schw3", "bilinear", 2),
             fp_lens = row("schw3", "footprint", 2);
  const double remap_total = base[0].second.map_ms + base[0].second.remap_ms;
  const auto first2 = row("warp5", "nearest", 2);  // the first frame the process drew
  const double first_frame = num(first2, 9) + num(first2, 10) + num(first2, 12);
  std::string rep = fmt::format(
      "# Renderer: speed against error\n\n"
      "Measured {} on {} ({} hardware threads), OpenGL: {}, {}x{} output from a "
      "{}x{} procedural grid panorama (1024-texel cube faces at full size), camera moving over "
      "{} frames; PSNR/SSIM of frame 0 against the CPU reference renderer ({}x{} jittered "
      "samples per pixel, exact map, each sample bilinear in the same cube faces). First frame = "
      "context + shader compile + first draw (the panorama's conversion to cube faces is listed "
      "apart). Reproduce with\n\n"
      "    cmake --preset dev && cmake --build build/dev --target relcam_render_bench\n"
      "    build/dev/bench/relcam_render_bench{} --out bench\n\n"
      "Total run time {:.0f} s.\n\n"
      "![speed against error](render_speed_vs_psnr.png)\n\n"
      "## OpenGL backend (per filter; 1 and 2 rasterizer threads)\n\n"
      "| scene | filter | threads | median ms | min | max | readback ms | PSNR dB | SSIM | "
      "context ms | compile ms | panorama ms | first draw ms |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n{}\n"
      "## CPU baseline: map build + cv::remap (bilinear)\n\n"
      "| scene | map ms | remap ms | total ms | PSNR dB | SSIM |\n|---|---|---|---|---|---|\n{}\n"
      "## Targets (this run)\n\n"
      "| target | measured | met |\n|---|---|---|\n"
      "| bilinear <= 30 ms per frame (warp5, 2 threads) | {:.1f} ms | {} |\n"
      "| bilinear <= 0.6 x map + cv::remap (warp5) | {:.2f} x ({:.1f} ms vs {:.1f} ms) | {} |\n"
      "| footprint <= 3 x bilinear (schw3, 2 threads) | {:.2f} x | {} |\n"
      "| footprint >= bilinear + 3 dB (schw3) | {:+.2f} dB | {} |\n"
      "| first frame (context + compile + first draw) <= 0.5 s | {:.0f} ms | {} |\n"
      "| {}-frame {}x{} warp-ramp movie rendered and encoded (`relcam render --frames --movie`) "
      "<= 15 s | {:.1f} s | {} |\n",
      c.fast ? "(fast form: small sizes, not the reported figures)" : "", machine(),
      std::thread::hardware_concurrency(), gl_context, c.width, c.height, c.pano_width,
      c.pano_width / 2, c.frames, c.ref_samples, c.ref_samples, c.fast ? " --fast" : "",
      msSince(t_start) / 1000.0, csvToMarkdownRows(csv, 13), csvToMarkdownRows(base_csv, 6),
      num(bil2, 3), num(bil2, 3) <= 30 ? "yes" : "no", num(bil2, 3) / remap_total, num(bil2, 3),
      remap_total, num(bil2, 3) <= 0.6 * remap_total ? "yes" : "no",
      num(fp_lens, 3) / num(bil_lens, 3), num(fp_lens, 3) <= 3 * num(bil_lens, 3) ? "yes" : "no",
      num(fp_lens, 7) - num(bil_lens, 7), num(fp_lens, 7) >= num(bil_lens, 7) + 3 ? "yes" : "no",
      first_frame, first_frame <= 500 ? "yes" : "no", movie_frames, c.width, c.height, movie_s,
      movie_s <= 15.0 ? "yes" : "no");
  if (!writeFileAtomic(fs::path(c.out) / "RENDER.md", rep)) return 1;
  for (const Scene& s : scenes()) fs::remove(refPath(c, s));
  std::printf("%s", rep.c_str());
  return 0;
}
