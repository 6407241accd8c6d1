#pragma once
// A Mount made of hobby servos on a Maestro: the per-axis pulse <-> angle mapping, soft limits,
// speed and acceleration limits in the axis' units converted to the Maestro's, arrival by
// polling the controller's position, a mechanical settle time, a move timeout derived from the
// slewing model, error flags checked before and after every move, and the serial-timeout
// heartbeat while waiting.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "relcam/rig/clock.h"
#include "relcam/rig/maestro.h"
#include "relcam/rig/mount.h"

namespace relcam::rig {

/// One servo axis. Angles in degrees (pan, tilt) or millimetres (dolly): "units".
struct ServoAxisConfig {
  int channel = 0;
  double pulse_at_zero_us = 1500.0;  ///< pulse width at 0 units
  double us_per_unit = 10.0;         ///< signed: negative when the servo turns the other way
  AxisRange limits{-90.0, 90.0};     ///< soft limits, units
  double min_pulse_us = 500.0;       ///< the servo's safe pulse range
  double max_pulse_us = 2500.0;
  double max_speed = 0.0;  ///< units/s, 0 = unlimited
  double max_accel = 0.0;  ///< units/s^2, 0 = unlimited
  double park = 0.0;       ///< units
  double home = 0.0;       ///< units

  /// Pulse for a position, in qus; fails outside the soft limits or the pulse range.
  [[nodiscard]] Expected<std::uint16_t> toQus(double units, std::string_view axis) const;
  /// Position for a pulse in qus.
  [[nodiscard]] double fromQus(std::uint16_t qus) const;
  /// Maestro speed (qus per 10 ms) not exceeding max_speed; 0 when unlimited; at least 1.
  [[nodiscard]] std::uint16_t maestroSpeed() const;
  /// Maestro acceleration (qus per 10 ms per 80 ms) not exceeding max_accel; 0 when unlimited.
  [[nodiscard]] std::uint8_t maestroAcceleration() const;
};

struct ServoMountConfig {
  ServoAxisConfig pan;
  ServoAxisConfig tilt;
  std::optional<ServoAxisConfig> dolly;
  std::chrono::milliseconds settle{300};  ///< mechanical settling after the pulse arrives
  std::chrono::milliseconds poll{20};     ///< position polling interval
  /// Move timeout = factor x the model's slew time + margin.
  double timeout_factor = 2.0;
  std::chrono::milliseconds timeout_margin{1000};
  MaestroOptions maestro;  ///< channel settings are filled from the axes
};

class ServoMount final : public Mount {
 public:
  /// `transport` and `clock` must outlive the mount.
  ServoMount(UsbTransport& transport, Clock& clock, ServoMountConfig config,
             std::string driver_name = "maestro");

  [[nodiscard]] std::string_view driver() const override { return driver_name_; }
  Expected<void> connect() override;
  Expected<MountPose> moveTo(const MountPose& target) override;
  Expected<MountStatus> status() override;
  Expected<MountPose> park() override;
  Expected<MountPose> home() override;
  void emergencyStop() override { stop_.store(true); }
  void clearEmergencyStop() override { stop_.store(false); }
  [[nodiscard]] const MountLimits& limits() const override { return limits_; }

  [[nodiscard]] Maestro& maestro() { return maestro_; }
  [[nodiscard]] const ServoMountConfig& config() const { return config_; }

 private:
  struct AxisRef {
    const char* name;
    const ServoAxisConfig* cfg;
  };
  [[nodiscard]] std::vector<AxisRef> axes() const;
  Expected<void> checkErrors(const maestro::Variables& v, std::string_view when);
  MountPose poseFrom(const maestro::Variables& v) const;
  Expected<void> freeze();

  Clock& clock_;
  ServoMountConfig config_;
  Maestro maestro_;
  MountLimits limits_;
  std::string driver_name_;
  std::atomic<bool> stop_{false};
};

}  // namespace relcam::rig
