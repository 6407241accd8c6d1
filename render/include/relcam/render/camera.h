#pragma once
// The output camera: pinhole (horizontal field of view), full equirectangular 360 x 180, or
// equidistant fisheye; oriented by yaw, pitch and roll (common/sphere.h conventions).
// Pixel coordinates are continuous: pixel (i, j) covers [i, i+1) x [j, j+1), x to the right,
// y down, so its centre is (i + 0.5, j + 0.5).

#include <optional>
#include <string_view>

#include "relcam/common/error.h"
#include "relcam/common/sphere.h"

namespace relcam::render {

enum class Projection { kPinhole = 0, kEquirect = 1, kFisheye = 2 };

[[nodiscard]] Expected<Projection> parseProjection(std::string_view name);
[[nodiscard]] std::string_view projectionName(Projection p);

struct OutputCamera {
  Projection projection = Projection::kPinhole;
  int width = 1280, height = 720;
  double fov_deg = 90.0;  ///< horizontal field of view (pinhole, fisheye); equirect: 360
  double yaw = 0.0, pitch = 0.0, roll = 0.0;  ///< radians

  [[nodiscard]] Mat3 toWorld() const { return cameraToWorld(yaw, pitch, roll); }
  /// Focal length in pixels: pinhole (W/2)/tan(fov/2); fisheye (W/2)/(fov/2) (r = f theta).
  [[nodiscard]] double focalPx() const;
  /// Unit direction in the camera frame through pixel coordinates (x, y); nullopt outside the
  /// fisheye's image circle (theta > pi).
  [[nodiscard]] std::optional<Vec3> cameraDirection(double x, double y) const;
  [[nodiscard]] std::optional<Vec3> worldDirection(double x, double y) const {
    auto d = cameraDirection(x, y);
    if (!d) return std::nullopt;
    return toWorld() * *d;
  }
  /// Pixel coordinates of a world direction, nullopt if it is not in front of the camera.
  [[nodiscard]] std::optional<Eigen::Vector2d> project(const Vec3& world) const;
  [[nodiscard]] Expected<void> validate() const;
};

}  // namespace relcam::render
