#pragma once
// Job files (docs/jobs.md): YAML, strictly validated. Every error names file:line:column and
// the field. A job is untrusted input: its paths are confined to the configured roots and its
// sizes and counts to the configured limits, before anything runs.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/daemon/limits.h"
#include "relcam/daemon/paths.h"
#include "relcam/render/keyframes.h"
#include "relcam/render/pipeline.h"

namespace relcam::daemon {

inline constexpr int kJobSchemaVersion = 1;

/// Output of a render: numbered frames and an optional movie.
struct JobOutputs {
  bool png = true;
  bool exr = false;
  bool movie = false;
  double exposure = 0.0;
  render::ToneMap tone_map = render::ToneMap::kClamp;
};

/// The capture stage (docs/jobs.md "Capture and stitch"): the rig shoots the job's panorama.
struct CaptureStage {
  std::filesystem::path rig;  ///< rig configuration, resolved inside the input roots
  std::string plan =
      "render";           ///< render (what the frames see; default) | full | region:Y0:Y1:P0:P1
  double overlap = 0.25;  ///< of neighbouring frames
  int max_attempts = 3;   ///< per shot, first try included
  /// Seconds to wait for a device that a fault took away (unplugged) before the job fails;
  /// 0 = fail once max_attempts are spent.
  double device_wait_s = 0.0;
  std::size_t plan_shots = 0;  ///< shots of a full or region plan (known when parsed)
  /// limits.max_shots when parsed: a render plan, made when the job runs, is checked then.
  int max_shots = 0;
  /// Simulated camera only: the far environment it photographs (a panorama file).
  std::optional<std::filesystem::path> scene;
  /// Dolly positions (mm, distinct, within the dolly's soft limits), in capture order: the rig
  /// shoots the plan at each, and each stop is stitched into its own panorama. Empty: one
  /// stop where the dolly is (or no dolly).
  std::vector<double> stops_mm;
};

inline constexpr std::size_t kMaxDollyStops = 64;

/// The stitch stage: a capture set and the rig's calibration -> the panorama the render reads.
struct StitchStage {
  std::filesystem::path calibration;  ///< relcam-calib's file, resolved inside the input roots
  /// Equirectangular width: the frames' (`render`, the default: the width the planner
  /// recommends for them, or the lens' resolution where that is less), 0 (`lens`: the lens'
  /// resolution) or a number.
  int width = 0;
  bool width_from_render = true;  ///< `render`: width is chosen when the job runs
  int max_width = 16384;          ///< limits.max_stitch_width when parsed
  int bands = 5;                  ///< multiband levels
};

/// The check of the image-based approximation (docs/jobs.md "Validity"; render/validity.h):
/// the parallax a near scene makes, from the curved region and the rig's optical centre.
struct ValidityCheck {
  bool given = false;                      ///< the job has a validity section
  std::optional<double> scene_depth_m;     ///< nearest scene object; default: the stitch's estimate
  std::optional<double> centre_offset_mm;  ///< default: the calibration's (stitched jobs), else 0
  double unit_m = 0.0;                     ///< the metric's unit of length in metres; 0: unknown
  double max_parallax_px = 1.0;            ///< warn above (fail with strict)
  bool strict = false;
};

struct Job {
  int version = kJobSchemaVersion;
  std::string name;  ///< [A-Za-z0-9._-]{1,64}; the file name's stem by default
  int priority = 0;  ///< -100..100, higher runs first
  /// The panorama the render reads (confined to the input roots), or a procedural one
  /// ("grid", "grid:WIDTH", "directions").
  std::string panorama;
  std::optional<std::filesystem::path> panorama_path;  ///< resolved, when a file
  /// Or the panorama comes from the rig: captured now (`capture`) or an existing capture set
  /// (`capture_set`, a directory in the input roots), then stitched (`stitch`, required with
  /// either). The runner writes it to OUT/panorama.exr and renders from there.
  std::optional<CaptureStage> capture;
  std::optional<std::filesystem::path> capture_set;
  std::optional<StitchStage> stitch;
  render::FrameRenderer::Frame frame;  ///< before keyframes apply
  render::Keyframes keyframes;
  /// The observer's place on the dolly path over the sequence (`sequence.keyframes.dolly_mm`):
  /// each frame renders from the panorama of the stop nearest its position. Empty: from the
  /// first stop to the last, evenly over the sequence.
  std::vector<render::Key> dolly_keys;
  int frames = 1;
  double fps = 30.0;
  JobOutputs outputs;
  ValidityCheck validity;
  render::Backend backend = render::Backend::kGl;
  int reference_samples = 4;  ///< cpu backend: N x N per pixel

  /// Frame k of the sequence with its keyframes applied.
  [[nodiscard]] Expected<render::FrameRenderer::Frame> frameAt(int k) const;
  /// The dolly position of frame k (dolly_keys, or the even path from the first of `stops_mm`
  /// to the last), and the index of the stop nearest it (the first of equals).
  [[nodiscard]] double dollyAt(int k, const std::vector<double>& stops_mm) const;
  [[nodiscard]] std::size_t stopAt(int k, const std::vector<double>& stops_mm) const;
};

/// Parses and validates a job. `file_name` names the source in messages.
[[nodiscard]] Expected<Job> parseJob(std::string_view text, const std::string& file_name,
                                     const Roots& roots, const JobLimits& limits);
/// Reads (size-capped) and parses a job file.
[[nodiscard]] Expected<Job> loadJob(const std::filesystem::path& path, const Roots& roots,
                                    const JobLimits& limits);

/// A stable hash of the job's content (the canonical form below), for checkpoints and caches.
[[nodiscard]] std::string jobHash(const Job& job);
/// The job's settings in canonical JSON (what the result file records).
[[nodiscard]] std::string describeJob(const Job& job);

/// Whether `name` is a valid job name.
[[nodiscard]] bool validJobName(std::string_view name);

}  // namespace relcam::daemon
