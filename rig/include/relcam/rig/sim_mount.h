#pragma once
// The simulated head: the real ServoMount and Maestro driver over a FakeMaestro, plus what a
// real head adds beyond the controller's commanded pulse: gear backlash (the shaft lags by half
// the backlash behind the direction it last moved in) and angle noise (a Gaussian that is a
// seeded hash of the reported pose, so a target always lands on the same true angles).
// truePose() is the ground truth a simulated camera looks along; moveTo() returns what the
// controller reports, as on real hardware.

#include <cstdint>
#include <memory>
#include <mutex>

#include "relcam/rig/fake_maestro.h"
#include "relcam/rig/servo_mount.h"
#include "relcam/rig/sim_faults.h"

namespace relcam::rig {

struct SimMountOptions {
  maestro::Model model = maestro::Model::kMicro6;
  std::string serial = "SIM00001";
  double backlash_deg = 0.0;  ///< total play per axis (dolly: mm)
  double noise_deg = 0.0;     ///< standard deviation (dolly: mm), hashed from the position
  std::uint64_t seed = 1;
};

class SimMount final : public Mount {
 public:
  SimMount(Clock& clock, ServoMountConfig config, SimMountOptions options);

  [[nodiscard]] std::string_view driver() const override { return "sim"; }
  Expected<void> connect() override;
  Expected<MountPose> moveTo(const MountPose& target) override;
  Expected<MountStatus> status() override;
  Expected<MountPose> park() override;
  Expected<MountPose> home() override;
  void emergencyStop() override { mount_.emergencyStop(); }
  void clearEmergencyStop() override { mount_.clearEmergencyStop(); }
  [[nodiscard]] const MountLimits& limits() const override { return mount_.limits(); }

  /// Where the axes really are after the last completed move (ground truth).
  [[nodiscard]] MountPose truePose() const;
  [[nodiscard]] FakeMaestro& device() { return *device_; }
  [[nodiscard]] ServoMount& servoMount() { return mount_; }
  /// Faults fired by move number, the approach move included (sim_faults.h; mount.sim.faults).
  void setFaults(std::vector<SimFault> faults);

 private:
  void settleTruth(const MountPose& reported);
  void fireFaults();
  void applyFaults(const std::vector<SimFault>& due);
  void replugIfDue();

  Clock& clock_;
  SimMountOptions options_;
  std::unique_ptr<FakeMaestro> device_;
  ServoMount mount_;
  mutable std::mutex mutex_;
  MountPose truth_;
  MountPose last_;
  bool has_last_ = false;
  int dir_[3] = {0, 0, 0};
  std::vector<SimFault> faults_;
  int moves_ = 0;
  bool unplugged_ = false;  ///< by a scheduled fault
  bool power_cycled_ = false;
  std::optional<Clock::TimePoint> replug_at_;
};

}  // namespace relcam::rig
