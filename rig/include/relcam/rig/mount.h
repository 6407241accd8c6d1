#pragma once
// The Mount interface: a pan/tilt head with an optional dolly axis.
//
// Conventions (common/include/relcam/common/sphere.h): pan is the yaw of the optical axis,
// positive turning right seen from above; tilt is its pitch, positive looking up; both in
// degrees, 0/0 looking along world x. The dolly position is in millimetres along the rail.
// Until a calibration refines it, a commanded (pan, tilt) is taken as the camera's (yaw,
// pitch) with zero roll.

#include <optional>
#include <string>
#include <string_view>

#include "relcam/common/error.h"

namespace relcam::rig {

struct MountPose {
  double pan_deg = 0.0;
  double tilt_deg = 0.0;
  std::optional<double> dolly_mm;  ///< set when the mount has a dolly axis
};

/// Soft limits of one axis, in its unit (degrees or mm).
struct AxisRange {
  double min = 0.0;
  double max = 0.0;
  [[nodiscard]] bool contains(double v) const { return v >= min && v <= max; }
};

struct MountLimits {
  AxisRange pan;
  AxisRange tilt;
  std::optional<AxisRange> dolly;
};

struct MountStatus {
  bool connected = false;
  MountPose position;  ///< reported (from the controller), valid when position_known
  /// False while the controller has no position to report: a Maestro channel that has had no
  /// target since power-up reads 0 (servo off, shaft wherever it rests), which is no angle.
  bool position_known = false;
  std::string latched_errors;  ///< decoded controller error flags, empty if none
  bool emergency_stopped = false;
};

class Mount {
 public:
  virtual ~Mount() = default;
  [[nodiscard]] virtual std::string_view driver() const = 0;
  /// Opens the controller (a no-op when connected).
  virtual Expected<void> connect() = 0;
  /// Moves to `target`, waits until the controller reports arrival and the settle time has
  /// passed, and returns the reported position. A target outside the soft limits is refused
  /// (kInvalidArgument) before anything moves. A mount without a dolly ignores dolly_mm; a
  /// mount with one keeps the dolly where it is when dolly_mm is not set.
  virtual Expected<MountPose> moveTo(const MountPose& target) = 0;
  /// Reported position and error flags.
  virtual Expected<MountStatus> status() = 0;
  /// The configured park (safe rest) position, then releases nothing: servos hold.
  virtual Expected<MountPose> park() = 0;
  /// The configured home (reference) position.
  virtual Expected<MountPose> home() = 0;
  /// Thread-safe: freezes the axes where they are; moves fail until clearEmergencyStop().
  virtual void emergencyStop() = 0;
  virtual void clearEmergencyStop() = 0;
  [[nodiscard]] virtual const MountLimits& limits() const = 0;
};

}  // namespace relcam::rig
