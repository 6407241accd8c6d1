#pragma once
// Rig calibration (issue 5): the head's kinematic model (rig/kinematics.h) and the lens
// (common/lens.h) estimated with Ceres from feature tracks seen in a capture set of a scene
// with near and far features. docs/calib.md describes the model, the gauge and the file.
//
// Unknowns: the 16 kinematic parameters (each fixed or free per run), the lens intrinsics
// (each fixed or free), and one homogeneous point per track (near points X/w in mm, far points
// w = 0). Residuals: reprojection in pixels under a robust loss (Huber), plus optional range
// priors that fix the scale.
//
// Gauge (what images of a rotating camera cannot tell, fixed by default):
//  - the world's orientation: the world z axis is the pan axis (pan_axis_tilt fixed at 0) and
//    the world x axis is the pan arm at commanded pan 0 (pan offset fixed at 0);
//  - the tilt zero: a tilt offset is the same as a pitch of the camera on its plate (with the
//    offset vector turned accordingly), so the tilt offset is fixed at 0 and the mount pitch
//    carries it;
//  - the scale: multiplying every length (points, camera offset, tilt-axis offset) by s leaves
//    every image unchanged, so the offset in millimetres needs at least one measured length: a
//    RangeReference (a feature's distance from the head). Without one, or without near
//    features, the offset is reported unobservable.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/lens.h"
#include "relcam/rig/kinematics.h"

namespace relcam::calib {

inline constexpr int kKinParams = rig::Kinematics::kParams;                 // 16
inline constexpr int kMaxLensParams = lens::BrownConrady<double>::kParams;  // 9

/// Commanded axis angles of one shot (degrees).
struct ShotAxes {
  double pan_cmd_deg = 0;
  double tilt_cmd_deg = 0;
};

struct Observation {
  std::size_t shot = 0;
  std::size_t track = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};

/// A measured distance (mm) from the head's origin (the pan axis) to a track's point.
struct RangeReference {
  std::size_t track = 0;
  double distance_mm = 0;
  double sigma_mm = 5;
};

struct CalibrationInput {
  int width = 0;
  int height = 0;
  std::vector<ShotAxes> shots;
  std::size_t track_count = 0;
  std::vector<Observation> observations;
  std::vector<RangeReference> ranges;
};

/// Names of the kinematic parameters in the calibration file, by KinematicParams::Index.
[[nodiscard]] const std::array<const char*, kKinParams>& kinematicParamNames();
/// Names of the lens parameters of a model, in fromArray order.
[[nodiscard]] std::vector<const char*> lensParamNames(lens::Lens::Model model);
/// The lens parameters in fromArray order (9 or 7 used).
[[nodiscard]] std::array<double, kMaxLensParams> lensToArray(const lens::Lens& l);
void lensFromArray(lens::Lens& l, const double* p);

/// The gauge-fixing default: every kinematic parameter free but the pan axis lean, the pan
/// offset and the tilt offset.
[[nodiscard]] std::array<bool, kKinParams> defaultKinematicsFree();
/// Default free lens parameters: everything but k3 (Brown-Conrady) or k3, k4 (fisheye).
[[nodiscard]] std::vector<bool> defaultLensFree(lens::Lens::Model model);

struct RigCalibrationOptions {
  lens::Lens initial_lens;             ///< the model and its starting values
  rig::Kinematics initial_kinematics;  ///< starting values (identity = the nominal head)
  std::array<bool, kKinParams> kinematics_free = defaultKinematicsFree();
  std::vector<bool> lens_free;     ///< empty = defaultLensFree(initial_lens.model)
  double huber_px = 1.0;           ///< robust loss scale
  double initial_depth_mm = 2000;  ///< starting distance of every track's point
  /// After the first solve, observations with a residual above max(outlier_px, 5 sigma) are
  /// dropped and the problem is solved again (sigma from the median residual; 0 = no pass).
  double outlier_px = 3.0;
  /// Solve first with the offsets held (rotations, lens and servo only), then with everything.
  bool rotation_stage = true;
  /// Hold every track's distance (inverse depth) at its starting value (the rotation stage).
  bool hold_depths = false;
  int max_iterations = 200;
  int threads = 2;
  bool covariance = true;
  /// Progress lines (stderr in the tool); may be empty.
  std::function<void(const std::string&)> progress;
};

struct Residuals {
  double rms_px = 0;
  double median_px = 0;
  double max_px = 0;
  std::size_t observations = 0;  ///< used in the final solve
  std::size_t outliers = 0;      ///< dropped by the outlier pass
  std::size_t tracks = 0;        ///< tracks with at least two observations
  std::size_t shots = 0;
};

struct RigCalibration {
  int width = 0;
  int height = 0;
  lens::Lens lens;
  std::array<double, kMaxLensParams> lens_std{};  ///< fromArray order; 0 where fixed
  std::vector<bool> lens_free;
  rig::Kinematics kinematics;
  std::array<double, kKinParams> kinematics_std{};  ///< 0 where fixed
  std::array<bool, kKinParams> kinematics_free{};
  Residuals residuals;
  bool covariance_ok = false;
  /// Parameters the data cannot determine (names from kinematicParamNames/lensParamNames): in
  /// the numerical null space of the normal equations (standard deviation reported infinite) or
  /// with a standard deviation beyond any useful value (2 mm for offsets, 0.5 deg for angles,
  /// 0.005 for servo gains, 1e-4/deg for their non-linearity, 2 % of f for the intrinsics).
  std::vector<std::string> unobservable;
  /// Human-readable findings: degeneracies and what to do about them.
  std::vector<std::string> diagnostics;
  double solve_seconds = 0;
  /// Points of the tracks: unit bearing X and inverse distance w (1/m), the point at
  /// kPointUnitMm X / w mm (rig_model.h); for inspection.
  std::vector<Eigen::Vector4d> points;
};

/// Solves the rig calibration. Fails (kInvalidArgument) on inputs that cannot be solved at all
/// (no shots, no observations, indices out of range); degeneracies that leave parameters
/// undetermined are reported in RigCalibration::unobservable and ::diagnostics instead.
[[nodiscard]] Expected<RigCalibration> calibrateRig(const CalibrationInput& input,
                                                    const RigCalibrationOptions& options);

/// The offset of the optical centre from the tilt axis as plate instructions: "slide the camera
/// 6.4 mm back and 1.2 mm left" (tilt-arm frame: x forward, y left, z up), or a statement that
/// it is on the axes when every component is below `threshold_mm`. Mentions the uncertainty
/// and, when present, the tilt axis' own offset from the pan axis (which the plate cannot fix).
[[nodiscard]] std::string plateAdvice(const RigCalibration& cal, double threshold_mm = 0.5);

}  // namespace relcam::calib
