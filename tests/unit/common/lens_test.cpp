// Lens models (common/lens.h): analytic cases, round trips over whole images, refusals, and
// automatic differentiation through the templates.
#include "relcam/common/lens.h"

#include <gtest/gtest.h>

#include <unsupported/Eigen/AutoDiff>

#include "relcam/common/sphere.h"

namespace relcam::lens {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

BrownConrady<double> webcam(int w, int h) {
  // A typical wide webcam: strong barrel distortion, slight decentring.
  auto l = BrownConrady<double>::fromFov(w, h, degToRad(78.0));
  l.fy = l.fx * 1.002;
  l.cx += 3.7;
  l.cy -= 2.1;
  l.k1 = -0.31;
  l.k2 = 0.11;
  l.k3 = -0.018;
  l.p1 = 0.0009;
  l.p2 = -0.0006;
  return l;
}

TEST(Lens, PinholeMatchesTheConventions) {
  // docs/conventions.md: pixel (x, y) has direction (f, -(x - W/2), -(y - H/2)).
  const int w = 640, h = 480;
  const auto l = BrownConrady<double>::fromFov(w, h, degToRad(60.0));
  const double f = 0.5 * w / std::tan(degToRad(30.0));
  EXPECT_NEAR(l.fx, f, 1e-12);
  for (const Vector2d& px : {Vector2d(0.5, 0.5), Vector2d(320, 240), Vector2d(639.5, 100.25)}) {
    const auto ray = l.unproject(px);
    ASSERT_TRUE(ray);
    const Vector3d expect = Vector3d(f, -(px.x() - 0.5 * w), -(px.y() - 0.5 * h)).normalized();
    EXPECT_LT((*ray - expect).norm(), 1e-15);
  }
  // A point ahead and to the right (world -y) lands right of centre; one above lands above.
  const auto right = l.project(Vector3d(1, -0.1, 0));
  ASSERT_TRUE(right);
  EXPECT_NEAR(right->x(), 320 + 0.1 * f, 1e-9);
  EXPECT_NEAR(right->y(), 240, 1e-12);
  const auto up = l.project(Vector3d(2, 0, 0.4));
  ASSERT_TRUE(up);
  EXPECT_NEAR(up->y(), 240 - 0.2 * f, 1e-9);
  // The half field of view reaches the image edge.
  const auto edge = l.project(directionFromYawPitch(degToRad(30.0), 0.0));
  ASSERT_TRUE(edge);
  EXPECT_NEAR(edge->x(), 640, 1e-9);
}

TEST(Lens, BrownConradyAnalytic) {
  BrownConrady<double> l;
  l.fx = 1000, l.fy = 1010, l.cx = 600, l.cy = 400;
  l.k1 = -0.2, l.k2 = 0.05, l.k3 = -0.01;
  // On the horizontal axis: a' = a (1 + k1 a^2 + k2 a^4 + k3 a^6).
  const double a = 0.3;
  const double s = 1 + l.k1 * a * a + l.k2 * std::pow(a, 4) + l.k3 * std::pow(a, 6);
  auto p = l.project(Vector3d(2.0, -2.0 * a, 0.0));
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x(), 600 + 1000 * a * s, 1e-9);
  EXPECT_NEAR(p->y(), 400, 1e-12);
  // Tangential terms: at (a, 0), b' = p1 a^2 and a' gains 3 p2 a^2.
  l.k1 = l.k2 = l.k3 = 0;
  l.p1 = 0.002, l.p2 = -0.001;
  p = l.project(Vector3d(1.0, -a, 0.0));
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x(), 600 + 1000 * (a + 3 * l.p2 * a * a), 1e-9);
  EXPECT_NEAR(p->y(), 400 + 1010 * l.p1 * a * a, 1e-9);
  // The principal point is fixed by every term.
  p = l.project(Vector3d(5.0, 0.0, 0.0));
  ASSERT_TRUE(p);
  EXPECT_NEAR((*p - Vector2d(600, 400)).norm(), 0.0, 1e-12);
}

