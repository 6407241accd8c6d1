#pragma once
// SIFT keypoints in relcam's pixel convention and the union-find that joins matches into
// tracks, shared by the image-path rig calibration (features.cpp) and the stitcher
// (stitch.cpp). calib/src only; includes OpenCV.

#include <Eigen/Core>
#include <cstddef>
#include <numeric>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <vector>

namespace relcam::calib::detail {

struct UnionFind {
  std::vector<std::size_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  }
  void join(std::size_t a, std::size_t b) { parent[find(a)] = find(b); }
};

/// The position of an OpenCV SIFT keypoint in relcam's pixel convention (pixel centres at
/// + 0.5, docs/conventions.md), corrected for the bias of OpenCV 4.6's SIFT: its pyramid starts
/// from the image upsampled 2x by cv::resize (INTER_LINEAR, whose pixel k lies at k / 2 - 1/4 of
/// the original) and every later octave subsamples that grid by INTER_NEAREST (pixel j of an
/// octave is pixel j 2^o of the upsampled image), while the keypoint is reported at k / 2. So
/// EVERY keypoint, whatever its octave, sits 1/4 px too far right and down (measured with
/// SIFT on an image and its 180-degree flip: +0.250 px in x and y for octaves -1, 0 and 1,
/// +0.23..0.27 px for the few keypoints of octaves 2 and 3). Net shift: + 0.5 - 0.25.
[[nodiscard]] inline Eigen::Vector2d siftPixel(const cv::KeyPoint& k) {
  constexpr double kShift = 0.5 - 0.25;
  return {static_cast<double>(k.pt.x) + kShift, static_cast<double>(k.pt.y) + kShift};
}

/// SIFT keypoints of one 8-bit grayscale image: positions (siftPixel), diameters (px) and
/// descriptors (one row per keypoint).
struct SiftKeypoints {
  std::vector<Eigen::Vector2d> px;
  std::vector<double> size;
  cv::Mat descriptors;
};

[[nodiscard]] SiftKeypoints detectSift(cv::Feature2D& sift, const cv::Mat& gray);

/// Per keypoint the relative localisation error used to weight its observations: SIFT
/// localises a keypoint to a fraction of its scale, so its diameter over the median diameter
/// of `sizes`, at least 1 (keypoints finer than the median are not trusted more than it).
[[nodiscard]] std::vector<double> scaleSigmas(const std::vector<double>& sizes);

}  // namespace relcam::calib::detail
