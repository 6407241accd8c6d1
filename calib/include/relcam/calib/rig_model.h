#pragma once
// The rig calibration's measurement model, templated for ceres::Jet (automatic derivatives
// through common/lens.h and rig/kinematics.h).
//
// One observation: a feature track seen in a shot at commanded axis angles (pan, tilt) at
// pixel (u, v). The track's point is homogeneous, (X, w) with X in metres (kPointUnitMm) and
// the point at X / w: near points have w > 0, points at infinity (the far environment) w = 0,
// so one parameterisation serves both and a track need not be classified before the solve
// (metres keep X and w of a point a few metres away of similar size, which the solver's
// conditioning needs). The point in the camera frame is
//
//   p_cam = R_cw(pan, tilt)^T (kPointUnitMm X - w C(pan, tilt))   (R_cw, C mm: rig::cameraPose)
//
// and the residual is lens.project(p_cam) - (u, v), in pixels. A point behind the camera or
// where the lens folds makes the evaluation fail (Ceres then rejects the step).

#include <Eigen/Core>

#include "relcam/common/lens.h"
#include "relcam/rig/kinematics.h"

namespace relcam::calib {

/// Millimetres per unit of a homogeneous point's X.
inline constexpr double kPointUnitMm = 1000.0;

/// Lens templates selectable at run time: BrownConrady or Fisheye (common/lens.h).
template <template <class> class LensT>
struct RigReprojection {
  double pan_cmd_deg = 0;
  double tilt_cmd_deg = 0;
  double u = 0;
  double v = 0;

  /// `kin`: rig::KinematicParams layout (16); `lens`: LensT::fromArray layout; `point`: X, w.
  /// (The solver keeps X a unit bearing and w the inverse distance in 1/m.)
  template <class T>
  bool operator()(const T* kin, const T* lens, const T* point, T* residual) const {
    const auto k = rig::KinematicParams<T>::fromArray(kin);
    const rig::CameraPoseT<T> pose = rig::cameraPose(k, T(pan_cmd_deg), T(tilt_cmd_deg));
    const rig::Vec3T<T> x(point[0], point[1], point[2]);
    const rig::Vec3T<T> p =
        pose.camera_to_world.transpose() * (T(kPointUnitMm) * x - point[3] * pose.centre_mm);
    const LensT<T> l = LensT<T>::fromArray(lens);
    const auto px = l.project(p);
    if (!px) return false;
    residual[0] = px->x() - T(u);
    residual[1] = px->y() - T(v);
    return true;
  }
};

/// A scale reference: the distance of a track's point from the origin (on the pan axis),
/// measured by the user (tape, laser), as a prior residual
/// (kPointUnitMm |X| / w - distance) / sigma on the point (X, w).
struct RangePrior {
  double distance_mm = 0;
  double sigma_mm = 1;
  template <class T>
  bool operator()(const T* point, T* residual) const {
    using std::sqrt;
    const T n = sqrt(point[0] * point[0] + point[1] * point[1] + point[2] * point[2]);
    if (!(point[3] > T(0))) return false;
    residual[0] = (T(kPointUnitMm) * n / point[3] - T(distance_mm)) / T(sigma_mm);
    return true;
  }
};

}  // namespace relcam::calib
