// Validity of the image-based approximation (render/validity.h): the distance between the
// observer and a ray's asymptote against an independent integration of the Schwarzschild orbit
// equation, the curved region's and the rig's parallax in output pixels, and the rig's parallax
// against the scene camera photographing a near spot from an offset optical centre.
#include "relcam/render/validity.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "relcam/physics/aberration.h"
#include "relcam/rig/sim_scene.h"
#include "view_frame.h"

namespace relcam::render {
namespace {

using physics::MetricKind;
using physics::MetricParams;

using test::view;

struct Orbit {
  bool escaped = false;
  double theta_src = 0;  ///< direction of the ray far out, from the axis (hole -> observer)
  double offset = 0;     ///< distance between the observer and the ray's line far out
};

/// The ray a static observer at r sees at theta_obs, traced outward by the orbit equation
/// u'' + u = 3 u^2 (u = 1/r, M = 1) in the azimuth phi with RK4: the hole at the origin, the
/// observer at (r, 0), the ray's initial direction at theta_obs from +x. Far out (r = 1e6) its
/// direction and the distance of its line from the observer.
Orbit traceOrbit(double r, double theta_obs) {
  const double b = r * std::sin(theta_obs) / std::sqrt(1.0 - 2.0 / r);
  double u = 1.0 / r;
  // (du/dphi)^2 = 1/b^2 - u^2 (1 - 2u); outward (u falling) when cos theta_obs > 0.
  double w = std::sqrt(std::max(0.0, 1.0 / (b * b) - u * u * (1.0 - 2.0 * u)));
  if (std::cos(theta_obs) > 0) w = -w;
  double phi = 0;
  const double h = 2e-5;
  auto f = [](double uu) { return -uu + 3.0 * uu * uu; };
  Orbit o;
  for (int k = 0; k < 2'000'000; ++k) {
    if (u > 0.5) return o;  // inside the horizon: captured
    if (u < 1e-6 && w < 0) break;
    const double k1u = w, k1w = f(u);
    const double k2u = w + 0.5 * h * k1w, k2w = f(u + 0.5 * h * k1u);
    const double k3u = w + 0.5 * h * k2w, k3w = f(u + 0.5 * h * k2u);
    const double k4u = w + h * k3w, k4w = f(u + h * k3u);
    u += h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u);
    w += h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w);
    phi += h;
  }
  const Eigen::Vector2d p(std::cos(phi) / u, std::sin(phi) / u);
  const Eigen::Vector2d dp(-std::sin(phi) / u - std::cos(phi) * w / (u * u),
                           std::cos(phi) / u - std::sin(phi) * w / (u * u));
  const Eigen::Vector2d d = dp.normalized();
  const Eigen::Vector2d q = p - Eigen::Vector2d(r, 0);
  o.escaped = true;
  // Unwrapped: the direction turns with phi.
  o.theta_src = std::atan2(d.y(), d.x());
  while (o.theta_src < phi - std::numbers::pi) o.theta_src += 2 * std::numbers::pi;
  o.offset = std::abs(q.x() * d.y() - q.y() * d.x());
  return o;
}

// The asymptote offset of validity.h, with theta_src from relcam's own map, against the orbit
// traced independently, over observers from r = 4 to 30 and angles out to the shadow.
TEST(Validity, SchwarzschildAsymptotesMatchAnIndependentOrbitIntegration) {
  int compared = 0;
  double worst = 0;
  for (const double r : {4.0, 6.0, 10.0, 30.0}) {
    auto map = physics::makeAberrationMap(MetricParams::schwarzschild(r));
    ASSERT_TRUE(map) << map.error().describe();
    for (const double deg : {10.0, 45.0, 80.0, 100.0, 120.0, 135.0}) {
      const double th = degToRad(deg);
      const physics::RayResult g = (*map)->eval(th);
      const Orbit o = traceOrbit(r, th);
      ASSERT_EQ(g.escaped(), o.escaped) << "r " << r << " theta " << deg;
      if (!o.escaped) continue;
      EXPECT_NEAR(g.theta_src, o.theta_src, 1e-6) << "r " << r << " theta " << deg;
      const double s = asymptoteOffset(MetricParams::schwarzschild(r), th, g.theta_src);
      EXPECT_NEAR(s, o.offset, 1e-4 * std::max(1.0, o.offset)) << "r " << r << " theta " << deg;
      worst = std::max(worst, o.offset);
      ++compared;
    }
  }
  EXPECT_GE(compared, 18);
  std::fprintf(stderr, "[validity] %d rays compared; asymptotes up to %.3f M from the observer\n",
               compared, worst);
  // Flat space and the warp at rest bend nothing.
  EXPECT_EQ(asymptoteOffset(MetricParams::minkowski(0.9), 1.0, 0.3), 0.0);
  MetricParams w;
  w.kind = MetricKind::kAlcubierre;
  w.v = 0.0;
  EXPECT_NEAR(asymptoteOffset(w, 1.0, 1.0), 0.0, 1e-15);
}

