#pragma once
// Euclidean norms for the integrators' hot paths. std::hypot guards against overflow and
// underflow that cannot occur at the magnitudes a ray reaches here (|x| < 1e150) and costs about
// ten times as much; these are plain sqrt of the sum of squares.

#include <cmath>

namespace relcam::physics {

inline double norm2(double a, double b) { return std::sqrt(a * a + b * b); }
inline double norm3(double a, double b, double c) { return std::sqrt(a * a + b * b + c * c); }

}  // namespace relcam::physics
