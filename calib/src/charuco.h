#pragma once
// ChArUco boards through OpenCV's aruco module (calib/src only; includes OpenCV).

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "relcam/calib/intrinsics.h"

namespace relcam::calib::detail {

/// OpenCV's board for `spec` (kind ignored), or null where charucoSpecError() is not empty.
[[nodiscard]] cv::Ptr<cv::aruco::CharucoBoard> charucoBoard(const BoardSpec& spec);

/// OpenCV's drawing of the board, `px_per_square` pixels a square, no margin: pixel (u, v)
/// covers the board-frame point ((u + 0.5) / px_per_square - 1, (v + 0.5) / px_per_square - 1)
/// squares (the board frame's origin is the first inner corner). Empty where the spec is bad.
[[nodiscard]] cv::Mat charucoImage(const BoardSpec& spec, int px_per_square);

/// The grey image as an OpenCV header over its pixels (OpenCV reads them; nothing writes
/// through it).
[[nodiscard]] inline cv::Mat asMat(const GrayImage& img) {
  return cv::Mat(img.height, img.width, CV_8UC1,
                 const_cast<std::uint8_t*>(img.pixels.data()));  // NOLINT
}
/// A positive size and a buffer of exactly width x height pixels.
[[nodiscard]] inline bool validGray(const GrayImage& img) {
  return img.width > 0 && img.height > 0 &&
         img.pixels.size() ==
             static_cast<std::size_t>(img.width) * static_cast<std::size_t>(img.height);
}

/// The image chessboard saddles are refined on: a float copy of the 8-bit grey `m` smoothed by
/// a 1 px Gaussian (empty if OpenCV throws).
[[nodiscard]] cv::Mat saddleImage(const cv::Mat& m);
/// Refines chessboard saddles in place on `smooth` (saddleImage): cornerSubPix, half-window
/// `win` px, to 1e-4 px; false if OpenCV throws.
[[nodiscard]] bool refineSaddles(const cv::Mat& smooth, std::vector<cv::Point2f>& corners, int win);

}  // namespace relcam::calib::detail
