#pragma once
// The pan/tilt head's kinematic model: commanded axis angles -> the camera's pose in the world
// (rotation camera -> world and optical-centre position). Templated on the scalar type T so
// that the calibration (issue 5) can differentiate it with ceres::Jet; the simulator evaluates
// it with the ground-truth parameters.
//
// Frames (docs/conventions.md): world x forward, y left, z up; millimetres; the origin is the
// point of the pan axis nearest the tilt axis. The chain, applied to camera-frame vectors:
//
//   R_cw = R_pan R_tilt R_mount,     C = R_pan (o_tilt + R_tilt c)
//
//   pan_true  = pan.apply(pan_cmd),  tilt_true = tilt.apply(tilt_cmd)        (servo corrections)
//   R_pan     = rotation by -pan_true about the pan axis a_p = normalise(tan lx, tan ly, 1)
//               (lx, ly = pan_axis_tilt_deg: the axis leans toward +x and toward +y)
//   o_tilt    = (tilt_axis_offset_mm, 0, 0): where the tilt axis crosses the common
//               perpendicular of the two axes, in the pan arm's frame (forward of the pan axis)
//   R_tilt    = rotation by -tilt_true about u_t = (0, cos d, sin d), d = the tilt axis'
//               non-orthogonality to the pan axis (nominally u_t = y, left)
//   R_mount   = cameraToWorld(yaw_m, pitch_m, roll_m) of the camera on its plate
//               (camera_mount_deg = yaw, pitch, roll)
//   c         = camera_offset_mm: the optical centre relative to o_tilt, in the tilt arm's frame
//               (x along the optical axis when the mount rotation is zero, y left, z up)
//
// With every parameter at its identity value (zeros, scales 1) the pose is
// cameraToWorld(pan, tilt, 0) with the centre at the origin: the nominal model of mount.h.
// Rotations by a negative angle about an upward/leftward axis are what make positive pan turn
// right and positive tilt look up.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>

#include "relcam/common/error.h"

namespace relcam::yaml {
class Node;
}

namespace relcam::rig {

template <class T>
using Vec3T = Eigen::Matrix<T, 3, 1>;
template <class T>
using Mat3T = Eigen::Matrix<T, 3, 3>;

/// Commanded angle -> true angle of one axis (degrees):
/// true = offset_deg + scale * cmd + quadratic_per_deg * cmd^2.
template <class T>
struct AxisCorrection {
  T offset_deg = T(0);
  T scale = T(1);
  T quadratic_per_deg = T(0);
  [[nodiscard]] T apply(const T& cmd_deg) const {
    return offset_deg + scale * cmd_deg + quadratic_per_deg * cmd_deg * cmd_deg;
  }
};

template <class T>
struct KinematicParams {
  /// Layout of the parameter vector (toArray/fromArray), for a Ceres parameter block.
  enum Index : int {
    kPanAxisTiltX = 0,  ///< deg, lean of the pan axis toward +x
    kPanAxisTiltY,      ///< deg, lean of the pan axis toward +y
    kTiltAxisOffset,    ///< mm
    kTiltAxisNonOrtho,  ///< deg
    kCameraOffsetX,     ///< mm, tilt-arm frame
    kCameraOffsetY,     ///< mm
    kCameraOffsetZ,     ///< mm
    kMountYaw,          ///< deg
    kMountPitch,        ///< deg
    kMountRoll,         ///< deg
    kPanOffset,         ///< deg
    kPanScale,          ///< 1
    kPanQuadratic,      ///< 1/deg
    kTiltOffset,        ///< deg
    kTiltScale,         ///< 1
    kTiltQuadratic,     ///< 1/deg
    kParams
  };

  std::array<T, 2> pan_axis_tilt_deg{T(0), T(0)};
  T tilt_axis_offset_mm = T(0);
  T tilt_axis_nonorthogonality_deg = T(0);
  std::array<T, 3> camera_offset_mm{T(0), T(0), T(0)};
  std::array<T, 3> camera_mount_deg{T(0), T(0), T(0)};  ///< yaw, pitch, roll
  AxisCorrection<T> pan;
  AxisCorrection<T> tilt;

