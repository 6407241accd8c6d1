#pragma once
// Feature observations from a capture set's images: SIFT keypoints per shot (OpenCV), matched
// between the pairs of shots that the nominal model (identity head, the nominal lens) says
// overlap, kept when Lowe's ratio test passes, the match lands within `predict_px` of where
// the nominal rotation puts the keypoint and it is an inlier of the pair's RANSAC homography,
// and joined into tracks by union-find (a track that would hold two keypoints of one shot is
// dropped). The solver's residual cut removes the outliers that remain.

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <string>

#include "relcam/calib/rig_calibration.h"
#include "relcam/common/error.h"
#include "relcam/rig/capture_set.h"

namespace relcam::calib {

struct FeatureOptions {
  int max_features = 2000;  ///< SIFT keypoints per shot
  double ratio = 0.75;      ///< Lowe's ratio test
  /// A match must land this close to the nominal prediction (the nominal lens has no
  /// distortion: allow for it).
  double predict_px = 60.0;
  /// Per pair: RANSAC homography threshold (a turning camera, up to distortion and parallax)
  /// and the fewest inliers for the pair to count.
  double ransac_px = 4.0;
  std::size_t min_pair_matches = 15;
  std::function<void(const std::string&)> progress;
};

struct FeatureStats {
  std::size_t keypoints = 0;
  std::size_t pairs = 0;
  std::size_t matches = 0;
  std::size_t tracks = 0;
  std::size_t conflicting_tracks = 0;
};

/// Observations for calibrateRig(); the shots in capture order with their commanded angles.
[[nodiscard]] Expected<CalibrationInput> imageObservations(const std::filesystem::path& dir,
                                                           const rig::CaptureSet& set,
                                                           const lens::Lens& nominal,
                                                           const FeatureOptions& options,
                                                           FeatureStats* stats = nullptr);

}  // namespace relcam::calib
