#include "sift_features.h"

#include <algorithm>

#include "median.h"

namespace relcam::calib::detail {

SiftKeypoints detectSift(cv::Feature2D& sift, const cv::Mat& gray) {
  SiftKeypoints out;
  std::vector<cv::KeyPoint> k;
  sift.detectAndCompute(gray, cv::noArray(), k, out.descriptors);
  out.px.reserve(k.size());
  out.size.reserve(k.size());
  for (const auto& p : k) {
    out.px.push_back(siftPixel(p));
    out.size.push_back(p.size);
  }
  return out;
}

std::vector<double> scaleSigmas(const std::vector<double>& sizes) {
  const double m = median(sizes);  // 0 for none
  const double med = m > 0 ? m : 1.0;
  std::vector<double> out(sizes.size());
  for (std::size_t i = 0; i < sizes.size(); ++i) out[i] = std::max(1.0, sizes[i] / med);
  return out;
}

}  // namespace relcam::calib::detail
