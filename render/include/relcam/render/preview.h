#pragma once
// The interactive preview: the same shaders in a GLFW window. Drag with the left mouse button
// to look around; Up/Down change the speed (v or beta), Left/Right the observer radius,
// F cycles the filter, D toggles the colour shift, S writes a screenshot, Esc or Q quits. The
// live frame time is in the window title and printed once a second.

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/render/pipeline.h"

namespace relcam::render {

struct PreviewOptions {
  int max_frames = 0;                ///< stop after this many frames (0: until closed)
  std::filesystem::path screenshot;  ///< written after the last frame (and on S)
  bool print_timing = true;
  /// A band across the top of the window (kPreviewOverlayLinePx a line, two lines, 6 px of
  /// margin): the view, the filter and the live frame time; O toggles it. Screenshots show the
  /// window as it is, the band included.
  bool overlay = true;
};

inline constexpr int kPreviewOverlayLinePx = 16;

/// The overlay's first line: the metric, the filter and, where on, the colour shift.
[[nodiscard]] std::string previewOverlayView(const physics::MetricParams& metric,
                                             const FrameSettings& settings);

/// The overlay's band as the window shows it: `lines` in white on black, `width` pixels wide,
/// rows top first, 8-bit sRGB values as floats in [0, 1]. The preview uploads exactly this
/// (flipped to GL's bottom-first rows); its test compares a screenshot against it.
[[nodiscard]] Image previewOverlayBand(const std::vector<std::string>& lines, int width);

/// Opens a window of the frame's camera size (needs a display: X11, or Xvfb headless).
[[nodiscard]] Expected<void> runPreview(const PanoramaSource& panorama, FrameRenderer::Frame frame,
                                        const PreviewOptions& options);

}  // namespace relcam::render
