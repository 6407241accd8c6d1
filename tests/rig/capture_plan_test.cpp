// CapturePlan: coverage of the sphere or a region, checked by sampling; serpentine travel;
// dolly stops; validation.

#include "relcam/rig/capture_plan.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>

#include "relcam/common/sphere.h"
#include "relcam/common/sphere_mask.h"

namespace relcam::rig {
namespace {

/// Fibonacci-sphere directions: near-uniform, deterministic, poles approached closely.
std::vector<Eigen::Vector3d> sphereSamples(int n) {
  std::vector<Eigen::Vector3d> out;
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (i + 0.5) * 2.0 / n;
    const double r = std::sqrt(1.0 - z * z);
    out.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  out.emplace_back(0, 0, 1);
  out.emplace_back(0, 0, -1);
  return out;
}

/// Every sample inside some effective frame (the field shrunk by 1 - overlap).
int uncovered(const CapturePlan& plan, const std::vector<Eigen::Vector3d>& dirs) {
  const auto& rq = plan.request();
  const double h = rq.hfov_deg * (1 - rq.overlap), v = rq.vfov_deg * (1 - rq.overlap);
  int missing = 0;
  for (const auto& d : dirs) {
    bool hit = false;
    for (const auto& s : plan.shots()) {
      if (frameContains(s.yaw_deg, s.pitch_deg, h, v, d)) {
        hit = true;
        break;
      }
    }
    missing += hit ? 0 : 1;
  }
  return missing;
}

TEST(CapturePlan, FullSphereCoveredWithOverlapIncludingPoles) {
  for (const auto& [h, v, ov] : std::vector<std::tuple<double, double, double>>{
           {60, verticalFov(60, 640, 480), 0.25}, {90, 70, 0.3}, {40, 30, 0.2}, {30, 50, 0.1}}) {
    PlanRequest rq;
    rq.hfov_deg = h;
    rq.vfov_deg = v;
    rq.overlap = ov;
    auto plan = CapturePlan::make(rq);
    ASSERT_TRUE(plan) << plan.error().message;
    EXPECT_EQ(uncovered(*plan, sphereSamples(20000)), 0) << h << "x" << v << " overlap " << ov;
    // One shot straight down first, one straight up last.
    EXPECT_EQ(plan->shots().front().pitch_deg, -90.0);
    EXPECT_EQ(plan->shots().back().pitch_deg, 90.0);
    int poles = 0;
    for (const auto& s : plan->shots()) poles += std::abs(s.pitch_deg) == 90.0;
    EXPECT_EQ(poles, 2);
  }
}

TEST(CapturePlan, WebcamLensGivesAboutFortyShots) {
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = verticalFov(60, 640, 480);
  rq.overlap = 0.25;
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  EXPECT_GE(plan->shots().size(), 30u);
  EXPECT_LE(plan->shots().size(), 50u);
  // Without overlap the same lens needs fewer shots (the grid is not padded needlessly).
  rq.overlap = 0.0;
  EXPECT_LT(CapturePlan::make(rq)->shots().size(), plan->shots().size());
}

TEST(CapturePlan, SerpentineBeatsRasterAndPolesDoNotPan) {
  PlanRequest rq;
  rq.hfov_deg = 50;
  rq.vfov_deg = 40;
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  const auto& s = plan->shots();
  // Raster: the same shots, each row in ascending yaw.
  auto raster = s;
  std::stable_sort(raster.begin(), raster.end(), [](const auto& a, const auto& b) {
    return a.row != b.row ? a.row < b.row : a.yaw_deg < b.yaw_deg;
  });
  double raster_travel = 0;
  for (std::size_t i = 1; i < raster.size(); ++i) {
    raster_travel += std::max(std::abs(raster[i].yaw_deg - raster[i - 1].yaw_deg),
                              std::abs(raster[i].pitch_deg - raster[i - 1].pitch_deg));
  }
  EXPECT_LT(plan->travelDeg(), 0.6 * raster_travel);
  EXPECT_EQ(s[0].yaw_deg, s[1].yaw_deg);  // nadir shot at the first shot's yaw
  EXPECT_EQ(s.back().yaw_deg, s[s.size() - 2].yaw_deg);
  // Rows alternate direction: row 1 descending, row 2 ascending.
  EXPECT_GT(s[1].yaw_deg, s[2].yaw_deg);
  std::size_t i2 = 0;
  while (s[i2].row != 2) ++i2;
  EXPECT_LT(s[i2].yaw_deg, s[i2 + 1].yaw_deg);
  // No row is padded beyond twice the naive equatorial count.
  const double h_eff = rq.hfov_deg * (1 - rq.overlap);
  std::map<int, int> per_row;
  for (const auto& shot : s) ++per_row[shot.row];
  for (const auto& [row, n] : per_row) EXPECT_LE(n, 2 * std::ceil(360 / h_eff)) << row;
  for (std::size_t i = 0; i < s.size(); ++i) EXPECT_EQ(s[i].index, i);
}

TEST(CapturePlan, RegionCoveredAndNothingFarOutside) {
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = 45;
  rq.region = Region{-40, 70, -20, 35};
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan) << plan.error().message;
  std::vector<Eigen::Vector3d> inside;
  for (const auto& d : sphereSamples(40000)) {
    const auto yp = yawPitchFromDirection(d);
    const double y = radToDeg(yp.yaw), p = radToDeg(yp.pitch);
    if (y >= -40 && y <= 70 && p >= -20 && p <= 35) inside.push_back(d);
  }
  ASSERT_GT(inside.size(), 1000u);
  EXPECT_EQ(uncovered(*plan, inside), 0);
  for (const auto& s : plan->shots()) {
    EXPECT_GE(s.yaw_deg, -40);
    EXPECT_LE(s.yaw_deg, 70);
    EXPECT_GE(s.pitch_deg, -20);
    EXPECT_LE(s.pitch_deg, 35);
  }
  PlanRequest full = rq;
  full.region.reset();
  EXPECT_LT(plan->shots().size(), CapturePlan::make(full)->shots().size() / 2);
}

TEST(CapturePlan, RegionReachingTheZenith) {
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = 45;
  rq.region = Region{-180, 180, 30, 90};
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  std::vector<Eigen::Vector3d> cap;
  for (const auto& d : sphereSamples(20000)) {
    if (d.z() >= std::sin(degToRad(30))) cap.push_back(d);
  }
  EXPECT_EQ(uncovered(*plan, cap), 0);
}

TEST(CapturePlan, DollyStopsReverseTheOrder) {
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = 45;
  rq.dolly_stops_mm = *dollyStops(3, 0, 400);
  EXPECT_EQ(rq.dolly_stops_mm, (std::vector<double>{0, 200, 400}));
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  const std::size_t per = plan->shots().size() / 3;
  ASSERT_EQ(per * 3, plan->shots().size());
  const auto& s = plan->shots();
  EXPECT_EQ(*s[per].dolly_mm, 200);
  EXPECT_EQ(s[per].pitch_deg, s[per - 1].pitch_deg);  // stop 1 starts where stop 0 ended
  EXPECT_EQ(s[per].yaw_deg, s[per - 1].yaw_deg);
  EXPECT_EQ(s[2 * per].yaw_deg, s[0].yaw_deg);
  EXPECT_EQ(plan->stopCount(), 3u);
  MountLimits lim{{-180, 180}, {-90, 90}, AxisRange{0, 300}};
  auto r = plan->checkLimits(lim);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("400 mm"), std::string::npos);
  lim.dolly.reset();
  EXPECT_NE(plan->checkLimits(lim).error().message.find("no dolly"), std::string::npos);
}

