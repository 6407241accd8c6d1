#pragma once
// Directions, spherical coordinates and rotations: the world and camera conventions that the
// rig, the stitcher and the renderer share (docs/conventions.md).
//
// World frame: right-handed, x forward (yaw 0, pitch 0), y left, z up (zenith).
// Yaw is positive turning right (clockwise seen from above), pitch positive looking up.
// Equirectangular images (as Hugin and PTGui write them): the view from inside, the centre
// column is yaw 0, u grows as the viewer turns right, row 0 is the zenith. With u, v in [0, 1]
// over the image (pixel i's centre at u = (i + 0.5) / width):
//   yaw = (u - 1/2) 2 pi,  pitch = (1/2 - v) pi.
// A camera frame uses the same axes: x along the optical axis, y to the left of the image,
// z up the image. Roll is positive when the image's up vector turns toward its right.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

namespace relcam {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

struct YawPitch {
  double yaw = 0.0, pitch = 0.0;  ///< radians; yaw in (-pi, pi], pitch in [-pi/2, pi/2]
};

/// Unit direction of (yaw, pitch): (cos p cos y, -cos p sin y, sin p).
[[nodiscard]] inline Vec3 directionFromYawPitch(double yaw, double pitch) {
  const double cp = std::cos(pitch);
  return {cp * std::cos(yaw), -cp * std::sin(yaw), std::sin(pitch)};
}

/// Inverse of directionFromYawPitch for any non-zero vector (atan2 forms: exact at the poles).
[[nodiscard]] inline YawPitch yawPitchFromDirection(const Vec3& d) {
  return {std::atan2(-d.y(), d.x()), std::atan2(d.z(), std::hypot(d.x(), d.y()))};
}

/// Direction at equirectangular coordinates u, v in [0, 1].
[[nodiscard]] inline Vec3 directionFromEquirect(double u, double v) {
  return directionFromYawPitch((u - 0.5) * 2.0 * std::numbers::pi, (0.5 - v) * std::numbers::pi);
}

/// Equirectangular coordinates (u in [0, 1), v in [0, 1]) of a direction.
[[nodiscard]] inline Eigen::Vector2d equirectFromDirection(const Vec3& d) {
  const YawPitch yp = yawPitchFromDirection(d);
  double u = yp.yaw / (2.0 * std::numbers::pi) + 0.5;
  if (u >= 1.0) u -= 1.0;
  return {u, 0.5 - yp.pitch / std::numbers::pi};
}

/// Rotation taking camera-frame vectors to the world: Rz(-yaw) Ry(-pitch) Rx(roll), so the
/// camera's x axis points at directionFromYawPitch(yaw, pitch).
[[nodiscard]] inline Mat3 cameraToWorld(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(-yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(-pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}

/// Angle between two vectors, atan2(|a x b|, a.b): accurate near 0 and pi.
[[nodiscard]] inline double angleBetween(const Vec3& a, const Vec3& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

/// A unit vector perpendicular to unit `a` (stable choice: crosses the axis least aligned).
[[nodiscard]] inline Vec3 anyPerpendicular(const Vec3& a) {
  const Vec3 helper = std::abs(a.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return a.cross(helper).normalized();
}

[[nodiscard]] constexpr double degToRad(double d) { return d * std::numbers::pi / 180.0; }
[[nodiscard]] constexpr double radToDeg(double r) { return r * 180.0 / std::numbers::pi; }

}  // namespace relcam
