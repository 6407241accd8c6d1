#pragma once
// A frame for the planner's and the validity check's tests: a metric seen through a pinhole
// camera turned to `look_yaw_deg`, w x h pixels, `fov` degrees across.
#include "relcam/common/sphere.h"
#include "relcam/render/pipeline.h"

namespace relcam::render::test {

inline FrameRenderer::Frame view(const physics::MetricParams& m, double look_yaw_deg, int w = 160,
                                 int h = 90, double fov = 90) {
  FrameRenderer::Frame f;
  f.view.metric = m;
  f.settings.camera.width = w;
  f.settings.camera.height = h;
  f.settings.camera.fov_deg = fov;
  f.settings.camera.yaw = degToRad(look_yaw_deg);
  return f;
}

}  // namespace relcam::render::test
