#include "sift_features.h"

#include <algorithm>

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
  std::vector<double> s = sizes;
  double med = 1;
  if (!s.empty()) {
    std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
    med = s[s.size() / 2] > 0 ? s[s.size() / 2] : 1.0;
  }
  std::vector<double> out(sizes.size());
  for (std::size_t i = 0; i < sizes.size(); ++i) out[i] = std::max(1.0, sizes[i] / med);
  return out;
}

}  // namespace relcam::calib::detail