TEST(Lens, FisheyeAnalytic) {
  auto l = Fisheye<double>::fromFov(1000, 1000, degToRad(180.0));
  EXPECT_NEAR(l.f, 500 / (std::numbers::pi / 2), 1e-12);
  // Equidistant: 90 degrees to the right reaches the image edge at r = f pi/2.
  auto p = l.project(Vector3d(0, -1, 0));
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x(), 1000, 1e-9);
  EXPECT_NEAR(p->y(), 500, 1e-9);
  // With k1: theta_d = theta (1 + k1 theta^2); 120 degrees from the axis, straight down.
  l.k1 = -0.02;
  const double t = degToRad(120.0);
  p = l.project(Vector3d(std::cos(t), 0, -std::sin(t)));
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x(), 500, 1e-9);
  EXPECT_NEAR(p->y(), 500 + l.f * t * (1 + l.k1 * t * t), 1e-9);
  // Near and on the optical axis (the series branch) agree with the exact formula.
  const Vector3d near_axis(1.0, -3e-5, 2e-5);
  p = l.project(near_axis);
  ASSERT_TRUE(p);
  const double rho = std::hypot(3e-5, 2e-5), th = std::atan2(rho, 1.0);
  const double k = l.f * th * (1 + l.k1 * th * th) / rho;
  EXPECT_NEAR(p->x(), 500 + k * 3e-5, 1e-10);
  EXPECT_NEAR(p->y(), 500 - k * 2e-5, 1e-10);
  // Straight behind has no azimuth; beyond max_theta is refused.
  EXPECT_FALSE(l.project(Vector3d(-1, 0, 0)));
  l.max_theta = degToRad(100.0);
  EXPECT_FALSE(l.project(directionFromYawPitch(degToRad(101.0), 0)));
  EXPECT_TRUE(l.project(directionFromYawPitch(degToRad(99.0), 0)));
}

double roundTripWorst(const auto& l, int w, int h, int step, int* solved) {
  double worst = 0;
  *solved = 0;
  for (int y = 0; y <= h; y += step) {
    for (int x = 0; x <= w; x += step) {
      const Vector2d px(x, y);
      const auto ray = l.unproject(px);
      if (!ray) continue;
      ++*solved;
      EXPECT_NEAR(ray->norm(), 1.0, 1e-14);
      const auto back = l.project(*ray);
      if (!back) {
        ADD_FAILURE() << "pixel " << x << "," << y << " unprojects but does not project back";
        continue;
      }
      worst = std::max(worst, (*back - px).norm());
    }
  }
  return worst;
}

TEST(Lens, BrownConradyRoundTripOverTheWholeImage) {
  const int w = 1280, h = 720;
  for (const auto& l : {webcam(w, h), [&] {
                          auto m = BrownConrady<double>::fromFov(w, h, degToRad(45.0));
                          m.k1 = 0.12, m.k2 = -0.03, m.p1 = -0.0004,
                          m.p2 = 0.0011;  // mild pincushion
                          return m;
                        }()}) {
    int solved = 0;
    const double worst = roundTripWorst(l, w, h, 8, &solved);
    EXPECT_EQ(solved, (w / 8 + 1) * (h / 8 + 1)) << "every pixel, corners included";
    EXPECT_LT(worst, 1e-9);
  }
  // The other way: rays within the field project and unproject to the same ray.
  const auto l = webcam(w, h);
  for (double yaw = -38; yaw <= 38; yaw += 4) {
    for (double pitch = -22; pitch <= 22; pitch += 4) {
      const Vector3d d = directionFromYawPitch(degToRad(yaw), degToRad(pitch));
      const auto px = l.project(d);
      ASSERT_TRUE(px);
      const auto back = l.unproject(*px);
      ASSERT_TRUE(back);
      EXPECT_LT((*back - d).norm(), 1e-12);
    }
  }
}

