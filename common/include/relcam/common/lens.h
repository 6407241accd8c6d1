#pragma once
// Camera lens models: camera-frame point -> pixel (project) and pixel -> unit ray (unproject).
// Templated on the scalar type T so that a calibration can differentiate them with automatic
// differentiation (ceres::Jet, Eigen::AutoDiffScalar): the code uses only arithmetic,
// comparisons, sqrt, atan2, sin and cos found by argument-dependent lookup.
//
// Frames (docs/conventions.md, common/sphere.h): the camera frame uses the world's axes, x along
// the optical axis, y to the left of the image, z up the image; cameraToWorld(yaw, pitch, roll)
// turns it into the world. Pixel coordinates are continuous, x to the right, y down, pixel (i, j)
// covering [i, i+1) x [j, j+1) with its centre at (i + 0.5, j + 0.5); a lens centred on a W x H
// image has (cx, cy) = (W/2, H/2).
//
// A camera-frame point p = (X, Y, Z) with X > 0 has normalised image coordinates
//   a = -Y / X (to the right),  b = -Z / X (down),
// so the undistorted pinhole puts it at (cx + fx a, cy + fy b): with fx = fy = (W/2)/tan(hfov/2)
// this is the pinhole of docs/conventions.md, direction (f, -(x - W/2), -(y - H/2)).
//
// BrownConrady: radial k1, k2, k3 and tangential p1, p2 on (a, b), as OpenCV's plumb-bob model:
//   r2 = a^2 + b^2,  s = 1 + k1 r2 + k2 r2^2 + k3 r2^3
//   a' = a s + 2 p1 a b + p2 (r2 + 2 a^2),   b' = b s + p1 (r2 + 2 b^2) + 2 p2 a b
//   pixel = (cx + fx a', cy + fy b').
// Fisheye (equidistant with a Kannala-Brandt polynomial, as OpenCV's fisheye model): theta is
// the angle between the ray and the optical axis (0..pi),
//   theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8),
//   pixel = (cx, cy) + f theta_d (a, b) / |(a, b)|.
//
// Both models are valid only where the distortion is one-to-one: project() refuses a point where
// the Jacobian of the distortion is not positive (the polynomial has folded over) or that lies
// behind the camera (pinhole) or beyond max_theta (fisheye); unproject() solves the distortion by
// Newton's method with step halving and refuses a pixel it cannot solve to the tolerance, so a
// pixel that unproject() accepts round-trips through project() to about 1e-10 px.

#include <Eigen/Core>
#include <Eigen/LU>  // determinant()
#include <cmath>
#include <numbers>
#include <optional>

namespace relcam::lens {

template <class T>
using Vec2T = Eigen::Matrix<T, 2, 1>;
template <class T>
using Vec3T = Eigen::Matrix<T, 3, 1>;

/// Newton's method settings shared by both models.
struct SolveOptions {
  int max_iterations = 50;
  /// Converged when the residual, in normalised image units (pixels / focal length), is below.
  double tolerance = 1e-14;
};

/// Pinhole with Brown-Conrady distortion. Parameter vector order: fx fy cx cy k1 k2 k3 p1 p2.
template <class T>
struct BrownConrady {
  static constexpr int kParams = 9;
  T fx = T(1), fy = T(1), cx = T(0), cy = T(0);
  T k1 = T(0), k2 = T(0), k3 = T(0), p1 = T(0), p2 = T(0);

  /// Undistorted lens whose horizontal field of view is `hfov_rad`, centred on the image.
  static BrownConrady fromFov(int width, int height, double hfov_rad) {
    BrownConrady l;
    const double f = 0.5 * width / std::tan(0.5 * hfov_rad);
    l.fx = T(f);
    l.fy = T(f);
    l.cx = T(0.5 * width);
    l.cy = T(0.5 * height);
    return l;
  }
  static BrownConrady fromArray(const T* p) {
    return {p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]};
  }
  void toArray(T* p) const {
    p[0] = fx, p[1] = fy, p[2] = cx, p[3] = cy, p[4] = k1, p[5] = k2, p[6] = k3, p[7] = p1;
    p[8] = p2;
  }
  template <class U>
  [[nodiscard]] BrownConrady<U> cast() const {
    return {U(fx), U(fy), U(cx), U(cy), U(k1), U(k2), U(k3), U(p1), U(p2)};
  }