TEST(CapturePlan, LimitsNameTheShot) {
  PlanRequest rq;
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  auto r = plan->checkLimits({{-135, 135}, {-90, 90}, std::nullopt});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("outside the mount's reach"), std::string::npos);
  EXPECT_TRUE(plan->checkLimits({{-180, 180}, {-90, 90}, std::nullopt}));
}

TEST(CapturePlan, JsonRoundTripAndTamperDetection) {
  PlanRequest rq;
  rq.region = Region{0, 90, -10, 10};
  rq.dolly_stops_mm = {10, 20};
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  auto j = plan->toJson();
  auto back = CapturePlan::fromJson(nlohmann::json::parse(j.dump()));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->toJson(), j);
  j["shots"][0]["yaw_deg"] = 1.5;
  EXPECT_FALSE(CapturePlan::fromJson(j));
}

TEST(CapturePlan, InvalidRequestsAndRegionText) {
  PlanRequest rq;
  rq.hfov_deg = 0;
  EXPECT_FALSE(CapturePlan::make(rq));
  rq.hfov_deg = 60;
  rq.overlap = 0.95;
  EXPECT_FALSE(CapturePlan::make(rq));
  auto g = parseRegion("-30:60:-10.5:45");
  ASSERT_TRUE(g);
  EXPECT_EQ(g->pitch_min_deg, -10.5);
  EXPECT_FALSE(parseRegion("-30:60:-10"));
  EXPECT_FALSE(parseRegion("-30:60:x:10"));
  EXPECT_FALSE(parseRegion("60:-30:0:10"));
  EXPECT_FALSE(parseRegion("0:10:0:95"));
  EXPECT_FALSE(parseRegion("0:10:0:5:7"));
  EXPECT_FALSE(dollyStops(0, 0, 1));
}

