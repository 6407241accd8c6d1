// Rig calibration against ground truth (label `accuracy`): synthetic observations of the
// simulated room through the true lens and head (8 mm optical-centre offset, servo gains and
// non-linearity) at 1280 x 720 with a 60-degree lens, a full-sphere calibration plan with 50 %
// overlap (110 shots), 5000 points cast into the room, 0.3 px noise, one measured range (2 mm),
// solved from the nominal model. Targets of issue 5: offset within
// 0.5 mm, servo angle corrections within 0.02 deg over the commanded range, focal length within
// 0.05 %, under 10 s on 2 cores.
#include <gtest/gtest.h>

#include <cstdio>

#include "calib_fixtures.h"
#include "relcam/calib/rig_calibration.h"

namespace relcam::calib {
namespace {

using Index = rig::Kinematics::Index;

/// Largest difference of two servo corrections over [lo, hi] (degrees).
double correctionError(const rig::AxisCorrection<double>& a, const rig::AxisCorrection<double>& b,
                       double lo, double hi) {
  double worst = 0;
  for (int i = 0; i <= 360; ++i) {
    const double c = lo + (hi - lo) * i / 360.0;
    worst = std::max(worst, std::abs(a.apply(c) - b.apply(c)));
  }
  return worst;
}

TEST(RigCalibrationAccuracy, RecoversOffsetServoAndLensFromTheRoom) {
  constexpr int kW = 1280, kH = 720;
  const rig::SimScene scene(fixtures::trueScene(true, kW, kH), {});
  const auto axes = fixtures::planAxes(0.5, kW, kH);
  ASSERT_GE(axes.size(), 30u);
  SyntheticOptions so;
  so.points = 5000;
  const SyntheticCapture cap = synthesizeObservations(scene, axes, so);
  RigCalibrationOptions opt = fixtures::nominalOptions(kW, kH);
  opt.progress = [](const std::string& s) { std::fprintf(stderr, "%s\n", s.c_str()); };
  const auto cal = calibrateRig(cap.input, opt);
  ASSERT_TRUE(cal) << cal.error().describe();
  const rig::Kinematics& t = scene.options().kinematics;
  const rig::Kinematics& e = cal->kinematics;
  const auto& sd = cal->kinematics_std;
  std::fprintf(stderr,
               "offset  true (%.3f, %.3f, %.3f) mm  est (%.3f, %.3f, %.3f) +- (%.3f, %.3f, %.3f)\n",
               t.camera_offset_mm[0], t.camera_offset_mm[1], t.camera_offset_mm[2],
               e.camera_offset_mm[0], e.camera_offset_mm[1], e.camera_offset_mm[2],
               sd[Index::kCameraOffsetX], sd[Index::kCameraOffsetY], sd[Index::kCameraOffsetZ]);
  std::fprintf(stderr, "tilt axis offset true %.3f est %.3f +- %.3f mm; nonortho %.4f est %.4f\n",
               t.tilt_axis_offset_mm, e.tilt_axis_offset_mm, sd[Index::kTiltAxisOffset],
               t.tilt_axis_nonorthogonality_deg, e.tilt_axis_nonorthogonality_deg);
  std::fprintf(stderr, "mount true (%.3f %.3f %.3f) est (%.3f %.3f %.3f) deg\n",
               t.camera_mount_deg[0], t.camera_mount_deg[1], t.camera_mount_deg[2],
               e.camera_mount_deg[0], e.camera_mount_deg[1], e.camera_mount_deg[2]);
  std::fprintf(stderr, "servo correction error over the range: pan %.4f deg, tilt %.4f deg\n",
               correctionError(e.pan, t.pan, -180, 180), correctionError(e.tilt, t.tilt, -90, 90));
  std::fprintf(stderr, "pan scale %.6f +- %.6f (true %.6f) quad %.3g +- %.3g (true %.3g)\n",
               e.pan.scale, sd[Index::kPanScale], t.pan.scale, e.pan.quadratic_per_deg,
               sd[Index::kPanQuadratic], t.pan.quadratic_per_deg);
  std::fprintf(stderr, "tilt scale %.6f +- %.6f (true %.6f) quad %.3g +- %.3g (true %.3g)\n",
               e.tilt.scale, sd[Index::kTiltScale], t.tilt.scale, e.tilt.quadratic_per_deg,
               sd[Index::kTiltQuadratic], t.tilt.quadratic_per_deg);
  std::fprintf(stderr, "fx %.4f +- %.4f fy %.4f +- %.4f (true %.4f) k1 %.5f (true %.5f)\n",
               cal->lens.brown.fx, cal->lens_std[0], cal->lens.brown.fy, cal->lens_std[1],
               scene.options().lens.brown.fx, cal->lens.brown.k1, scene.options().lens.brown.k1);
  std::fprintf(stderr, "residual RMS %.3f px, %zu obs, %zu outliers, %.2f s\n",
               cal->residuals.rms_px, cal->residuals.observations, cal->residuals.outliers,
               cal->solve_seconds);
  std::fprintf(stderr, "advice: %s\n", plateAdvice(*cal).c_str());
  for (const auto& d : cal->diagnostics) std::fprintf(stderr, "diagnostic: %s\n", d.c_str());

  EXPECT_TRUE(cal->covariance_ok);
  EXPECT_TRUE(cal->unobservable.empty());
  const Eigen::Vector3d dc =
      Eigen::Vector3d(e.camera_offset_mm.data()) - Eigen::Vector3d(t.camera_offset_mm.data());
  EXPECT_LT(dc.norm(), 0.5);
  EXPECT_LT(correctionError(e.pan, t.pan, -180, 180), 0.02);
  EXPECT_LT(correctionError(e.tilt, t.tilt, -90, 90), 0.02);
  const double tf = scene.options().lens.brown.fx;
  EXPECT_LT(std::abs(cal->lens.brown.fx - tf) / tf, 5e-4);
  EXPECT_LT(std::abs(cal->lens.brown.fy - tf) / tf, 5e-4);
  // The standard deviations are honest: the errors are within 4 sigma.
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(dc[i]), 4 * sd[static_cast<std::size_t>(Index::kCameraOffsetX + i)] + 0.02);
  }
  EXPECT_LT(cal->residuals.rms_px, 0.5);
  // The solve time (target 10 s on 2 cores) is printed above, not asserted: a timed test fails
  // on a loaded machine or under the sanitizers; it belongs in a benchmark.
}

}  // namespace
}  // namespace relcam::calib
