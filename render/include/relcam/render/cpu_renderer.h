#pragma once
// The CPU reference renderer: per pixel, N x N stratified (jittered, deterministic) samples,
// each mapped exactly through its own ExactView evaluation and looked up bilinearly in the
// full-resolution panorama, averaged with equal weights (a box filter over the pixel). It is
// the ground truth the GL backend is measured against, and the fallback where no GL context
// can be made.

#include <functional>

#include "relcam/render/camera.h"
#include "relcam/render/image.h"
#include "relcam/render/panorama.h"
#include "relcam/render/view_map.h"

namespace relcam::render {

/// What a source direction looks like (the panorama, or exact procedural content).
using Environment = std::function<Rgba(const Vec3& direction)>;

struct ReferenceSettings {
  int samples_per_axis = 4;  ///< N: N x N samples per pixel
  Rgba no_source = Rgba(0, 0, 0, 1);
  int threads = 0;  ///< 0: hardware concurrency
  bool jitter = true;
  std::uint64_t seed = 1;
  /// Colour shift per sample from its freq_ratio (the GL backend's table, on the CPU).
  std::function<Rgba(const Rgba& colour, double freq_ratio)> shift;
};

using Progress = std::function<void(double fraction)>;

/// Renders with the exact chain. `view` must be safe to call from several threads.
[[nodiscard]] Image renderReference(const OutputCamera& camera, const ExactView& view,
                                    const Environment& env, const ReferenceSettings& settings,
                                    const Progress& progress = {});

}  // namespace relcam::render
