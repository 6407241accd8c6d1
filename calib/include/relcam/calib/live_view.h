#pragma once
// relcam-calib live (issue 5): the camera's picture while the head sweeps in pan, with feature
// tracks across the sweep, the parallax they show and the calibration's plate advice drawn
// over it, in a GLFW window; for adjusting the camera on its plate by eye. A camera turning
// about its optical centre sees every feature move as one rotation; a centre off the axes
// makes near features slip against far ones. The parallax here is that slip: each track's
// bearing (through the lens) against the best rotation of all tracks since the sweep's start
// (fitted robustly), in pixels at the image centre.
//
// LiveTracker does the measuring on frames (no display: tests use it directly); runLiveView
// drives the rig and shows the annotated frames (needs a display: X11, or Xvfb headless).

#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "relcam/calib/rig_calibration.h"
#include "relcam/common/error.h"
#include "relcam/common/lens.h"
#include "relcam/rig/camera.h"
#include "relcam/rig/clock.h"
#include "relcam/rig/mount.h"

namespace relcam::calib {

struct LiveStats {
  std::size_t tracks = 0;         ///< tracks alive since the reference frame
  double parallax_median_px = 0;  ///< of the tracks' slip against the common rotation
  double parallax_p90_px = 0;     ///< its 90th percentile (the near features, in a room)
  double parallax_max_px = 0;
  double rotation_deg = 0;  ///< the fitted rotation since the reference frame
};

/// Tracks corners (Shi-Tomasi, pyramidal Lucas-Kanade) from a reference frame and measures
/// their parallax. `lens` maps pixels to bearings (the calibration's; a nominal one counts the
/// distortion as parallax).
class LiveTracker {
 public:
  explicit LiveTracker(lens::Lens lens);
  ~LiveTracker();
  LiveTracker(const LiveTracker&) = delete;
  LiveTracker& operator=(const LiveTracker&) = delete;

  /// Starts the tracks afresh on the next frame.
  void reset();
  /// Tracks into `frame` (kRgb8; other formats are left alone and measure nothing) and draws the
  /// tracks over it (green under 0.5 px of parallax, yellow under 2 px, red above) with `lines` of
  /// text at the top; returns the measurement.
  LiveStats update(rig::Frame& frame, const std::vector<std::string>& lines);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct LiveViewOptions {
  double sweep_deg = 15;  ///< pan sweep half-width around the start
  double step_deg = 1.5;  ///< pan step per frame
  double tilt_deg = 0;
  int max_frames = 0;                ///< 0: until the window is closed (Esc, Q)
  std::filesystem::path screenshot;  ///< the window's back buffer after the last frame (PNG)
  /// For the advice and the lens (else `nominal_lens`).
  std::optional<RigCalibration> calibration;
  lens::Lens nominal_lens;
  std::string nominal_lens_note = "a nominal lens: its distortion shows as parallax";
  double threshold_mm = 0.5;
  std::function<void(const std::string&)> progress;
};

/// Opens a window of the camera's size and runs the sweep: per frame, move, capture, track,
/// draw. Fails with kUnsupported without a display.
[[nodiscard]] Expected<void> runLiveView(rig::Mount& mount, rig::Camera& camera, rig::Clock& clock,
                                         const LiveViewOptions& options);

/// A UVC camera's MJPEG frame decoded to kRgb8 in place (kRgb8 is left as it is); a frame that
/// is not a JPEG of its stated size is kCorrupt.
[[nodiscard]] Expected<void> decodeToRgb(rig::Frame& frame);

/// Splits `text` into lines of at most `width` characters at spaces.
[[nodiscard]] std::vector<std::string> wrapText(const std::string& text, std::size_t width);

}  // namespace relcam::calib
