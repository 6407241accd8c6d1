#include "relcam/render/camera.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

namespace relcam::render {

Expected<Projection> parseProjection(std::string_view name) {
  if (name == "pinhole") return Projection::kPinhole;
  if (name == "equirect") return Projection::kEquirect;
  if (name == "fisheye") return Projection::kFisheye;
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("unknown camera '{}' (pinhole, equirect, fisheye)", name));
}

std::string_view projectionName(Projection p) {
  switch (p) {
    case Projection::kPinhole: return "pinhole";
    case Projection::kEquirect: return "equirect";
    case Projection::kFisheye: return "fisheye";
  }
  return "?";
}

double OutputCamera::focalPx() const {
  const double half = degToRad(fov_deg) / 2.0;
  if (projection == Projection::kFisheye) return (width / 2.0) / half;
  return (width / 2.0) / std::tan(half);
}

std::optional<Vec3> OutputCamera::cameraDirection(double x, double y) const {
  const double dx = x - width / 2.0, dy = y - height / 2.0;
  switch (projection) {
    case Projection::kPinhole: return Vec3(focalPx(), -dx, -dy).normalized();
    case Projection::kEquirect: return directionFromEquirect(x / width, y / height);
    case Projection::kFisheye: {
      const double r = std::hypot(dx, dy), theta = r / focalPx();
      if (theta > std::numbers::pi) return std::nullopt;
      if (r == 0.0) return Vec3::UnitX();
      const double s = std::sin(theta) / r;
      return Vec3(std::cos(theta), -dx * s, -dy * s);
    }
  }
  return std::nullopt;
}

std::optional<Eigen::Vector2d> OutputCamera::project(const Vec3& world) const {
  const Vec3 d = toWorld().transpose() * world.normalized();
  switch (projection) {
    case Projection::kPinhole: {
      if (d.x() <= 0) return std::nullopt;
      const double f = focalPx();
      return Eigen::Vector2d(width / 2.0 - f * d.y() / d.x(), height / 2.0 - f * d.z() / d.x());
    }
    case Projection::kEquirect: {
      const Eigen::Vector2d uv = equirectFromDirection(d);
      return Eigen::Vector2d(uv.x() * width, uv.y() * height);
    }
    case Projection::kFisheye: {
      const double theta = std::atan2(std::hypot(d.y(), d.z()), d.x());
      const double t = std::hypot(d.y(), d.z());
      const double r = focalPx() * theta;
      if (t == 0.0) return Eigen::Vector2d(width / 2.0, height / 2.0);
      return Eigen::Vector2d(width / 2.0 - r * d.y() / t, height / 2.0 - r * d.z() / t);
    }
  }
  return std::nullopt;
}

Expected<void> OutputCamera::validate() const {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("image size {}x{} outside 1..16384", width, height));
  }
  if (projection == Projection::kPinhole && !(fov_deg > 0.0 && fov_deg < 179.0)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("pinhole field of view {} deg outside (0, 179)", fov_deg));
  }
  if (projection == Projection::kFisheye && !(fov_deg > 0.0 && fov_deg <= 360.0)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("fisheye field of view {} deg outside (0, 360]", fov_deg));
  }
  if (!std::isfinite(yaw) || !std::isfinite(pitch) || !std::isfinite(roll)) {
    return fail(ErrorCode::kInvalidArgument, "camera orientation must be finite");
  }
  return {};
}

}  // namespace relcam::render
