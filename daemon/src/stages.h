#pragma once
// The stages before the render, for a job whose panorama comes from the rig (docs/jobs.md
// "Capture and stitch"): capture into OUT/capture/ (a capture set, written shot by shot, which
// is its own checkpoint), then stitch (each dolly stop on its own) into OUT/panorama.exr (with
// OUT/stitch-report.json and OUT/.stitch.json, the key of what it was stitched from). A run that
// finds a stage's output of the same inputs skips it; a capture resumes at its first missing shot.

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/daemon/job.h"
#include "relcam/daemon/runner.h"

namespace relcam::daemon::detail {

/// One dolly stop's panorama. A set of one stop (no dolly, or one position) writes
/// OUT/panorama.exr, OUT/stitch-report.json and OUT/.stitch.json; a set of several writes
/// OUT/panorama-stopK.exr, OUT/stitch-report-stopK.json and OUT/.stitch-stopK.json per stop.
struct StopPanorama {
  std::size_t stop = 0;            ///< capture.json's stop index
  std::optional<double> dolly_mm;  ///< the stop's commanded dolly position
  std::string panorama, report;    ///< file names in OUT
  nlohmann::json stitch;           ///< its stitch summary
  bool stitched_now = false, from_cache = false;
  double stitch_ms = 0.0;
};

struct PanoramaStages {
  bool completed = false;           ///< false: stopped during the capture (resumable)
  std::filesystem::path path;       ///< OUT/panorama.exr (the first stop's panorama)
  std::vector<StopPanorama> stops;  ///< in stop order; one without dolly stops
  /// "YYYY:MM:DD HH:MM:SS" (EXIF style), when the capture started: the frames' DateTime.
  std::string date_time;
  int shots_total = 0, shots_captured = 0, shots_skipped = 0, retries = 0;
  bool stitched_now = false;
  bool from_cache = false;  ///< the panorama came from RunOptions::panorama_cache
  double capture_ms = 0.0, stitch_ms = 0.0;
  /// The stitch's summary (coverage, residuals, shots, diagnostics); with several stops,
  /// "stops" (each stop's with its dolly_mm and panorama) and the worst coverage and residual.
  nlohmann::json stitch;
  /// The width a render plan recommended for the frames (render/visibility.h): what
  /// `stitch.width: render` stitches at, the lens permitting.
  std::optional<int> recommended_width;
  /// stitch.panorama_width in the result: choice (render, lens, job), width, lens_width,
  /// recommended_width, reason.
  nlohmann::json width_choice;
};

/// `report(stage, done, total, fraction_of_the_stage)`.
using StageReport = std::function<void(const std::string&, int, int, double)>;

[[nodiscard]] Expected<PanoramaStages> preparePanorama(const Job& job, const RunOptions& o,
                                                       const StageReport& report);

}  // namespace relcam::daemon::detail
