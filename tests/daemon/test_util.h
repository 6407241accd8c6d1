#pragma once
// Small helpers shared by the daemon tests.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace relcam::test {

/// A whole file's bytes ("" if it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace relcam::test

// --- a job whose panorama comes from the simulated rig -----------------------------------------
#include <fmt/format.h>

#include "relcam/calib/calibration_file.h"
#include "relcam/common/atomic_file.h"
#include "relcam/rig/rig_config.h"

namespace relcam::test {

/// Writes into `dir` a small scene-camera rig (config/rig-sim-scene.yaml at 320 x 240, no near
/// room, one-sided approach so a resumed capture is byte-identical) as rig.yaml, its exact
/// calibration (the simulator's true lens and head) as calibration.yaml and a job capturing with
/// it (the bundled forest panorama as the far environment), stitching and rendering `frames`
/// frames. Returns the job's text.
inline std::string writeCaptureJob(const std::filesystem::path& dir, const std::string& name,
                                   int frames, int stitch_width = 512) {
  std::string rig = slurp(std::filesystem::path(RELCAM_SOURCE_DIR) / "config/rig-sim-scene.yaml");
  auto replace = [&](const std::string& a, const std::string& b) {
    const auto at = rig.find(a);
    if (at != std::string::npos) rig.replace(at, a.size(), b);
  };
  replace("  width: 640\n  height: 480\n", "  width: 320\n  height: 240\n");
  replace("      near: room ", "      near: none ");
  replace("  approach_deg: 0 ", "  approach_deg: 1 ");
  replace("      threads: 0 ", "      threads: 2 ");
  (void)writeFileAtomic(dir / "rig.yaml", rig);
  auto cfg = rig::parseRigConfig(rig, (dir / "rig.yaml").string());
  if (cfg && cfg->sim_scene) {
    calib::RigCalibration cal;
    cal.width = cfg->sim_scene->width;
    cal.height = cfg->sim_scene->height;
    cal.lens = cfg->sim_scene->lens;
    cal.lens_free = calib::defaultLensFree(cal.lens.model);
    cal.kinematics = cfg->sim_scene->kinematics;
    cal.kinematics_free = calib::defaultKinematicsFree();
    (void)calib::writeCalibration(dir / "calibration.yaml", cal);
  }
  return fmt::format(R"(version: 1
name: {}
capture:
  rig: rig.yaml
  plan: full
  overlap: 0.3
  scene: panoramas/forest.exr
stitch:
  calibration: calibration.yaml
  width: {}
  bands: 4
render:
  metric: {{kind: schwarzschild, r_obs: 10}}
  axis: {{yaw: 180}}
  camera: {{width: 48, height: 27, fov_deg: 100}}
sequence:
  frames: {}
  keyframes:
    r_obs: [[0, 10], [1, 5]]
outputs: {{png: true, exr: true}}
)",
                     name, stitch_width, frames);
}

}  // namespace relcam::test
