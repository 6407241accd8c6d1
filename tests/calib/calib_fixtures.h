#pragma once
// Shared fixtures of the calibration tests: the true head and lens, the capture plan's axes.
#include <sstream>
#include <string>
#include <vector>

#include "relcam/calib/cli.h"
#include "relcam/calib/synthetic.h"
#include "relcam/common/sphere.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/sim_scene.h"

namespace relcam::calib::fixtures {

/// relcam-calib in-process: exit status, stdout, stderr.
struct CliRun {
  int rc = 0;
  std::string out, err;
};
inline CliRun runCalib(const std::vector<std::string>& args) {
  std::ostringstream out, err;
  CliRun r;
  r.rc = calibMain(args, out, err);
  r.out = out.str();
  r.err = err.str();
  return r;
}

/// config/rig-sim-scene.yaml's lens (60 degrees) at `width` x `height`; the head with an (8, 0, 3)
/// mm optical-centre offset, axis errors and servo corrections, in the calibration's gauge (pan
/// axis = world z, pan and tilt offsets 0: docs/calib.md) so that the estimate compares with it
/// directly.
inline rig::SceneOptions trueScene(bool near = true, int width = 640, int height = 480) {
  rig::SceneOptions o;
  o.width = width;
  o.height = height;
  o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(60.0));
  o.lens.brown.k1 = -0.18;
  o.lens.brown.k2 = 0.04;
  o.lens.brown.p1 = 0.0006;
  o.lens.brown.p2 = -0.0004;
  rig::Kinematics& k = o.kinematics;
  k.tilt_axis_offset_mm = 1.5;
  k.tilt_axis_nonorthogonality_deg = 0.2;
  k.camera_offset_mm = {8.0, 0.0, 3.0};
  k.camera_mount_deg = {0.3, -0.2, 0.5};
  k.pan = {0.0, 1.002, 1.0e-5};
  k.tilt = {0.0, 0.998, -2.0e-5};
  if (near) o.near = rig::NearGeometry::defaultRoom();
  o.threads = 1;
  return o;
}

/// The full-sphere plan of a 60-degree lens at `width` x `height` (the rig's default overlap is
/// 25 %; a calibration capture uses 50 %, so that each feature is seen from more centres).
inline std::vector<rig::MountPose> planAxes(double overlap = 0.5, int width = 640,
                                            int height = 480) {
  rig::PlanRequest r;
  r.hfov_deg = 60.0;
  r.vfov_deg = rig::verticalFov(60.0, width, height);
  r.overlap = overlap;
  auto plan = rig::CapturePlan::make(r);
  std::vector<rig::MountPose> axes;
  if (!plan) return axes;
  for (const auto& s : plan->shots()) axes.push_back({s.yaw_deg, s.pitch_deg, {}});
  return axes;
}

/// The nominal starting point: the lens from the field of view, identity head.
inline RigCalibrationOptions nominalOptions(int width = 640, int height = 480) {
  RigCalibrationOptions o;
  o.initial_lens = lens::Lens::pinhole(width, height, degToRad(60.0));
  return o;
}

}  // namespace relcam::calib::fixtures