// The job's figures: the rig's and the curved region's parallax scale as 1 / depth and add up;
// flat space has no curved region; a depth of 0 is refused.
TEST(Validity, EstimateScalesWithDepthAndNamesItsNumbers) {
  MetricParams m = MetricParams::schwarzschild(10);
  // The axis points from the hole to the observer: looking along it, the hole is behind.
  const std::vector<FrameRenderer::Frame> frames{view(m, 0, 160, 90, 90)};
  ParallaxInputs in;
  in.scene_depth_m = 1000.0;
  in.centre_offset_mm = 2.0;
  in.unit_m = 1.0;
  auto near = estimateParallax(frames, in);
  ASSERT_TRUE(near) << near.error().describe();
  in.scene_depth_m = 2000.0;
  auto far = estimateParallax(frames, in);
  ASSERT_TRUE(far);
  // Looking away from the hole the rays bend little: their lines pass 0.22 M from the observer
  // (measured; the orbit test above checks the geometry).
  EXPECT_GT(near->asymptote_offset, 0.1);
  EXPECT_LT(near->asymptote_offset, 1.0);
  EXPECT_GE(near->magnification_max, near->magnification);
  EXPECT_GT(near->pixels, 1000u);
  EXPECT_NEAR(near->curved_px / far->curved_px, 2.0, 1e-3);
  EXPECT_NEAR(near->rig_px / far->rig_px, 2.0, 1e-3);
  EXPECT_NEAR(near->rig_rad, std::atan(2e-3 / 1000.0), 1e-12);
  EXPECT_NEAR(near->curved_rad, std::atan(near->asymptote_offset / 1000.0), 1e-12);
  EXPECT_NEAR(near->curved_px, near->curved_rad * near->magnification, 1e-9);
  EXPECT_NEAR(near->totalPx(), near->rig_px + near->curved_px, 1e-12);
  EXPECT_GT(near->magnification, 50.0);
  for (const auto& line : near->describe()) std::fprintf(stderr, "[validity] %s\n", line.c_str());
  EXPECT_EQ(near->toJson()["exceeds"].get<bool>(), near->totalPx() > 1.0);
  // Without the unit of length the curved region is named, not guessed.
  in.unit_m = 0;
  auto unknown = estimateParallax(frames, in);
  ASSERT_TRUE(unknown);
  EXPECT_FALSE(unknown->curved_known);
  EXPECT_EQ(unknown->curved_px, 0.0);
  EXPECT_NE(unknown->describe()[1].find("give the metric's unit of length"), std::string::npos);
  // Flat space: a boost bends no ray's line away from the observer.
  const std::vector<FrameRenderer::Frame> flat{view(MetricParams::minkowski(0.6), 0, 96, 54, 90)};
  in.unit_m = 1.0;
  auto fe = estimateParallax(flat, in);
  ASSERT_TRUE(fe);
  EXPECT_EQ(fe->asymptote_offset, 0.0);
  EXPECT_EQ(fe->curved_px, 0.0);
  EXPECT_TRUE(fe->flat);
  EXPECT_NE(fe->describe()[1].find("curved region: none (flat space"), std::string::npos);
  in.scene_depth_m = 0;
  EXPECT_FALSE(estimateParallax(frames, in));
}

// The rig's parallax against the scene camera: a white spot 500 mm ahead, photographed from an
// optical centre 8 mm to the left of the rotation centre and from the rotation centre itself.
// The spot moves by what rigParallaxPxAt predicts for a render that shows the same view (an
// identity map, the camera's focal length): within 20 % (the bar; measured 1 %).
TEST(Validity, RigParallaxMatchesTheSceneCamerasNearSpot) {
  auto scene = [](double offset_mm) {
    rig::SceneOptions o;
    o.width = 640;
    o.height = 480;
    o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(60.0));
    o.kinematics.camera_offset_mm = {0.0, offset_mm, 0.0};  // to the left (y), across the view
    rig::SceneRect board;
    board.centre_mm = {500, 0, 0};
    board.u = Vec3::UnitY();
    board.v = Vec3::UnitZ();
    board.half_u_mm = board.half_v_mm = 200;
    board.texture.kind = rig::SceneTexture::Kind::kSpot;
    board.texture.cell_mm = 4.0;
    board.texture.colour = {1, 1, 1};
    o.near.addRect("board", board);
    o.samples_per_axis = 4;
    o.vignetting_cos_power = 0;
    return rig::SimScene(o, [](const Vec3&) { return Eigen::Vector3f::Zero(); });
  };
  auto centroid = [](const rig::LinearImage& img) {
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    double sum = 0;
    for (int y = 0; y < img.height; ++y) {
      for (int x = 0; x < img.width; ++x) {
        const double v = img.at(x, y).x();
        sum += v;
        c += v * Eigen::Vector2d(x + 0.5, y + 0.5);
      }
    }
    return Eigen::Vector2d(c / sum);
  };
  const Eigen::Vector2d at0 = centroid(scene(0).renderLinear({0, 0, {}}, {}, false));
  const Eigen::Vector2d at8 = centroid(scene(8).renderLinear({0, 0, {}}, {}, false));
  const double measured_px = (at8 - at0).norm();

  // The render of that view: flat space, no boost, the scene camera's field and size.
  const std::vector<FrameRenderer::Frame> frames{
      view(MetricParams::minkowski(0.0), 0, 640, 480, 60.0)};
  auto vis = computeVisibility(frames);
  ASSERT_TRUE(vis) << vis.error().describe();
  ParallaxInputs in;
  in.scene_depth_m = 0.5;
  in.centre_offset_mm = 8.0;
  const double predicted_px = rigParallaxPxAt(*vis, Vec3::UnitX(), in);
  auto whole = estimateParallax(frames, in);
  ASSERT_TRUE(whole);
  std::fprintf(stderr,
               "[validity] near spot: moved %.3f px, predicted %.3f px (the frame's 95th "
               "percentile %.3f px, its largest %.3f px)\n",
               measured_px, predicted_px, whole->rig_px, whole->rig_rad * whole->magnification_max);
  EXPECT_GT(measured_px, 5.0);
  EXPECT_NEAR(predicted_px, measured_px, 0.2 * measured_px);
  EXPECT_GE(whole->rig_px, predicted_px);
}

}  // namespace
}  // namespace relcam::render
