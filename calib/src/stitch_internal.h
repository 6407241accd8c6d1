#pragma once
// Pieces shared by the stitcher's translation units (calib/src only; includes OpenCV).

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <opencv2/core.hpp>
#include <vector>

#include "relcam/calib/stitch.h"
#include "relcam/common/lens.h"

namespace relcam::calib::detail {

/// One placed shot for the photometry and the blend.
struct PlacedShot {
  const cv::Mat* bgr = nullptr;                            ///< 8-bit sRGB, BGR order (OpenCV)
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< camera -> world
  double exposure = 1;  ///< recorded exposure relative to the set's median (time x gain)
};

struct Photometry {
  std::vector<double> gain;   ///< per shot
  std::array<double, 4> b{};  ///< log V = sum_k b_k x^k, x = (theta / theta_max)^2
  std::size_t samples = 0;
  double rms_log = 0;  ///< residual RMS of the fit (natural log of brightness)
};

/// Largest ray angle from the optical axis over the image corners (radians).
[[nodiscard]] double thetaMax(const lens::Lens& lens, int width, int height);

[[nodiscard]] Photometry fitPhotometry(const std::vector<PlacedShot>& shots, const lens::Lens& lens,
                                       int width, int height, double theta_max, bool exposure,
                                       bool vignetting);

struct BlendOutput {
  Panorama panorama;
  double coverage = 0;
  std::vector<std::string> holes;  ///< described uncovered regions
};

[[nodiscard]] BlendOutput blendPanorama(const std::vector<PlacedShot>& shots,
                                        const lens::Lens& lens, int width, int height,
                                        const Photometry& photo, double theta_max, int pano_width,
                                        int bands, int threads);

}  // namespace relcam::calib::detail
