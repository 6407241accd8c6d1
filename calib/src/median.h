#pragma once
// The median of a sample (the upper middle for an even count; 0 for none), shared by calib's
// sources.
#include <algorithm>
#include <cstddef>
#include <vector>

namespace relcam::calib::detail {

inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace relcam::calib::detail
