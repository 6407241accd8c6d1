// Geometry of the OpenGL backend against the exact map: rendering the "directions" panorama
// (RGB = source direction, full float) reads off the source direction of every pixel; the
// difference from the exact chain (ExactView over the closed form or the ODE) is converted to
// output pixels through the exact map's own Jacobian.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdlib>

#include "relcam/render/pipeline.h"

namespace relcam::render {
namespace {

using physics::MetricKind;
using physics::MetricParams;

struct GeometryStats {
  double max_px = 0.0, p99_px = 0.0;
  int checked = 0, status_mismatch = 0, nonfinite = 0;
};

FrameRenderer& directionsRenderer() {
  static std::unique_ptr<FrameRenderer> r = [] {
    auto p = loadPanoramaSource("directions");
    EXPECT_TRUE(p.has_value());
    auto fr = FrameRenderer::create(std::move(*p), {});
    if (!fr) ADD_FAILURE() << fr.error().describe();
    return fr ? std::move(*fr) : nullptr;
  }();
  return *r;
}

// The directions panorama is uploaded as 1024-texel cube faces: pi/2 / 1024 per texel.
constexpr double kTexelAngle = 1.5339807878856412e-3;

GeometryStats measure(const FrameRenderer::Frame& f, int stride = 3) {
  GeometryStats st;
  FrameRenderer& r = directionsRenderer();
  auto img = r.render(f);
  EXPECT_TRUE(img.has_value()) << (img ? "" : img.error().describe());
  if (!img) return st;
  st.nonfinite = int(countNonFinite(*img));
  auto map = physics::makeAberrationMap(f.view.metric, physics::MapMethod::kAuto, 1e-11);
  EXPECT_TRUE(map.has_value());
  std::shared_ptr<physics::AberrationMap> m(std::move(*map));
  ExactView exact(f.view, [m](double th) { return m->eval(th); });
  const OutputCamera& cam = f.settings.camera;
  std::vector<double> errs;
  for (int y = 1; y + 1 < cam.height; y += stride) {
    for (int x = 1; x + 1 < cam.width; x += stride) {
      const double cx = x + 0.5, cy = y + 0.5;
      const SourceSample s0 = exact(*cam.worldDirection(cx, cy));
      const float* px = img->px(x, y);
      const bool gl_escaped = !(px[0] == 0.0f && px[1] == 0.0f && px[2] == 0.0f);
      // Neighbours half a pixel away: the local Jacobian, and a guard against edges.
      const SourceSample sx1 = exact(*cam.worldDirection(cx + 0.5, cy));
      const SourceSample sx0 = exact(*cam.worldDirection(cx - 0.5, cy));
      const SourceSample sy1 = exact(*cam.worldDirection(cx, cy + 0.5));
      const SourceSample sy0 = exact(*cam.worldDirection(cx, cy - 0.5));
      const bool interior =
          s0.escaped() && sx1.escaped() && sx0.escaped() && sy1.escaped() && sy0.escaped();
      const bool all_dark =
          !s0.escaped() && !sx1.escaped() && !sx0.escaped() && !sy1.escaped() && !sy0.escaped();
      if ((interior && !gl_escaped) || (all_dark && gl_escaped)) ++st.status_mismatch;
      if (!interior || !gl_escaped) continue;
      Eigen::Matrix<double, 3, 2> J;
      J.col(0) = sx1.direction - sx0.direction;
      J.col(1) = sy1.direction - sy0.direction;
      const Vec3 g = Vec3(px[0], px[1], px[2]).normalized();
      const Vec3 d = g - s0.direction;
      // The pixel displacement that explains the direction error (least squares), with the
      // map's stretch floored at the panorama's texel angle: where one output pixel spans less
      // than a texel (caustics, the flat approach to a horizon) the image has no detail at the
      // pixel scale, and the error is counted in texels of the panorama instead.
      // J = U S V^T: dp = V S_floor^-1 U^T d = V diag(1 / (s max(s, tau))) V^T J^T d.
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(J.transpose() * J);
      const Eigen::Vector2d sv = eig.eigenvalues().cwiseMax(1e-300).cwiseSqrt();
      const Eigen::Vector2d scale =
          (sv.array() * sv.cwiseMax(kTexelAngle).array()).inverse().matrix();
      const Eigen::Vector2d dp =
          eig.eigenvectors() *
          (eig.eigenvectors().transpose() * J.transpose() * d).cwiseProduct(scale);
      errs.push_back(dp.norm());
      if (std::getenv("RELCAM_GEOM_DEBUG") && dp.norm() > 0.01) {
        std::printf("  px %d,%d err %.3f px, src err %.3g rad, J sv %.3g %.3g, theta_obs %.5f\n", x,
                    y, dp.norm(), d.norm(), sv(0), sv(1),
                    angleBetween(*cam.worldDirection(cx, cy), exact.frame().a));
      }
      ++st.checked;
    }
  }
  if (!errs.empty()) {
    std::sort(errs.begin(), errs.end());
    st.max_px = errs.back();
    st.p99_px = errs[std::size_t(0.99 * double(errs.size() - 1))];
  }
  return st;
}

FrameRenderer::Frame frame(MetricParams p, double look_yaw_deg, double fov_deg = 60.0) {
  FrameRenderer::Frame f;
  f.view.metric = p;
  f.settings.camera.width = 480;
  f.settings.camera.height = 270;
  f.settings.camera.fov_deg = fov_deg;
  f.settings.camera.yaw = degToRad(look_yaw_deg);
  f.settings.filter.filter = Filter::kBilinear;
  f.budget_px = 0.05;
  return f;
}

MetricParams minkowski(double beta) { return MetricParams::minkowski(beta); }
MetricParams warp(double v) { return MetricParams::alcubierre(v); }
MetricParams schwarzschild(double r) { return MetricParams::schwarzschild(r); }
MetricParams kerr(double a, double r) { return MetricParams::kerr(a, r); }

void expectGeometry(const FrameRenderer::Frame& f, double max_px) {
  const GeometryStats st = measure(f);
  SCOPED_TRACE(f.view.metric.describe());
  EXPECT_GT(st.checked, 1000);
  EXPECT_EQ(st.nonfinite, 0);
  EXPECT_EQ(st.status_mismatch, 0);
  EXPECT_LE(st.max_px, max_px) << "p99 " << st.p99_px;
  ::testing::Test::RecordProperty("max_px", std::to_string(st.max_px));
  std::printf("%s look %.0f: checked %d, max %.4f px, p99 %.4f px\n",
              f.view.metric.describe().c_str(), radToDeg(f.settings.camera.yaw), st.checked,
              st.max_px, st.p99_px);
}

TEST(GlGeometry, SpecialRelativityForwardAndSide) {
  expectGeometry(frame(minkowski(0.9), 0.0, 90.0), 0.05);
  expectGeometry(frame(minkowski(0.9), 120.0, 90.0), 0.05);
}

TEST(GlGeometry, WarpFrontView) { expectGeometry(frame(warp(5.0), 0.0), 0.05); }

TEST(GlGeometry, WarpBackViewHasNoVoid) {
  // Figure 7: looking back at v = 1.2 the blind cone is filled from the surroundings.
  FrameRenderer::Frame f = frame(warp(1.2), 180.0);
  expectGeometry(f, 0.05);
}

TEST(GlGeometry, SchwarzschildAcrossThePhotonRing) {
  expectGeometry(frame(schwarzschild(3.0), 90.0, 90.0), 0.05);
}

TEST(GlGeometry, KerrTwist) { expectGeometry(frame(kerr(0.998, 4.0), 150.0, 90.0), 0.05); }

TEST(GlGeometry, BoostedObserver) {
  FrameRenderer::Frame f = frame(schwarzschild(6.0), 40.0, 90.0);
  f.view.boost = Boost{0.5, directionFromYawPitch(degToRad(180.0), 0.0)};  // falling inward
  expectGeometry(f, 0.05);
}

}  // namespace
}  // namespace relcam::render