TEST(Lens, FisheyeRoundTripOverTheImageCircle) {
  const int w = 1280, h = 1280;
  auto l = Fisheye<double>::fromFov(w, h, degToRad(190.0));
  l.cx += 1.3;
  l.k1 = 0.021, l.k2 = -0.0052, l.k3 = 0.0011, l.k4 = -0.00009;
  l.max_theta = degToRad(96.0);
  int solved = 0;
  const double worst = roundTripWorst(l, w, h, 8, &solved);
  // The image circle of 96 degrees covers most of the square, not its corners.
  EXPECT_GT(solved, (w / 8 + 1) * (h / 8 + 1) * 6 / 10);
  EXPECT_LT(worst, 1e-9);
  // The corners lie beyond max_theta: refused, not wrapped.
  EXPECT_FALSE(l.unproject(Vector2d(0, 0)));
  // An image centre pixel and its neighbours (the axis branch).
  for (const Vector2d& px : {Vector2d(l.cx, l.cy), Vector2d(l.cx + 1e-9, l.cy)}) {
    const auto ray = l.unproject(px);
    ASSERT_TRUE(ray);
    const auto back = l.project(*ray);
    ASSERT_TRUE(back);
    EXPECT_LT((*back - px).norm(), 1e-9);
  }
}

TEST(Lens, RefusesWhereTheDistortionFolds) {
  // k1 = -0.5: r (1 + k1 r^2) peaks at r^2 = 2/3, r_d = 0.544; beyond, no pixel has a ray.
  BrownConrady<double> l;
  l.fx = l.fy = 1000, l.cx = 500, l.cy = 500, l.k1 = -0.5;
  EXPECT_TRUE(l.unproject(Vector2d(500 + 500, 500)));   // r_d = 0.5
  EXPECT_FALSE(l.unproject(Vector2d(500 + 600, 500)));  // r_d = 0.6
  EXPECT_FALSE(l.project(Vector3d(1, -0.9, 0)));        // past the fold
  EXPECT_FALSE(l.project(Vector3d(-1, 0, 0)));          // behind
  EXPECT_FALSE(l.project(Vector3d(0, 1, 0)));           // in the image plane's infinity
}

TEST(Lens, DifferentiableWithAutoDiff) {
  // Fixed-size derivatives, as ceres::Jet<double, N>.
  using Ad = Eigen::AutoDiffScalar<Eigen::Matrix<double, BrownConrady<double>::kParams, 1>>;
  const auto l = webcam(1280, 720);
  std::array<double, BrownConrady<double>::kParams> p{};
  l.toArray(p.data());
  std::array<Ad, BrownConrady<double>::kParams> pa;
  for (std::size_t i = 0; i < p.size(); ++i) {
    pa[i] = Ad(p[i], static_cast<int>(p.size()), static_cast<int>(i));
  }
  const auto la = BrownConrady<Ad>::fromArray(pa.data());
  const Vector3d x(1.0, -0.4, 0.25);
  const auto pxa = la.project(Vec3T<Ad>(Ad(x.x()), Ad(x.y()), Ad(x.z())));
  ASSERT_TRUE(pxa);
  const auto px = l.project(x);
  ASSERT_TRUE(px);
  EXPECT_NEAR(pxa->x().value(), px->x(), 1e-12);
  // Every partial derivative against a central difference.
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double hstep = 1e-6 * std::max(1.0, std::abs(p[i]));
    auto q = p;
    q[i] += hstep;
    const auto up = BrownConrady<double>::fromArray(q.data()).project(x);
    q[i] -= 2 * hstep;
    const auto dn = BrownConrady<double>::fromArray(q.data()).project(x);
    ASSERT_TRUE(up && dn);
    const Vector2d fd = (*up - *dn) / (2 * hstep);
    EXPECT_NEAR(pxa->x().derivatives()[static_cast<Eigen::Index>(i)], fd.x(),
                1e-6 * (1 + std::abs(fd.x())));
    EXPECT_NEAR(pxa->y().derivatives()[static_cast<Eigen::Index>(i)], fd.y(),
                1e-6 * (1 + std::abs(fd.y())));
  }
  // Through the fisheye's axis branch the derivative stays finite and right: d x / d(-Y) = f/X.
  using Ad1 = Eigen::AutoDiffScalar<Eigen::Matrix<double, 1, 1>>;
  auto fe = Fisheye<double>::fromFov(1000, 1000, degToRad(180.0)).cast<Ad1>();
  const Ad1 yy(0.0, 1, 0);
  const auto fa = fe.project(Vec3T<Ad1>(Ad1(2.0), yy, Ad1(0.0)));
  ASSERT_TRUE(fa);
  EXPECT_NEAR(fa->x().derivatives()[0], -fe.f.value() / 2.0, 1e-9);
}

}  // namespace
}  // namespace relcam::lens
