#pragma once
// Rig configuration (config/rig-*.yaml, docs/rig.md): which mount and camera drivers, the
// servo channel map and pulse <-> angle mapping, soft limits, speed and acceleration limits,
// settle time, camera mode and locked exposure. Parsed strictly with common/yaml.h: unknown
// keys, wrong types and out-of-range values are errors naming file:line:column.

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "relcam/common/error.h"
#include "relcam/rig/camera.h"
#include "relcam/rig/clock.h"
#include "relcam/rig/mount.h"
#include "relcam/rig/servo_mount.h"
#include "relcam/rig/sim_camera.h"
#include "relcam/rig/sim_mount.h"
#include "relcam/rig/sim_scene.h"
#include "relcam/rig/v4l2_camera.h"

namespace relcam::rig {

struct RigConfig {
  std::string name;
  std::string source;  ///< file it came from

  std::string mount_driver;    ///< "sim" | "maestro"
  std::string maestro_serial;  ///< maestro: iSerialNumber, empty = the only one
  maestro::Model maestro_model = maestro::Model::kMicro6;
  bool maestro_model_set = false;
  ServoMountConfig mount;
  SimMountOptions sim_mount;
  /// mount.sim.faults, camera.sim.faults: injected device faults (sim drivers only; not part of
  /// toJson(), so a capture resumes once the fault is taken out of the config).
  std::vector<SimFault> sim_mount_faults;
  std::vector<SimFault> sim_camera_faults;
  /// mount.approach_deg: one-sided approach of every shot (CaptureOptions::approach_deg).
  double approach_deg = 0.0;

  std::string camera_driver;                  ///< "sim" | "v4l2"
  std::string camera_device;                  ///< v4l2: stable path (/dev/v4l/by-id/...)
  std::string camera_pixel_format = "mjpeg";  ///< v4l2: mjpeg | yuyv
  SimCameraOptions camera;                    ///< mode, field of view, exposure (all drivers)
  /// camera.sim.scene: the physically modelled scene camera (sim driver), else the pinhole.
  std::optional<SceneOptions> sim_scene;
  std::string sim_scene_near = "room";  ///< camera.sim.scene.near: room | none

  /// The configuration as JSON, for capture.json "rig" (without `source`).
  [[nodiscard]] nlohmann::json toJson() const;
};

[[nodiscard]] Expected<RigConfig> loadRigConfig(const std::filesystem::path& path);
[[nodiscard]] Expected<RigConfig> parseRigConfig(std::string_view text, std::string file_name);

/// A mount and a camera built from a config. The simulated camera looks along the simulated
/// mount's true pose.
struct Rig {
  std::unique_ptr<UsbTransport> transport;  ///< maestro driver only
  std::unique_ptr<V4l2Io> v4l2_io;          ///< v4l2 driver only
  std::unique_ptr<Mount> mount;
  std::unique_ptr<Camera> camera;
  SimMount* sim_mount = nullptr;  ///< set for the sim driver (ground truth)
  /// The scene the simulated camera renders (camera.sim.scene), else null.
  std::shared_ptr<const SimScene> scene;
  /// Writes dir/ground-truth.json for the capture set in `dir` when the rig has a scene (else
  /// does nothing).
  [[nodiscard]] Expected<void> writeGroundTruth(const std::filesystem::path& dir) const;
  /// Ground truth for capture.json (sim mount), else empty.
  [[nodiscard]] std::function<std::optional<MountPose>()> truth() const;
};

/// The driver registry: name -> factory (style.md: explicit, no self-registration).
/// Devices are opened lazily (Mount::connect, Camera::open), so a rig is built without its
/// hardware attached.
[[nodiscard]] Expected<Rig> makeRig(const RigConfig& config, Clock& clock,
                                    Environment environment = {});

}  // namespace relcam::rig