  /// Distorted normalised coordinates of undistorted (a, b).
  [[nodiscard]] Vec2T<T> distort(const Vec2T<T>& m) const {
    const T a = m.x(), b = m.y();
    const T r2 = a * a + b * b;
    const T s = T(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    return {a * s + T(2) * p1 * a * b + p2 * (r2 + T(2) * a * a),
            b * s + p1 * (r2 + T(2) * b * b) + T(2) * p2 * a * b};
  }
  /// Jacobian of distort() at (a, b).
  [[nodiscard]] Eigen::Matrix<T, 2, 2> distortJacobian(const Vec2T<T>& m) const {
    const T a = m.x(), b = m.y();
    const T r2 = a * a + b * b;
    const T s = T(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    const T ds = k1 + r2 * (T(2) * k2 + T(3) * k3 * r2);  // d s / d r2
    Eigen::Matrix<T, 2, 2> j;
    j(0, 0) = s + T(2) * a * a * ds + T(2) * p1 * b + T(6) * p2 * a;
    j(0, 1) = T(2) * a * b * ds + T(2) * p1 * a + T(2) * p2 * b;
    j(1, 0) = T(2) * a * b * ds + T(2) * p1 * a + T(2) * p2 * b;
    j(1, 1) = s + T(2) * b * b * ds + T(6) * p1 * b + T(2) * p2 * a;
    return j;
  }

  /// Pixel of camera-frame point `p`; nullopt behind the camera or where the model folds.
  [[nodiscard]] std::optional<Vec2T<T>> project(const Vec3T<T>& p) const {
    if (!(p.x() > T(0))) return std::nullopt;
    const Vec2T<T> m(-p.y() / p.x(), -p.z() / p.x());
    if (!(distortJacobian(m).determinant() > T(0))) return std::nullopt;
    const Vec2T<T> d = distort(m);
    return Vec2T<T>(cx + fx * d.x(), cy + fy * d.y());
  }

  /// Undistorted normalised coordinates (a, b) of a pixel, or nullopt if Newton fails.
  [[nodiscard]] std::optional<Vec2T<T>> undistort(const Vec2T<T>& pixel,
                                                  const SolveOptions& o = {}) const {
    const Vec2T<T> target((pixel.x() - cx) / fx, (pixel.y() - cy) / fy);
    Vec2T<T> m = target;
    Vec2T<T> r = distort(m) - target;
    const T tol2 = T(o.tolerance * o.tolerance) * (T(1) + target.squaredNorm());
    for (int it = 0; it < o.max_iterations; ++it) {
      if (r.squaredNorm() <= tol2) {
        if (!(distortJacobian(m).determinant() > T(0))) return std::nullopt;
        return m;
      }
      const Eigen::Matrix<T, 2, 2> j = distortJacobian(m);
      const T det = j.determinant();
      if (!(det > T(0))) return std::nullopt;
      // Newton step, J^-1 r by the adjugate.
      const Vec2T<T> step((j(1, 1) * r.x() - j(0, 1) * r.y()) / det,
                          (j(0, 0) * r.y() - j(1, 0) * r.x()) / det);
      T scale = T(1);
      bool improved = false;
      for (int half = 0; half < 30; ++half) {
        const Vec2T<T> trial = m - scale * step;
        const Vec2T<T> rt = distort(trial) - target;
        if (rt.squaredNorm() < r.squaredNorm()) {
          m = trial;
          r = rt;
          improved = true;
          break;
        }
        scale = scale * T(0.5);
      }
      if (!improved) break;
    }
    if (r.squaredNorm() <= tol2 && distortJacobian(m).determinant() > T(0)) return m;
    return std::nullopt;
  }

  /// Unit camera-frame ray through a pixel, or nullopt if the distortion cannot be inverted.
  [[nodiscard]] std::optional<Vec3T<T>> unproject(const Vec2T<T>& pixel,
                                                  const SolveOptions& o = {}) const {
    using std::sqrt;
    const auto m = undistort(pixel, o);
    if (!m) return std::nullopt;
    const T n = sqrt(T(1) + m->squaredNorm());
    return Vec3T<T>(T(1) / n, -m->x() / n, -m->y() / n);
  }
};

/// Equidistant fisheye with a polynomial in theta. Parameter vector order: f cx cy k1 k2 k3 k4.
template <class T>
struct Fisheye {
  static constexpr int kParams = 7;
  T f = T(1), cx = T(0), cy = T(0);
  T k1 = T(0), k2 = T(0), k3 = T(0), k4 = T(0);
  /// Widest accepted angle from the optical axis (radians); pi = the whole sphere but the back.
  double max_theta = std::numbers::pi;

  /// Undistorted equidistant lens (r = f theta) whose horizontal field is `fov_rad`.
  static Fisheye fromFov(int width, int height, double fov_rad) {
    Fisheye l;
    l.f = T(0.5 * width / (0.5 * fov_rad));
    l.cx = T(0.5 * width);
    l.cy = T(0.5 * height);
    return l;
  }
  static Fisheye fromArray(const T* p) {
    Fisheye l;
    l.f = p[0], l.cx = p[1], l.cy = p[2], l.k1 = p[3], l.k2 = p[4], l.k3 = p[5], l.k4 = p[6];
    return l;
  }
  void toArray(T* p) const {
    p[0] = f, p[1] = cx, p[2] = cy, p[3] = k1, p[4] = k2, p[5] = k3, p[6] = k4;
  }
  template <class U>
  [[nodiscard]] Fisheye<U> cast() const {
    Fisheye<U> l;
    l.f = U(f), l.cx = U(cx), l.cy = U(cy), l.k1 = U(k1), l.k2 = U(k2), l.k3 = U(k3);
    l.k4 = U(k4);
    l.max_theta = max_theta;
    return l;
  }

  /// theta_d / theta as a function of theta^2.
  [[nodiscard]] T polynomial2(const T& t2) const {
    return T(1) + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
  }
  /// d theta_d / d theta as a function of theta^2.
  [[nodiscard]] T derivative2(const T& t2) const {
    return T(1) + t2 * (T(3) * k1 + t2 * (T(5) * k2 + t2 * (T(7) * k3 + t2 * T(9) * k4)));
  }
  [[nodiscard]] T polynomial(const T& theta) const { return polynomial2(theta * theta); }
  [[nodiscard]] T derivative(const T& theta) const { return derivative2(theta * theta); }

  [[nodiscard]] std::optional<Vec2T<T>> project(const Vec3T<T>& p) const {
    using std::atan2;
    using std::sqrt;
    const T rho2 = p.y() * p.y() + p.z() * p.z();
    const T x2 = p.x() * p.x();
    T theta_over_rho;  // theta / rho, smooth through the optical axis
    T t2;              // theta^2
    if (p.x() > T(0) && rho2 < T(1e-8) * x2) {
      // atan(q)/q = 1 - q^2/3 + q^4/5 - ... with q = rho/X: no sqrt of 0, so derivatives stay
      // finite on the axis.
      const T q2 = rho2 / x2;
      theta_over_rho = (T(1) - q2 / T(3) + q2 * q2 / T(5)) / p.x();
      t2 = theta_over_rho * theta_over_rho * rho2;
    } else {
      if (!(rho2 > T(0))) return std::nullopt;  // straight behind: no azimuth
      const T rho = sqrt(rho2);
      const T theta = atan2(rho, p.x());
      theta_over_rho = theta / rho;
      t2 = theta * theta;
    }
    if (!(t2 <= T(max_theta * max_theta)) || !(derivative2(t2) > T(0))) return std::nullopt;
    const T k = f * theta_over_rho * polynomial2(t2);
    return Vec2T<T>(cx - k * p.y(), cy - k * p.z());
  }

  /// theta for a distorted angle theta_d, by Newton's method; nullopt if it does not converge.
  [[nodiscard]] std::optional<T> solveTheta(const T& theta_d, const SolveOptions& o = {}) const {
    T theta = theta_d;
    const T tol = T(o.tolerance) * (T(1) + theta_d);
    auto residual = [&](const T& t) { return t * polynomial(t) - theta_d; };
    T r = residual(theta);
    for (int it = 0; it < o.max_iterations; ++it) {
      if ((r < T(0) ? -r : r) <= tol) break;
      const T d = derivative(theta);
      if (!(d > T(0))) return std::nullopt;
      const T step = r / d;
      T scale = T(1);
      bool improved = false;
      for (int half = 0; half < 30; ++half) {
        const T trial = theta - scale * step;
        const T rt = residual(trial);
        if ((rt < T(0) ? -rt : rt) < (r < T(0) ? -r : r)) {
          theta = trial;
          r = rt;
          improved = true;
          break;
        }
        scale = scale * T(0.5);
      }
      if (!improved) break;
    }
    if (!((r < T(0) ? -r : r) <= tol)) return std::nullopt;
    if (theta < T(0) || !(theta <= T(max_theta)) || !(derivative(theta) > T(0))) {
      return std::nullopt;
    }
    return theta;
  }

  [[nodiscard]] std::optional<Vec3T<T>> unproject(const Vec2T<T>& pixel,
                                                  const SolveOptions& o = {}) const {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const T mx = (pixel.x() - cx) / f, my = (pixel.y() - cy) / f;
    const T td2 = mx * mx + my * my;
    if (!(td2 > T(1e-24))) {
      // On the axis: theta = theta_d to first order; the ray is (1, -mx, -my) normalised.
      const T n = sqrt(T(1) + td2);
      return Vec3T<T>(T(1) / n, -mx / n, -my / n);
    }
    const T td = sqrt(td2);
    const auto theta = solveTheta(td, o);
    if (!theta) return std::nullopt;
    const T s = sin(*theta) / td;
    return Vec3T<T>(cos(*theta), -s * mx, -s * my);
  }
};

/// Either model, for code that picks one at run time (the simulator, the calibration file).
struct Lens {
  enum class Model { kBrownConrady, kFisheye };
  Model model = Model::kBrownConrady;
  BrownConrady<double> brown;
  Fisheye<double> fisheye;

  static Lens pinhole(int width, int height, double hfov_rad) {
    Lens l;
    l.brown = BrownConrady<double>::fromFov(width, height, hfov_rad);
    return l;
  }
  static Lens equidistant(int width, int height, double fov_rad) {
    Lens l;
    l.model = Model::kFisheye;
    l.fisheye = Fisheye<double>::fromFov(width, height, fov_rad);
    return l;
  }
  [[nodiscard]] std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& p) const {
    return model == Model::kFisheye ? fisheye.project(p) : brown.project(p);
  }
  [[nodiscard]] std::optional<Eigen::Vector3d> unproject(const Eigen::Vector2d& pixel,
                                                         const SolveOptions& o = {}) const {
    return model == Model::kFisheye ? fisheye.unproject(pixel, o) : brown.unproject(pixel, o);
  }
  /// Principal point.
  [[nodiscard]] Eigen::Vector2d centre() const {
    return model == Model::kFisheye ? Eigen::Vector2d(fisheye.cx, fisheye.cy)
                                    : Eigen::Vector2d(brown.cx, brown.cy);
  }
};

}  // namespace relcam::lens
