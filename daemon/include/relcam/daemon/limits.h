#pragma once
// The bounds on what one job may ask for (relcamd.yaml "limits"), shared by the daemon, which
// passes them on, and the job parser, which enforces them.

#include <cstdint>
#include <nlohmann/json.hpp>

namespace relcam::daemon {

/// Bounds on what one job may ask for (relcamd.yaml "limits").
struct JobLimits {
  int max_width = 7680;
  int max_height = 4320;
  int max_frames = 100000;
  /// width x height x frames x samples per pixel, over the whole job.
  double max_total_samples = 4e11;
  int max_supersample = 8;
  int max_keys = 1000;  ///< keyframes per track
  double min_budget_px = 0.001;
  std::uintmax_t max_panorama_bytes = std::uintmax_t(2) << 30;
  int max_shots = 5000;          ///< shots of a capture plan
  int max_stitch_width = 16384;  ///< width of a stitched panorama
};

[[nodiscard]] nlohmann::json limitsToJson(const JobLimits& l);
/// Missing keys keep their defaults.
[[nodiscard]] JobLimits limitsFromJson(const nlohmann::json& j);

}  // namespace relcam::daemon
