#pragma once
// A simulated pinhole camera on the rig: each pixel's ray is turned into the world by the
// head's attitude (cameraToWorld(yaw, pitch, 0) of common/sphere.h) and coloured by an
// environment function of the world direction (linear RGB in [0, 1]), scaled by the exposure
// and encoded as 8-bit sRGB. Deterministic: the same attitude gives the same bytes.
// It streams at a fixed frame interval on the injected Clock, so capture(not_before) waits for
// the next frame that starts after not_before, as a real camera's stale-frame dropping would.
// Faults: disconnect (ENODEV until reconnected), stall (capture times out with ETIMEDOUT).
// setRenderer() swaps the pinhole for the physically modelled scene camera (sim_scene.h: lens
// model, head kinematics, near geometry, vignetting, noise), keeping the stream and the faults.

#include <Eigen/Core>
#include <functional>
#include <mutex>

#include "relcam/rig/camera.h"
#include "relcam/rig/mount.h"
#include "relcam/rig/sim_faults.h"

namespace relcam::rig {

using Environment = std::function<Eigen::Vector3f(const Eigen::Vector3d& world_dir)>;

/// A test scene: smooth colour by direction plus a 15-degree checker in yaw and pitch, so
/// every view is distinct and a wrong attitude shows.
[[nodiscard]] Eigen::Vector3f defaultEnvironment(const Eigen::Vector3d& world_dir);

struct SimCameraOptions {
  int width = 640;
  int height = 480;
  double hfov_deg = 60.0;
  Exposure exposure;
  /// Exposure that maps environment value 1.0 to full scale.
  double reference_exposure_us = 10000.0;
  Clock::Duration frame_interval = std::chrono::milliseconds(33);
  Clock::Duration capture_timeout = std::chrono::seconds(2);
};

class SimCamera final : public Camera {
 public:
  /// `attitude` returns the head's true pose when a frame is exposed (e.g. SimMount::truePose).
  SimCamera(Clock& clock, SimCameraOptions options, Environment environment,
            std::function<MountPose()> attitude);

  Expected<void> open() override;
  void close() override;
  [[nodiscard]] CameraInfo info() const override;
  Expected<Frame> capture(Clock::TimePoint not_before) override;

  /// Renders the view at (yaw, pitch) degrees (what capture() does, without the stream).
  [[nodiscard]] Frame render(double yaw_deg, double pitch_deg) const;

  /// Makes captured frames with `renderer(true axis angles, exposure)` instead of render():
  /// the physically modelled scene (sim_scene.h) plugs in here. Empty = render().
  using FrameRenderer = std::function<Frame(const MountPose&, const Exposure&)>;
  void setRenderer(FrameRenderer renderer) { renderer_ = std::move(renderer); }

  // Faults
  void unplug();
  void replug();
  /// The next `n` captures stall until their timeout.
  void stallNext(int n);
  /// Faults fired by capture request number (sim_faults.h; camera.sim.faults).
  void setFaults(std::vector<SimFault> faults);
  [[nodiscard]] int opens() const { return opens_; }

 private:
  Clock& clock_;
  SimCameraOptions options_;
  Environment env_;
  std::function<MountPose()> attitude_;
  FrameRenderer renderer_;
  mutable std::mutex mutex_;
  bool open_ = false;
  bool plugged_ = true;
  int stall_ = 0;
  int opens_ = 0;
  std::vector<SimFault> faults_;
  int captures_ = 0;                           ///< capture requests so far
  std::optional<Clock::TimePoint> replug_at_;  ///< a scheduled unplug ends here
  void replugIfDueLocked();
  std::uint64_t sequence_ = 0;
  Clock::TimePoint stream_start_{};
};

}  // namespace relcam::rig
