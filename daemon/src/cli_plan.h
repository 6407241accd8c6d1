#pragma once
// `relcam plan`: the capture a render job needs (docs/planning.md): the source directions its
// frames sample (render/visibility.h), the shots that cover them (rig/capture_plan.h), the
// predicted capture time and the panorama resolution at which the panorama stops limiting.
#include <CLI/CLI.hpp>
#include <iosfwd>
#include <string>

#include "metric_options.h"

namespace relcam::cli::detail {

struct PlanOptions {
  MetricOptions metric;
  std::string axis = "0,0", boost, camera = "pinhole", size = "1280x720", look = "0,0,0", keyframe,
              filter, rig, mask_png, plan_json, job;  // filter: empty is bilinear
  double fov_deg = 90.0, budget_px = 0.05;
  int frames = 0;
  /// 0: the rig's camera with --rig, else 60 x 45 deg and no pixel count.
  double lens_hfov_deg = 0.0, lens_vfov_deg = 0.0, overlap = 0.25;
  int lens_width_px = 0;
  double margin_deg = 0.5;
  int mask_width = 1440;
  bool json = false;
  // Validity of the image-based approximation (render/validity.h): with a scene depth.
  double scene_depth_m = 0.0, centre_offset_mm = 0.0, unit_m = 0.0, max_parallax_px = 1.0;
};

/// Adds the `plan` subcommand with its options bound to `o`.
CLI::App* addPlanCommand(CLI::App& app, PlanOptions& o);
int runPlan(const PlanOptions& o, std::ostream& out, std::ostream& err);

}  // namespace relcam::cli::detail
