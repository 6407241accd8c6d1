#pragma once
// Synthetic observations for validating the rig calibration without feature detection: known
// points of a simulated scene projected through the TRUE model (rig::SimScene's lens and
// kinematics) with Gaussian pixel noise. Points are drawn by casting rays in uniformly random
// directions from the head's origin: a ray that meets the near geometry gives a near point,
// one that misses gives a point at infinity (the far environment). A point is observed in a
// shot when it projects inside the image and nothing of the near geometry hides it from the
// shot's optical centre.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "relcam/calib/rig_calibration.h"
#include "relcam/calib/rig_model.h"
#include "relcam/rig/mount.h"
#include "relcam/rig/sim_scene.h"

namespace relcam::calib {

struct SyntheticOptions {
  std::size_t points = 3000;  ///< rays cast from the origin (near hits + far misses)
  double pixel_sigma = 0.3;   ///< Gaussian noise per pixel coordinate
  std::uint64_t seed = 1;
  /// Near tracks given a range reference (the nearest well-seen ones), measured with
  /// Gaussian error of `range_sigma_mm`.
  std::size_t range_references = 1;
  double range_sigma_mm = 2.0;
  /// Points beyond this distance from the origin count as far (their rays are kept as
  /// directions).
  double max_near_mm = 20000;
};

struct SyntheticCapture {
  CalibrationInput input;
  /// Truth per track, homogeneous as the solver's points (rig_model.h): (X / kPointUnitMm, 1)
  /// for near points, (d, 0) for directions.
  std::vector<Eigen::Vector4d> points;
  std::size_t near_tracks = 0;
};

/// `axes`: per shot, the axis angles the kinematic model is fed (the commanded angles), which
/// go into the observations; `true_axes` (empty = `axes`): what the head really did (a capture
/// set's `truth`: backlash and pointing noise), which the points are projected with.
[[nodiscard]] SyntheticCapture synthesizeObservations(
    const rig::SimScene& scene, const std::vector<rig::MountPose>& axes,
    const SyntheticOptions& options, const std::vector<rig::MountPose>& true_axes = {});

}  // namespace relcam::calib