  static KinematicParams fromArray(const T* p) {
    KinematicParams k;
    k.pan_axis_tilt_deg = {p[kPanAxisTiltX], p[kPanAxisTiltY]};
    k.tilt_axis_offset_mm = p[kTiltAxisOffset];
    k.tilt_axis_nonorthogonality_deg = p[kTiltAxisNonOrtho];
    k.camera_offset_mm = {p[kCameraOffsetX], p[kCameraOffsetY], p[kCameraOffsetZ]};
    k.camera_mount_deg = {p[kMountYaw], p[kMountPitch], p[kMountRoll]};
    k.pan = {p[kPanOffset], p[kPanScale], p[kPanQuadratic]};
    k.tilt = {p[kTiltOffset], p[kTiltScale], p[kTiltQuadratic]};
    return k;
  }
  void toArray(T* p) const {
    p[kPanAxisTiltX] = pan_axis_tilt_deg[0];
    p[kPanAxisTiltY] = pan_axis_tilt_deg[1];
    p[kTiltAxisOffset] = tilt_axis_offset_mm;
    p[kTiltAxisNonOrtho] = tilt_axis_nonorthogonality_deg;
    for (int i = 0; i < 3; ++i) {
      p[kCameraOffsetX + i] = camera_offset_mm[static_cast<std::size_t>(i)];
      p[kMountYaw + i] = camera_mount_deg[static_cast<std::size_t>(i)];
    }
    p[kPanOffset] = pan.offset_deg;
    p[kPanScale] = pan.scale;
    p[kPanQuadratic] = pan.quadratic_per_deg;
    p[kTiltOffset] = tilt.offset_deg;
    p[kTiltScale] = tilt.scale;
    p[kTiltQuadratic] = tilt.quadratic_per_deg;
  }
  template <class U>
  [[nodiscard]] KinematicParams<U> cast() const {
    std::array<T, kParams> a;
    toArray(a.data());
    std::array<U, kParams> b;
    for (std::size_t i = 0; i < a.size(); ++i) b[i] = U(a[i]);
    return KinematicParams<U>::fromArray(b.data());
  }
};

template <class T>
struct CameraPoseT {
  Mat3T<T> camera_to_world;  ///< camera-frame vectors -> world
  Vec3T<T> centre_mm;        ///< optical centre in the world, mm
};
using CameraPose = CameraPoseT<double>;

namespace kin {

template <class T>
[[nodiscard]] T degToRad(const T& d) {
  return d * T(std::numbers::pi / 180.0);
}

/// Rotation by `angle` (radians, right-handed) about unit `axis` (Rodrigues).
template <class T>
[[nodiscard]] Mat3T<T> rotationAbout(const Vec3T<T>& a, const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle), s = sin(angle), v = T(1) - c;
  Mat3T<T> r;
  r << c + v * a.x() * a.x(), v * a.x() * a.y() - s * a.z(), v * a.x() * a.z() + s * a.y(),
      v * a.y() * a.x() + s * a.z(), c + v * a.y() * a.y(), v * a.y() * a.z() - s * a.x(),
      v * a.z() * a.x() - s * a.y(), v * a.z() * a.y() + s * a.x(), c + v * a.z() * a.z();
  return r;
}

/// common/sphere.h's cameraToWorld(yaw, pitch, roll) = Rz(-yaw) Ry(-pitch) Rx(roll), for any T.
template <class T>
[[nodiscard]] Mat3T<T> cameraToWorldT(const T& yaw, const T& pitch, const T& roll) {
  return rotationAbout<T>(Vec3T<T>::UnitZ(), -yaw) * rotationAbout<T>(Vec3T<T>::UnitY(), -pitch) *
         rotationAbout<T>(Vec3T<T>::UnitX(), roll);
}

}  // namespace kin

/// The pan axis' direction in the world (unit).
template <class T>
[[nodiscard]] Vec3T<T> panAxis(const KinematicParams<T>& k) {
  using std::tan;
  return Vec3T<T>(tan(kin::degToRad(k.pan_axis_tilt_deg[0])),
                  tan(kin::degToRad(k.pan_axis_tilt_deg[1])), T(1))
      .normalized();
}

/// The tilt axis' direction in the pan arm's frame (unit).
template <class T>
[[nodiscard]] Vec3T<T> tiltAxis(const KinematicParams<T>& k) {
  using std::cos;
  using std::sin;
  const T d = kin::degToRad(k.tilt_axis_nonorthogonality_deg);
  return Vec3T<T>(T(0), cos(d), sin(d));
}

/// The camera's pose for commanded axis angles (degrees), as the header comment defines it.
template <class T>
[[nodiscard]] CameraPoseT<T> cameraPose(const KinematicParams<T>& k, const T& pan_cmd_deg,
                                        const T& tilt_cmd_deg) {
  const T pan = kin::degToRad(k.pan.apply(pan_cmd_deg));
  const T tilt = kin::degToRad(k.tilt.apply(tilt_cmd_deg));
  const Mat3T<T> r_pan = kin::rotationAbout<T>(panAxis(k), -pan);
  const Mat3T<T> r_tilt = kin::rotationAbout<T>(tiltAxis(k), -tilt);
  const Mat3T<T> r_mount = kin::cameraToWorldT<T>(kin::degToRad(k.camera_mount_deg[0]),
                                                  kin::degToRad(k.camera_mount_deg[1]),
                                                  kin::degToRad(k.camera_mount_deg[2]));
  const Vec3T<T> o_tilt(k.tilt_axis_offset_mm, T(0), T(0));
  const Vec3T<T> c(k.camera_offset_mm[0], k.camera_offset_mm[1], k.camera_offset_mm[2]);
  CameraPoseT<T> p;
  p.camera_to_world = r_pan * r_tilt * r_mount;
  p.centre_mm = r_pan * (o_tilt + r_tilt * c);
  return p;
}

using Kinematics = KinematicParams<double>;

/// JSON with the keys of the rig config's `kinematics` section (docs/rig.md).
[[nodiscard]] nlohmann::json toJson(const Kinematics& k);
/// Strict: every key required, numbers only, no unknown keys.
[[nodiscard]] Expected<Kinematics> kinematicsFromJson(const nlohmann::json& j);
/// The rig config's `kinematics` mapping (every key optional, defaults = identity).
[[nodiscard]] Expected<Kinematics> parseKinematics(const yaml::Node& node);

}  // namespace relcam::rig
