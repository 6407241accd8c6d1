#include "cli_render.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <future>
#include <map>
#include <optional>
#include <ostream>
#include <sstream>
#include <vector>

#include "cli_view.h"
#include "relcam/render/keyframes.h"
#include "relcam/render/movie.h"
#include "relcam/render/pipeline.h"
#include "relcam/render/preview.h"

namespace relcam::cli::detail {

namespace fs = std::filesystem;
using render::Rgba;

namespace {

/// Everything of a frame that the options fix, before keyframes apply.
struct BaseFrame {
  render::FrameRenderer::Frame frame;
};

Expected<BaseFrame> baseFrame(const RenderOptions& o) {
  BaseFrame b;
  auto view = viewFrame(o);
  if (!view) return std::unexpected(view.error());
  b.frame = std::move(*view);
  auto& f = b.frame;
  auto filter = render::parseFilter(o.filter);
  if (!filter) return std::unexpected(filter.error());
  f.settings.filter = *filter;
  auto ns = parseNumberList(o.no_source, 3, 4, "--no-source");
  if (!ns) return std::unexpected(ns.error());
  f.settings.no_source = Rgba(float((*ns)[0]), float((*ns)[1]), float((*ns)[2]),
                              ns->size() > 3 ? float((*ns)[3]) : 1.0f);
  f.settings.doppler = o.doppler;
  f.settings.searchlight = !o.no_searchlight;
  return b;
}

}  // namespace

namespace {
/// The options of the view (metric, observer, camera, filter) shared by render and preview.
void addViewOptions(CLI::App* r, RenderOptions& o) {
  o.metric.add(*r);
  r->add_option("--panorama", o.panorama,
                "panorama image (EXR, HDR, PNG, JPEG; sRGB decoded to linear): equirectangular "
                "2:1, an OpenEXR cube map (N x 6N) or a horizontal cross (4N x 3N); or 'grid', "
                "'grid:WIDTH' (the latitude-longitude test grid), 'directions' (RGB = source "
                "direction)")
      ->required();
  r->add_option("--axis", o.axis,
                "YAW,PITCH: the metric's axis in the scene (direction of motion, or from the hole "
                "to the observer), default 0,0");
  r->add_option("--boost", o.boost, "BETA,YAW,PITCH: the observer's own velocity (|BETA| < 1)");
  r->add_option("--camera", o.camera, "pinhole | equirect | fisheye (default pinhole)");
  r->add_option("--fov-deg", o.fov_deg, "horizontal field of view, degrees (default 90)");
  r->add_option("--size", o.size, "WxH pixels (default 1280x720)");
  r->add_option("--look", o.look, "YAW,PITCH[,ROLL]: camera orientation (default 0,0,0)");
  r->add_option("--filter", o.filter,
                "nearest | bilinear (default) | trilinear | footprint[N] | ssN (N x N samples)");
  r->add_option("--budget-px", o.budget_px,
                "geometric error budget in output pixels (default 0.05): sizes the table");
  r->add_option("--tables", o.tables,
                "a sequence's tables: auto (default: one parameter varied is served by mixes of "
                "some of its tables where they meet the budget, docs/planning.md section 7) | "
                "per-frame (one table a distinct parameter set)")
      ->check(CLI::IsMember({"auto", "per-frame"}));
  r->add_option("--backend", o.backend,
                "gl (OpenGL: OSMesa, or EGL on a GPU, see --gl-platform; default) | cpu (the "
                "reference renderer)");
  r->add_option("--samples", o.samples, "cpu backend: N x N samples per pixel (default 4)")
      ->check(CLI::Range(1, 64));
  r->add_option("--threads", o.threads,
                "gl: rasterizer threads (LP_NUM_THREADS), cpu: worker threads (default: all)")
      ->check(CLI::Range(0, 64));
  r->add_flag("--doppler", o.doppler,
              "Doppler and gravitational colour shift with the searchlight effect (ratio^4 "
              "radiance), from the table's freq_ratio; see docs/colour.md");
  r->add_flag("--no-searchlight", o.no_searchlight,
              "with --doppler: shift colours but keep the bolometric radiance");
  r->add_option("--no-source", o.no_source,
                "R,G,B[,A]: colour of captured or trapped rays (default 0,0,0)");
  r->add_flag("--quiet", o.quiet, "no progress lines");
}
}  // namespace

CLI::App* addRenderCommand(CLI::App& app, RenderOptions& o) {
  CLI::App* r = app.add_subcommand(
      "render",
      "Render what an observer sees of a panorama: one frame (--out FRAME.exr|.png), or a "
      "keyframed sequence (--frames N --out DIR/ [--movie FILE.mp4]). Angles in degrees.");
  addViewOptions(r, o);
  r->add_option("--gl-platform", o.gl_platform,
                "gl backend's context: auto (EGL on a GPU, else OSMesa; default) | osmesa | egl "
                "(EGL device platform, headless; Mesa's software device without a GPU); "
                "docs/egl.md");
  r->add_option("--egl-device", o.egl_device,
                "EGL device index (eglQueryDevicesEXT order; default -1: the first GPU)")
      ->check(CLI::Range(-1, 255));
  r->add_option("--exposure", o.exposure, "PNG: exposure in stops (default 0)");
  r->add_option("--tone-map", o.tone_map, "PNG: clamp (default) | reinhard | aces");
  r->add_option("--frames", o.frames, "sequence length (0: one frame)")
      ->check(CLI::Range(0, 100000));
  r->add_option("--keyframe", o.keyframe,
                "sequence keyframes NAME=VALUE@T,... with T in [0, 1]; NAME: v, beta, r-obs, a, "
                "sigma, boost, yaw, pitch, roll, fov; linear in between, e.g. 'v=0.8@0,v=5@1'");
  r->add_option("--fps", o.fps, "movie frame rate (default 30)")->check(CLI::Range(1.0, 240.0));
  r->add_option("--movie", o.movie, "sequence: also encode an H.264 MP4 (ffmpeg)");
  r->add_option("--out", o.out, "FRAME.exr or FRAME.png, or DIR/ for a sequence")->required();
  return r;
}

CLI::App* addPreviewCommand(CLI::App& app, RenderOptions& o) {
  CLI::App* r = app.add_subcommand(
      "preview",
      "The interactive preview in a window (same options as render): drag to look around, "
      "Up/Down speed, Left/Right radius, F filter, D colour shift, O overlay (the view and the "
      "frame time), S screenshot, Esc quit.");
  addViewOptions(r, o);
  r->add_flag("--no-overlay", o.no_overlay, "start without the overlay band (O shows it)");
  r->add_option("--max-frames", o.frames, "stop after N frames (0: until closed)")
      ->check(CLI::Range(0, 1000000));
  r->add_option("--screenshot", o.out, "PNG or EXR written after the last frame and on S");
  return r;
}

int runPreview(const RenderOptions& o, std::ostream& out, std::ostream& err) {
  auto base = baseFrame(o);
  if (!base) {
    fmt::print(err, "relcam preview: {}\n", base.error().describe());
    return 2;
  }
  auto pano = render::loadPanoramaSource(o.panorama);
  if (!pano) {
    fmt::print(err, "relcam preview: {}\n", pano.error().describe());
    return 2;
  }
  render::PreviewOptions po;
  po.max_frames = o.frames;
  po.screenshot = o.out;
  po.print_timing = !o.quiet;
  po.overlay = !o.no_overlay;
  if (auto ok = render::runPreview(*pano, base->frame, po); !ok) {
    fmt::print(err, "relcam preview: {}\n", ok.error().describe());
    return 1;
  }
  if (!o.out.empty()) fmt::print(out, "{}\n", o.out);
  return 0;
}

int runRender(const RenderOptions& o, std::ostream& out, std::ostream& err) {
  auto base = baseFrame(o);
  if (!base) {
    fmt::print(err, "relcam render: {}\n", base.error().describe());
    return 2;
  }
  auto tm = render::parseToneMap(o.tone_map);
  if (!tm) {
    fmt::print(err, "relcam render: {}\n", tm.error().describe());
    return 2;
  }
  render::PngOptions png{o.exposure, *tm};
  render::Backend backend;
  if (o.backend == "gl") {
    backend = render::Backend::kGl;
  } else if (o.backend == "cpu") {
    backend = render::Backend::kCpu;
  } else {
    fmt::print(err, "relcam render: --backend '{}': gl or cpu\n", o.backend);
    return 2;
  }
  auto gl_platform = render::parseGlPlatform(o.gl_platform);
  if (!gl_platform) {
    fmt::print(err, "relcam render: {}\n", gl_platform.error().describe());
    return 2;
  }
  std::optional<render::Keyframes> keys;
  if (!o.keyframe.empty()) {
    auto k = render::parseKeyframes(o.keyframe);
    if (!k) {
      fmt::print(err, "relcam render: {}\n", k.error().describe());
      return 2;
    }
    keys = std::move(*k);
  }
  const bool sequence = o.frames > 0;
  if (!sequence && (keys || !o.movie.empty())) {
    fmt::print(err, "relcam render: --keyframe and --movie need --frames N\n");
    return 2;
  }
  if (!sequence) {
    const std::string ext = fs::path(o.out).extension().string();
    if (ext != ".exr" && ext != ".png") {
      fmt::print(err, "relcam render: --out '{}' must end in .exr or .png (or use --frames)\n",
                 o.out);
      return 2;
    }
  }
  auto pano = render::loadPanoramaSource(o.panorama);
  if (!pano) {
    fmt::print(err, "relcam render: {}\n", pano.error().describe());
    return 2;
  }
  render::FrameRenderer::Options ro;
  ro.backend = backend;
  ro.gl_platform = *gl_platform;
  ro.egl_device = o.egl_device;
  ro.rasterizer_threads = o.threads;
  ro.cpu_threads = o.threads;
  ro.reference_samples = o.samples;
  auto renderer = render::FrameRenderer::create(std::move(*pano), ro);
  if (!renderer) {
    fmt::print(err, "relcam render: {}\n", renderer.error().describe());
    return 1;
  }
  if (!o.quiet && backend == render::Backend::kGl) {
    fmt::print(err, "relcam render: OpenGL platform {}\n", (*renderer)->glPlatform().describe());
  }
  if (!sequence) {
    render::FrameRenderer::FrameReport rep;
    auto img = (*renderer)->render(base->frame, &rep);
    if (!img) {
      fmt::print(err, "relcam render: {}\n", img.error().describe());
      return 1;
    }
    if (auto ok = render::writeImage(o.out, *img,
                                     render::frameMetadata(base->frame, rep, o.panorama), png);
        !ok) {
      fmt::print(err, "relcam render: {}\n", ok.error().describe());
      return 1;
    }
    if (!o.quiet) {
      fmt::print(err,
                 "relcam render: {} ({}x{}, {}, {}) table {} in {:.1f} ms ({} texels, error {:.2g} "
                 "rad), frame {:.1f} ms\n",
                 o.out, img->width, img->height, render::filterName(base->frame.settings.filter),
                 rep.backend, rep.table.method, rep.table.table_ms + rep.table.resample_ms,
                 rep.table.texels, rep.table.table_error_rad + rep.table.gpu_error_rad,
                 rep.total_ms);
    }
    fmt::print(out, "{}\n", o.out);
    return 0;
  }
  // A sequence: numbered frames in DIR, then optionally a movie.
  const fs::path dir(o.out);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    fmt::print(err, "relcam render: cannot create {}: {}\n", dir.string(), ec.message());
    return 1;
  }
  // Frame k+1 renders while frame k is encoded and written (two cores: about 2x); the movie is
  // encoded by ffmpeg alongside, from raw frames on a pipe.
  std::optional<render::MovieStream> movie;
  if (!o.movie.empty()) {
    auto m = render::MovieStream::open(o.movie, base->frame.settings.camera.width,
                                       base->frame.settings.camera.height, o.fps);
    if (!m) {
      fmt::print(err, "relcam render: {}\n", m.error().describe());
      return 1;
    }
    movie.emplace(std::move(*m));
  }
  // The sequence's tables first: one parameter varied smoothly is served by a sweep's mixes.
  if (o.tables == "auto") {
    std::vector<render::FrameRenderer::Frame> all;
    for (int k = 0; k < o.frames; ++k) {
      render::FrameRenderer::Frame f = base->frame;
      const double t = o.frames > 1 ? double(k) / (o.frames - 1) : 0.0;
      if (keys) {
        if (auto ok = render::applyKeyframes(*keys, t, f); !ok) {
          fmt::print(err, "relcam render: frame {}: {}\n", k, ok.error().describe());
          return 2;
        }
      }
      all.push_back(std::move(f));
    }
    auto tables = (*renderer)->planTables(all, [&](int done, int total) {
      if (!o.quiet && (done * 4 / total != (done - 1) * 4 / total || done == total)) {
        fmt::print(err, "relcam render: tables: {} of at most {} built\n", done, total);
      }
    });
    if (!tables) {
      fmt::print(err, "relcam render: {}\n", tables.error().describe());
      return 1;
    }
    if (!o.quiet) fmt::print(err, "relcam render: tables {}\n", tables->describe());
  }
  std::future<Expected<void>> pending;
  auto finishPending = [&]() -> bool {
    if (!pending.valid()) return true;
    if (auto ok = pending.get(); !ok) {
      fmt::print(err, "relcam render: {}\n", ok.error().describe());
      return false;
    }
    return true;
  };
  for (int k = 0; k < o.frames; ++k) {
    const double t = o.frames > 1 ? double(k) / (o.frames - 1) : 0.0;
    render::FrameRenderer::Frame f = base->frame;
    if (keys) {
      if (auto ok = render::applyKeyframes(*keys, t, f); !ok) {
        fmt::print(err, "relcam render: frame {}: {}\n", k, ok.error().describe());
        finishPending();
        return 2;
      }
    }
    render::FrameRenderer::FrameReport rep;
    auto img = (*renderer)->render(f, &rep);
    if (!img) {
      fmt::print(err, "relcam render: frame {}: {}\n", k, img.error().describe());
      finishPending();
      return 1;
    }
    if (!finishPending()) return 1;
    const fs::path path = dir / fmt::format("frame_{:05d}.png", k);
    render::MovieStream* stream = movie ? &*movie : nullptr;
    pending = std::async(std::launch::async, [path, png, stream, frame = std::move(*img)] {
      if (auto ok = render::writePng(path, frame, png); !ok) return ok;
      return stream ? stream->write(frame, png) : Expected<void>{};
    });
    if (!o.quiet) {
      fmt::print(
          err, "relcam render: frame {}/{} t={:.3f} {} {:.1f} ms (draw {:.1f}, readback {:.1f})\n",
          k + 1, o.frames, t, f.view.metric.describe(), rep.total_ms, rep.timing.draw_ms,
          rep.timing.readback_ms);
    }
  }
  if (!finishPending()) return 1;
  if (movie) {
    if (auto ok = movie->finish(); !ok) {
      fmt::print(err, "relcam render: {}\n", ok.error().describe());
      return 1;
    }
    fmt::print(out, "{}\n", o.movie);
  }
  fmt::print(out, "{}\n", dir.string());
  return 0;
}

}  // namespace relcam::cli::detail
