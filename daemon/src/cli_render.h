#pragma once
// `relcam render`: frames and sequences of the relativistic view of a panorama.
#include <CLI/CLI.hpp>
#include <iosfwd>
#include <string>

#include "metric_options.h"

namespace relcam::cli::detail {

struct RenderOptions {
  MetricOptions metric;
  std::string panorama, axis = "0,0", boost, camera = "pinhole", size = "1280x720", look = "0,0,0",
                        filter = "bilinear", out, keyframe, movie, backend = "gl",
                        tone_map = "clamp", no_source = "0,0,0", gl_platform = "auto",
                        tables = "auto";
  double fov_deg = 90.0, budget_px = 0.05, exposure = 0.0, fps = 30.0;
  int frames = 0, samples = 4, threads = 0, egl_device = -1;
  bool quiet = false, doppler = false, no_searchlight = false;
  bool no_overlay = false;  ///< preview: start without the overlay band
};

/// Adds the `render` subcommand with its options bound to `o`.
CLI::App* addRenderCommand(CLI::App& app, RenderOptions& o);
int runRender(const RenderOptions& o, std::ostream& out, std::ostream& err);
/// `relcam preview`: the same view in a GLFW window (--max-frames, --screenshot FILE).
CLI::App* addPreviewCommand(CLI::App& app, RenderOptions& o);
int runPreview(const RenderOptions& o, std::ostream& out, std::ostream& err);

}  // namespace relcam::cli::detail