/// Masked directions among `dirs` that no effective frame of the plan contains.
int uncoveredMasked(const CapturePlan& plan, const SphereMask& mask,
                    const std::vector<Eigen::Vector3d>& dirs) {
  std::vector<Eigen::Vector3d> masked;
  for (const auto& d : dirs) {
    if (mask.test(d)) masked.push_back(d);
  }
  EXPECT_GT(masked.size(), 0u);
  return uncovered(plan, masked);
}

TEST(CapturePlan, MaskPlanCoversEveryMaskedDirectionWithFewerShots) {
  struct Cap {
    double yaw, pitch, radius;
  };
  // A forward cone, one across the seam and touching the nadir, and a ring of small caps.
  const std::vector<std::vector<Cap>> masks = {
      {{0, 0, 40}}, {{179, -75, 25}}, {{-90, 30, 5}, {45, -20, 5}, {120, 80, 3}}};
  for (const auto& caps : masks) {
    auto mask = SphereMask::make(720);
    ASSERT_TRUE(mask);
    for (const Cap& c : caps) {
      mask->addCap(directionFromYawPitch(degToRad(c.yaw), degToRad(c.pitch)), degToRad(c.radius));
    }
    PlanRequest rq;
    rq.hfov_deg = 60;
    rq.vfov_deg = 45;
    rq.overlap = 0.25;
    auto full = CapturePlan::make(rq);
    rq.mask = *mask;
    auto plan = CapturePlan::make(rq);
    ASSERT_TRUE(full && plan) << (plan ? "" : plan.error().message);
    EXPECT_LT(plan->shots().size(), full->shots().size()) << caps.size();
    EXPECT_EQ(plan->fullSphereShotCount(), full->shots().size());
    EXPECT_EQ(uncoveredMasked(*plan, *mask, sphereSamples(100000)), 0) << caps.size();
    // Indices are the capture order, and the plan survives capture.json.
    for (std::size_t i = 0; i < plan->shots().size(); ++i) EXPECT_EQ(plan->shots()[i].index, i);
    auto back = CapturePlan::fromJson(nlohmann::json::parse(plan->toJson().dump()));
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->shots().size(), plan->shots().size());
    EXPECT_EQ(back->toJson(), plan->toJson());
    // It costs less time to capture.
    EXPECT_LT(estimateCaptureSeconds(*plan, {}), estimateCaptureSeconds(*full, {}));
  }
}

TEST(CapturePlan, FullMaskFallsBackToTheFullSphereAndEmptyNeedsNoShots) {
  auto mask = SphereMask::make(360);
  ASSERT_TRUE(mask);
  PlanRequest rq;
  auto full = CapturePlan::make(rq);
  ASSERT_TRUE(full);
  rq.mask = *mask;
  auto none = CapturePlan::make(rq);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->shots().size(), 0u);
  mask->fill(true);
  rq.mask = *mask;
  auto all = CapturePlan::make(rq);
  ASSERT_TRUE(all);
  EXPECT_EQ(all->toJson().at("shots"), full->toJson().at("shots"));
  rq.region = Region{};
  EXPECT_FALSE(CapturePlan::make(rq));  // a region or a mask, not both
}

TEST(CapturePlan, CaptureTimeFollowsTheModel) {
  PlanRequest rq;
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  CaptureTimeModel m;
  m.pan_deg_per_s = 1e12;
  m.tilt_deg_per_s = 1e12;
  m.settle_s = 0.5;
  m.shot_s = 0.25;
  const double n = double(plan->shots().size());
  EXPECT_NEAR(estimateCaptureSeconds(*plan, m), n * 0.75, 1e-6);
  // Slewing: at 10 deg/s the travel adds travelDeg / 10 when pan and tilt never both limit.
  m.pan_deg_per_s = m.tilt_deg_per_s = 10;
  EXPECT_NEAR(estimateCaptureSeconds(*plan, m), n * 0.75 + plan->travelDeg() / 10, 1e-6);
}

}  // namespace
}  // namespace relcam::rig
