#pragma once
// Keyframed sequences: 'NAME=VALUE@T,...' with T in [0, 1] over the sequence, each parameter
// interpolated linearly between its keys and held constant before the first and after the last.
// Names: v, beta, r-obs, a, sigma (the metric), boost (the observer's speed, along --boost's
// direction or the metric axis), yaw, pitch, roll, fov (the camera, degrees).

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/render/pipeline.h"

namespace relcam::render {

struct Key {
  double t = 0.0, value = 0.0;
};
using Keyframes = std::map<std::string, std::vector<Key>>;  ///< name -> keys sorted by t

[[nodiscard]] Expected<Keyframes> parseKeyframes(std::string_view text);
/// Value of one track at time t.
[[nodiscard]] double keyValue(const std::vector<Key>& keys, double t);
/// Applies every track at time t to the frame and validates the result.
[[nodiscard]] Expected<void> applyKeyframes(const Keyframes& k, double t,
                                            FrameRenderer::Frame& frame);

}  // namespace relcam::render
