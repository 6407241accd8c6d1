// The render-side chain on the CPU: boosts, the metric frame, the GPU table's CPU mirror
// against the aberration table it was resampled from.
#include "relcam/render/view_map.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "relcam/render/camera.h"
#include "relcam/render/pipeline.h"

namespace relcam::render {
namespace {

using physics::MetricKind;
using physics::MetricParams;
constexpr double kPi = std::numbers::pi;

TEST(Sphere, EquirectConventions) {
  // Centre column is yaw 0 (forward), u grows to the right, row 0 is the zenith.
  EXPECT_NEAR((directionFromEquirect(0.5, 0.5) - Vec3::UnitX()).norm(), 0.0, 1e-15);
  EXPECT_NEAR((directionFromEquirect(0.75, 0.5) - Vec3(0, -1, 0)).norm(), 0.0, 1e-15);  // right
  EXPECT_NEAR((directionFromEquirect(0.5, 0.0) - Vec3::UnitZ()).norm(), 0.0, 1e-15);
  const Vec3 d = directionFromYawPitch(0.3, -0.2);
  const Eigen::Vector2d uv = equirectFromDirection(d);
  EXPECT_NEAR((directionFromEquirect(uv.x(), uv.y()) - d).norm(), 0.0, 1e-15);
}

TEST(Sphere, CameraOrientation) {
  // Yaw turns right, pitch looks up, roll turns the image's up toward its right.
  EXPECT_NEAR((cameraToWorld(kPi / 2, 0, 0) * Vec3::UnitX() - Vec3(0, -1, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR((cameraToWorld(0, kPi / 2, 0) * Vec3::UnitX() - Vec3::UnitZ()).norm(), 0, 1e-15);
  EXPECT_NEAR((cameraToWorld(0, 0, kPi / 2) * Vec3::UnitZ() - Vec3(0, -1, 0)).norm(), 0, 1e-15);
}

TEST(Camera, ProjectInvertsDirection) {
  for (Projection p : {Projection::kPinhole, Projection::kEquirect, Projection::kFisheye}) {
    OutputCamera c;
    c.projection = p;
    c.width = 640;
    c.height = p == Projection::kEquirect ? 320 : 480;
    c.fov_deg = p == Projection::kFisheye ? 180 : 70;
    c.yaw = 0.4;
    c.pitch = -0.3;
    c.roll = 0.2;
    for (double x : {10.5, 320.0, 600.25}) {
      for (double y : {5.5, 240.0, 300.75}) {
        const auto d = c.worldDirection(x, y);
        ASSERT_TRUE(d.has_value());
        const auto q = c.project(*d);
        ASSERT_TRUE(q.has_value());
        EXPECT_NEAR(q->x(), x, 1e-9) << projectionName(p);
        EXPECT_NEAR(q->y(), y, 1e-9) << projectionName(p);
      }
    }
  }
  OutputCamera c;  // pinhole: the image's right edge is fov/2 to the right
  c.width = 1000;
  c.fov_deg = 90;
  const Vec3 right = *c.cameraDirection(1000.0, c.height / 2.0);
  EXPECT_NEAR(std::atan2(-right.y(), right.x()), kPi / 4, 1e-12);
}

TEST(Boost, MatchesSpecialRelativityAlongTheAxis) {
  // physics.md section 5 reduces to section 1 along the boost: cos theta_src =
  // (cos theta_obs - beta)/(1 - beta cos theta_obs), ratio = 1/(gamma (1 - beta cos theta_obs)).
  for (double beta : {0.5, 0.9, 0.999999}) {
    const double gamma = 1.0 / std::sqrt((1 - beta) * (1 + beta));
    for (double th : {0.0, 1e-4, 0.3, 1.5, 2.8, kPi}) {
      const Vec3 n(std::cos(th), std::sin(th), 0.0);
      const BoostedDirection b = applyBoost(n, Boost{beta, Vec3::UnitX()});
      const double c_expect = (std::cos(th) - beta) / (1 - beta * std::cos(th));
      EXPECT_NEAR(b.n.x(), c_expect, 1e-9 * (1 + gamma)) << beta << " " << th;
      EXPECT_NEAR(b.doppler * gamma * (1 - beta * std::cos(th)), 1.0, 1e-9);
      EXPECT_NEAR(b.n.norm(), 1.0, 1e-15);
    }
  }
}

TEST(SourceFromPolar, TwistRotatesAboutTheAxis) {
  const MetricFrame f = MetricFrame::fromAxis(0.0, 0.0);
  EXPECT_NEAR(f.e2.dot(f.a.cross(f.e1)), 1.0, 1e-15);
  const Vec3 n = (std::cos(1.0) * f.a + std::sin(1.0) * f.e1).normalized();
  // delta_phi = pi/2 turns e1 into e2 (physics.md section 0: azimuth phi_pix + dphi).
  const Vec3 s = sourceFromPolar(f, n, 1.0, kPi / 2);
  EXPECT_NEAR((s - (std::cos(1.0) * f.a + std::sin(1.0) * f.e2)).norm(), 0.0, 1e-15);
}

struct Case {
  const char* name;
  MetricParams p;
};

TEST(GpuTable, MirrorMatchesTheTableWithinBudget) {
  const Case cases[] = {{"schwarzschild r=3", MetricParams::schwarzschild(3.0)},
                        {"schwarzschild r=2.001", MetricParams::schwarzschild(2.001)},
                        {"kerr a=0.998 r=3", MetricParams::kerr(0.998, 3.0)},
                        {"warp v=0.8", MetricParams::alcubierre(0.8)},
                        {"warp v=1.2", MetricParams::alcubierre(1.2)},
                        {"warp v=5", MetricParams::alcubierre(5.0)}};
  const double budget = 2e-5;
  for (const Case& c : cases) {
    physics::LutBuildOptions bo;
    bo.budget_rad = budget / 2;
    auto map = physics::makeAberrationMap(c.p, physics::MapMethod::kAuto,
                                          physics::toleranceForBudget(bo.budget_rad));
    ASSERT_TRUE(map.has_value()) << c.name;
    auto table = physics::AberrationTable::build(**map, bo);
    ASSERT_TRUE(table.has_value()) << c.name;
    auto gpu = buildGpuTable(*table, budget / 2);
    ASSERT_TRUE(gpu.has_value()) << c.name;
    EXPECT_LE(gpu->max_error_rad, budget / 2) << c.name;
    const ViewSpec spec{c.p, 0.0, 0.0, std::nullopt};
    const MetricFrame f = MetricFrame::fromAxis(0.0, 0.0);
    double worst = 0;
    int mismatched = 0;
    for (int i = 0; i <= 20000; ++i) {
      const double th = kPi * i / 20000.0;
      const Vec3 n = std::cos(th) * f.a + std::sin(th) * f.e1;
      const physics::RayResult r = table->eval(th);
      const SourceSample g = evalGpuTable(*gpu, spec, f, n);
      if ((r.status == physics::RayStatus::kEscaped) != g.escaped()) {
        ++mismatched;
        continue;
      }
      if (!g.escaped()) continue;
      const Vec3 s = sourceFromPolar(f, n, r.theta_src, r.delta_phi);
      const double stretch = std::clamp(
          std::min(std::abs(r.slope), th > 1e-7 && th < kPi - 1e-7
                                          ? std::abs(std::sin(r.theta_src) / std::sin(th))
                                          : std::abs(r.slope)),
          0.1, 1.0);
      worst = std::max(worst, angleBetween(s, g.direction) / stretch);
      EXPECT_NEAR(std::log(g.freq_ratio), std::log(r.freq_ratio), 2 * physics::kRatioBudget)
          << c.name << " theta " << th;
    }
    EXPECT_LE(mismatched, 2) << c.name;  // at most the samples that straddle an edge
    EXPECT_LE(worst, 2.0 * budget / 2) << c.name;
    std::printf("%-24s %7d texels, %2zu runs, max view error %.3g rad (budget %.3g)\n", c.name,
                gpu->texelCount(), gpu->segments.size(), worst, budget / 2);
  }
}

TEST(Panorama, CubeFacesRoundTripDirections) {
  // Faces of the direction function, sampled back: every direction finds itself (to the
  // bilinear chord error of 64-texel faces).
  const CubeFaces faces = cubeFromFunction(64, directionColour);
  for (int i = 0; i < 2000; ++i) {
    const double yaw = -kPi + 2 * kPi * ((i * 37) % 2000) / 2000.0;
    const double pitch = -kPi / 2 + kPi * (i + 0.5) / 2000.0;
    const Vec3 d = directionFromYawPitch(yaw, pitch);
    const Rgba c = sampleCube(faces, d);
    const Vec3 got = Vec3(c.x(), c.y(), c.z()).normalized();
    EXPECT_LT(angleBetween(got, d), 0.02) << yaw << " " << pitch;
  }
  // And the equirectangular sampler agrees with the cube built from it.
  const Image eq = makeGridPanorama(512);
  const CubeFaces grid = cubeFromEquirect(eq, 128);
  const Rgba a = sampleCube(grid, directionFromYawPitch(0.3, 0.2));
  const Rgba b = sampleEquirect(eq, directionFromYawPitch(0.3, 0.2));
  EXPECT_NEAR((a - b).norm(), 0.0, 0.1);
}

TEST(GpuTable, SpecialRelativityIsClosedForm) {
  const GpuTable t = specialRelativityGpuTable(0.9);
  EXPECT_TRUE(t.texels.empty());
  const GpuLookup l = lookupGpuTable(t, std::cos(0.5));
  ASSERT_TRUE(l.escaped);
  EXPECT_NEAR(l.A, (std::cos(0.5) - 0.9) / (1 - 0.9 * std::cos(0.5)), 1e-15);
}

}  // namespace
}  // namespace relcam::render
