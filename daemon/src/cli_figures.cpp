#include "cli_figures.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <chrono>
#include <filesystem>
#include <ostream>
#include <vector>

#include "relcam/common/atomic_file.h"
#include "relcam/render/movie.h"
#include "relcam/render/pipeline.h"

namespace relcam::cli::detail {

namespace fs = std::filesystem;
using physics::MetricKind;
using physics::MetricParams;

namespace {

struct Shot {
  std::string file, caption;
  MetricParams metric;
  double look_yaw_deg;
};

MetricParams sr(double beta) { return MetricParams::minkowski(beta); }
MetricParams warp(double v) { return MetricParams::alcubierre(v); }

std::vector<std::pair<std::string, std::vector<Shot>>> paperFigures() {
  return {{"At rest (for comparison)",
           {{"rest_front.png", "front view at rest", sr(0.0), 0.0},
            {"rest_back.png", "back view at rest", sr(0.0), 180.0}}},
          {"Figure 4: front view at 0.8c",
           {{"fig4a_sr_0.8_front.png", "(a) special relativity, beta = 0.8", sr(0.8), 0.0},
            {"fig4b_warp_0.8_front.png", "(b) inside the warp bubble, v = 0.8", warp(0.8), 0.0}}},
          {"Figure 5: back view at 0.8c",
           {{"fig5a_sr_0.8_back.png", "(a) special relativity, beta = 0.8", sr(0.8), 180.0},
            {"fig5b_warp_0.8_back.png", "(b) inside the warp bubble, v = 0.8", warp(0.8), 180.0}}},
          {"Figure 6: front view at warp speed",
           {{"fig6a_warp_5_front.png", "(a) v = 5 (500 percent of c)", warp(5.0), 0.0},
            {"fig6b_warp_10_front.png", "(b) v = 10", warp(10.0), 0.0}}},
          {"Figure 7: back view at warp speed",
           {{"fig7a_warp_1_back.png", "(a) v = 1", warp(1.0), 180.0},
            {"fig7b_warp_1.2_back.png",
             "(b) v = 1.2: the blind cone is sewn up from its "
             "surroundings",
             warp(1.2), 180.0}}}};
}

std::string htmlEscape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

}  // namespace

CLI::App* addFiguresCommand(CLI::App& app, FiguresOptions& o) {
  CLI::App* f = app.add_subcommand(
      "figures",
      "The paper's figures 4-7 (special relativity against the warp bubble at 0.8c, front and "
      "back; warp at 5c and 10c front; 1c and 1.2c back) and a warp speed-ramp movie, with "
      "index.html and contact_sheet.png, from one panorama.");
  f->add_option("--panorama", o.panorama,
                "panorama (equirectangular or a cube map; default: the bundled city)");
  f->add_option("--out", o.out, "output directory (default out)");
  f->add_option("--size", o.width, "frame width in pixels (height = width * 9 / 16)")
      ->check(CLI::Range(64, 7680));
  f->add_option("--fov-deg", o.fov_deg, "horizontal field of view (default 90)")
      ->check(CLI::Range(1.0, 170.0));
  f->add_option("--movie-frames", o.movie_frames, "frames of the speed ramp (default 90)")
      ->check(CLI::Range(0, 10000));
  f->add_flag("--quiet", o.quiet, "no progress lines");
  return f;
}

int runFigures(const FiguresOptions& o, std::ostream& out, std::ostream& err) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const fs::path dir(o.out);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    fmt::print(err, "relcam figures: cannot create {}: {}\n", dir.string(), ec.message());
    return 1;
  }
  auto pano = render::loadPanoramaSource(o.panorama);
  if (!pano) {
    fmt::print(err, "relcam figures: {}\n", pano.error().describe());
    return 2;
  }
  auto renderer = render::FrameRenderer::create(std::move(*pano), {});
  if (!renderer) {
    fmt::print(err, "relcam figures: {}\n", renderer.error().describe());
    return 1;
  }
  const int w = o.width, h = std::max(2, o.width * 9 / 16 / 2 * 2);
  std::string html = fmt::format(
      "<!doctype html><meta charset=utf-8><title>relcam: the paper's figures</title>\n"
      "<style>body{{font-family:sans-serif;max-width:{}px;margin:auto}} figure{{display:inline-"
      "block;margin:4px;width:{}px}} img{{width:100%}}</style>\n"
      "<h1>Image-based rendering and general relativity: figures 4-7</h1>\n"
      "<p>Panorama: {}. Camera: pinhole, {:.0f} deg horizontal field of view, {}x{}. Bilinear "
      "filter (as in the paper); the motion is toward yaw 0.</p>\n",
      2 * w + 40, w, htmlEscape(o.panorama), o.fov_deg, w, h);
  std::vector<render::Image> tiles;
  for (const auto& [title, shots] : paperFigures()) {
    html += fmt::format("<h2>{}</h2>\n", htmlEscape(title));
    for (const Shot& s : shots) {
      render::FrameRenderer::Frame f;
      f.view.metric = s.metric;
      f.settings.camera.width = w;
      f.settings.camera.height = h;
      f.settings.camera.fov_deg = o.fov_deg;
      f.settings.camera.yaw = degToRad(s.look_yaw_deg);
      render::FrameRenderer::FrameReport rep;
      auto img = (*renderer)->render(f, &rep);
      if (!img) {
        fmt::print(err, "relcam figures: {}: {}\n", s.file, img.error().describe());
        return 1;
      }
      if (auto ok = render::writePng(dir / s.file, *img); !ok) {
        fmt::print(err, "relcam figures: {}\n", ok.error().describe());
        return 1;
      }
      if (!o.quiet) fmt::print(err, "relcam figures: {} ({:.0f} ms)\n", s.file, rep.total_ms);
      html += fmt::format("<figure><img src='{}'><figcaption>{}</figcaption></figure>\n", s.file,
                          htmlEscape(s.caption));
      tiles.push_back(std::move(*img));
    }
  }
  // Contact sheet: two columns, one figure per row.
  render::Image sheet(2 * w, int(tiles.size() + 1) / 2 * h);
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    const int ox = int(i % 2) * w, oy = int(i / 2) * h;
    for (int y = 0; y < h; ++y) {
      std::copy(tiles[i].px(0, y), tiles[i].px(0, y) + 4 * w, sheet.px(ox, oy + y));
    }
  }
  if (auto ok = render::writePng(dir / "contact_sheet.png", sheet); !ok) {
    fmt::print(err, "relcam figures: {}\n", ok.error().describe());
    return 1;
  }
  // The speed ramp: v from 0.8 to 5 in the front view.
  if (o.movie_frames > 0) {
    const fs::path frames = dir / "ramp";
    fs::create_directories(frames, ec);
    for (int k = 0; k < o.movie_frames; ++k) {
      render::FrameRenderer::Frame f;
      f.view.metric = warp(0.8 + (5.0 - 0.8) * k / std::max(1, o.movie_frames - 1));
      f.settings.camera.width = w;
      f.settings.camera.height = h;
      f.settings.camera.fov_deg = o.fov_deg;
      auto img = (*renderer)->render(f);
      if (!img) {
        fmt::print(err, "relcam figures: ramp frame {}: {}\n", k, img.error().describe());
        return 1;
      }
      if (auto ok = render::writePng(frames / fmt::format("frame_{:05d}.png", k), *img); !ok) {
        fmt::print(err, "relcam figures: {}\n", ok.error().describe());
        return 1;
      }
      if (!o.quiet && (k % 10 == 0 || k + 1 == o.movie_frames)) {
        fmt::print(err, "relcam figures: ramp frame {}/{}\n", k + 1, o.movie_frames);
      }
    }
    if (auto ok = render::encodeMovie(frames / "frame_%05d.png", 30.0, dir / "warp_ramp.mp4");
        !ok) {
      fmt::print(err, "relcam figures: {}\n", ok.error().describe());
      return 1;
    }
    html +=
        "<h2>Warp speed ramp, v = 0.8 to 5, front view</h2>\n<video src='warp_ramp.mp4' "
        "controls loop width='" +
        std::to_string(w) + "'></video>\n";
  }
  html +=
      "<p>Contact sheet: <a href='contact_sheet.png'>contact_sheet.png</a>. Made by "
      "<code>relcam figures</code>.</p>\n";
  if (auto ok = writeFileAtomic(dir / "index.html", html); !ok) {
    fmt::print(err, "relcam figures: {}\n", ok.error().describe());
    return 1;
  }
  fmt::print(out, "{}\n", (dir / "index.html").string());
  if (!o.quiet) {
    fmt::print(err, "relcam figures: done in {:.1f} s\n",
               std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return 0;
}

}  // namespace relcam::cli::detail
