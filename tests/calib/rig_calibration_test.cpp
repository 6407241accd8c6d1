// The rig calibration solver on small synthetic captures (fast), its refusals, its diagnosis of
// degenerate inputs, the plate advice, and the calibration file.
#include "relcam/calib/rig_calibration.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "calib_fixtures.h"
#include "relcam/calib/calibration_file.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"

namespace relcam::calib {
namespace {

using Index = rig::Kinematics::Index;
namespace fs = std::filesystem;

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}
bool anyMentions(const std::vector<std::string>& v, const std::string& s) {
  return std::any_of(v.begin(), v.end(),
                     [&](const std::string& x) { return x.find(s) != std::string::npos; });
}

SyntheticCapture smallCapture(bool near, std::size_t ranges = 1, std::size_t points = 1500) {
  const rig::SimScene scene(fixtures::trueScene(near), {});
  SyntheticOptions so;
  so.points = points;
  so.range_references = ranges;
  return synthesizeObservations(scene, fixtures::planAxes(0.5), so);
}

TEST(RigCalibration, SolvesASmallCaptureWithHonestErrors) {
  const SyntheticCapture cap = smallCapture(true);
  ASSERT_EQ(cap.input.ranges.size(), 1u);
  const auto cal = calibrateRig(cap.input, fixtures::nominalOptions());
  ASSERT_TRUE(cal) << cal.error().describe();
  const rig::Kinematics t = fixtures::trueScene().kinematics;
  EXPECT_TRUE(cal->covariance_ok);
  EXPECT_TRUE(cal->unobservable.empty());
  EXPECT_LT(cal->residuals.rms_px, 0.5);  // 0.3 px per coordinate: 0.42 px RMS length, less fit
  EXPECT_GT(cal->residuals.rms_px, 0.2);
  for (int i = 0; i < 3; ++i) {
    const auto k = static_cast<std::size_t>(Index::kCameraOffsetX + i);
    const double err = cal->kinematics.camera_offset_mm[static_cast<std::size_t>(i)] -
                       t.camera_offset_mm[static_cast<std::size_t>(i)];
    EXPECT_GT(cal->kinematics_std[k], 0.0);
    EXPECT_LT(std::abs(err), 4 * cal->kinematics_std[k] + 0.05) << "offset component " << i;
  }
  EXPECT_NEAR(cal->kinematics.pan.scale, t.pan.scale, 4 * cal->kinematics_std[Index::kPanScale]);
  // Fixed (gauge) parameters stay where they were and report no uncertainty.
  EXPECT_EQ(cal->kinematics.pan.offset_deg, 0.0);
  EXPECT_EQ(cal->kinematics_std[Index::kPanOffset], 0.0);
  EXPECT_FALSE(cal->kinematics_free[Index::kPanAxisTiltX]);
  EXPECT_NE(plateAdvice(*cal).find("back"), std::string::npos);
}

TEST(RigCalibration, SolvesAFisheyeLens) {
  rig::SceneOptions o = fixtures::trueScene();
  o.lens = lens::Lens::equidistant(640, 480, degToRad(100.0));
  o.lens.fisheye.f *= 1.01;
  o.lens.fisheye.cx += 2.0;
  o.lens.fisheye.k1 = 0.03;
  o.lens.fisheye.k2 = -0.004;
  const rig::SimScene scene(o, {});
  SyntheticOptions so;
  so.points = 1200;
  const SyntheticCapture cap = synthesizeObservations(scene, fixtures::planAxes(0.25), so);
  RigCalibrationOptions opt = fixtures::nominalOptions();
  opt.initial_lens = lens::Lens::equidistant(640, 480, degToRad(100.0));
  const auto cal = calibrateRig(cap.input, opt);
  ASSERT_TRUE(cal) << cal.error().describe();
  ASSERT_EQ(cal->lens.model, lens::Lens::Model::kFisheye);
  EXPECT_LT(cal->residuals.rms_px, 0.5);
  EXPECT_NEAR(cal->lens.fisheye.f, o.lens.fisheye.f, 4 * cal->lens_std[0] + 0.05);
  EXPECT_NEAR(cal->lens.fisheye.k1, 0.03, 4 * cal->lens_std[3] + 1e-4);
  EXPECT_GT(cal->lens_std[0], 0.0);
  EXPECT_EQ(cal->lens_std[5], 0.0);  // k3 held by default
  for (int i = 0; i < 3; ++i) {
    const auto k = static_cast<std::size_t>(Index::kCameraOffsetX + i);
    EXPECT_NEAR(cal->kinematics.camera_offset_mm[static_cast<std::size_t>(i)],
                o.kinematics.camera_offset_mm[static_cast<std::size_t>(i)],
                4 * cal->kinematics_std[k] + 0.05);
    EXPECT_LT(cal->kinematics_std[k], 1.0);  // determined, not just loosely bounded
  }
  EXPECT_LT(cal->lens_std[0], 0.5);
}

TEST(RigCalibration, WithoutNearFeaturesTheOffsetIsUnobservable) {
  const SyntheticCapture cap = smallCapture(false, 1, 600);
  EXPECT_EQ(cap.near_tracks, 0u);
  EXPECT_TRUE(cap.input.ranges.empty());
  const auto cal = calibrateRig(cap.input, fixtures::nominalOptions());
  ASSERT_TRUE(cal) << cal.error().describe();
  EXPECT_TRUE(contains(cal->unobservable, "camera_offset_x_mm"));
  EXPECT_FALSE(cal->kinematics_std[Index::kCameraOffsetX] < 2.0);  // "huge", or infinite
  for (const auto& d : cal->diagnostics) std::fprintf(stderr, "diagnostic: %s\n", d.c_str());
  EXPECT_TRUE(anyMentions(cal->diagnostics, "optical-centre offset is not determined"));
  EXPECT_NE(plateAdvice(*cal).find("could not be determined"), std::string::npos);
  // The rotations are still calibrated: the lens and the pan gain come out.
  EXPECT_NEAR(cal->lens.brown.fx, fixtures::trueScene().lens.brown.fx, 2.0);
  EXPECT_TRUE(std::isfinite(cal->lens_std[0]));
}

TEST(RigCalibration, WithoutARangeTheScaleIsUnobservable) {
  const SyntheticCapture cap = smallCapture(true, 0);
  ASSERT_TRUE(cap.input.ranges.empty());
  const auto cal = calibrateRig(cap.input, fixtures::nominalOptions());
  ASSERT_TRUE(cal) << cal.error().describe();
  EXPECT_TRUE(anyMentions(cal->diagnostics, "no range reference"));
  EXPECT_TRUE(contains(cal->unobservable, "camera_offset_x_mm"));
}

TEST(RigCalibration, HoldingTheOffsetsFixedGivesNoOffsetUncertainty) {
  const SyntheticCapture cap = smallCapture(true);
  RigCalibrationOptions opt = fixtures::nominalOptions();
  for (int i : {Index::kCameraOffsetX, Index::kCameraOffsetY, Index::kCameraOffsetZ,
                Index::kTiltAxisOffset}) {
    opt.kinematics_free[static_cast<std::size_t>(i)] = false;
  }
  const auto cal = calibrateRig(cap.input, opt);
  ASSERT_TRUE(cal) << cal.error().describe();
  EXPECT_EQ(cal->kinematics.camera_offset_mm[0], 0.0);
  EXPECT_EQ(cal->kinematics_std[Index::kCameraOffsetX], 0.0);
  // Without the offset the near points' parallax is left in the residuals.
  const auto free_cal = calibrateRig(cap.input, fixtures::nominalOptions());
  ASSERT_TRUE(free_cal);
  EXPECT_GT(cal->residuals.rms_px, free_cal->residuals.rms_px + 0.05);
}

TEST(RigCalibration, RefusesInputsItCannotSolve) {
  CalibrationInput in;
  in.width = 640;
  in.height = 480;
  in.shots = {{0, 0}};
  auto r = calibrateRig(in, fixtures::nominalOptions());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("at least 2 shots"), std::string::npos);
  in.shots.push_back({30, 0});
  in.track_count = 1;
  in.observations.push_back({5, 0, {320, 240}});
  r = calibrateRig(in, fixtures::nominalOptions());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("out of range"), std::string::npos);
  in.observations = {{0, 0, {320, 240}}};
  r = calibrateRig(in, fixtures::nominalOptions());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("no track is seen in two shots"), std::string::npos);
}

RigCalibration handMade() {
  RigCalibration c;
  c.width = 1280;
  c.height = 720;
  c.lens = lens::Lens::pinhole(1280, 720, 1.0);
  c.lens.brown.k1 = -0.1834567890123;
  c.lens_free = defaultLensFree(c.lens.model);
  for (std::size_t i = 0; i < c.lens_std.size(); ++i)
    c.lens_std[i] = c.lens_free[i] ? 0.01 * (i + 1) : 0;
  c.kinematics.camera_offset_mm = {6.4, -1.2, 0.1};
  c.kinematics.tilt_axis_offset_mm = 0.2;
  c.kinematics.pan.scale = 1.0021;
  c.kinematics_free = defaultKinematicsFree();
  for (std::size_t i = 0; i < c.kinematics_std.size(); ++i) {
    c.kinematics_std[i] = c.kinematics_free[i] ? 1e-3 * (i + 1) : 0;
  }
  c.kinematics_std[Index::kTiltQuadratic] = std::numeric_limits<double>::infinity();
  c.unobservable = {"tilt_quadratic_per_deg"};
  c.residuals = {0.37, 0.3, 2.9, 29381, 1, 4900, 110};
  c.diagnostics = {"a \"quoted\" note: with a colon"};
  return c;
}

TEST(PlateAdvice, SaysWhichWayToSlideTheCamera) {
  RigCalibration c = handMade();
  c.unobservable.clear();
  const std::string a = plateAdvice(c);
  EXPECT_NE(a.find("Slide the camera 6.4 mm back and 1.2 mm left"), std::string::npos) << a;
  EXPECT_EQ(a.find("fork-arm"), std::string::npos) << a;  // 0.2 mm: below the threshold
  c.kinematics.camera_offset_mm = {-0.2, 0.3, -0.1};
  EXPECT_NE(plateAdvice(c).find("on the tilt axis within 0.5 mm"), std::string::npos);
  c.kinematics.camera_offset_mm = {0, 0, -2.0};
  c.kinematics.tilt_axis_offset_mm = 1.5;
  const std::string b = plateAdvice(c);
  EXPECT_NE(b.find("2.0 mm up"), std::string::npos) << b;
  EXPECT_NE(b.find("1.5 mm in front of the pan axis"), std::string::npos) << b;
}

TEST(CalibrationFile, RoundTripsExactly) {
  const RigCalibration c = handMade();
  const fs::path dir =
      fs::temp_directory_path() / ("relcam_calib_file_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path file = dir / "cal.yaml";
  ASSERT_TRUE(writeCalibration(file, c));
  const auto r = readCalibration(file);
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->width, c.width);
  EXPECT_EQ(r->height, c.height);
  EXPECT_EQ(lensToArray(r->lens), lensToArray(c.lens));
  EXPECT_EQ(r->lens_free, c.lens_free);
  EXPECT_EQ(r->lens_std, c.lens_std);
  std::array<double, kKinParams> a, b;
  r->kinematics.toArray(a.data());
  c.kinematics.toArray(b.data());
  EXPECT_EQ(a, b);
  EXPECT_EQ(r->kinematics_free, c.kinematics_free);
  EXPECT_EQ(r->kinematics_std, c.kinematics_std);  // inf included
  EXPECT_EQ(r->unobservable, c.unobservable);
  EXPECT_EQ(r->residuals.rms_px, c.residuals.rms_px);
  EXPECT_EQ(r->residuals.observations, c.residuals.observations);
  EXPECT_EQ(r->diagnostics, c.diagnostics);
  // Writing what was read gives the same bytes.
  EXPECT_EQ(calibrationToYaml(*r), calibrationToYaml(c));
  fs::remove_all(dir);
}

TEST(CalibrationFile, ReaderIsStrict) {
  const std::string good = calibrationToYaml(handMade());
  ASSERT_TRUE(calibrationFromYaml(good, "good.yaml"));
  auto with = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    const auto at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return s.replace(at, from.size(), to);
  };
  auto r = calibrationFromYaml(with("kinematics:\n", "kinematics:\n  spare: 1\n"), "x.yaml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("spare"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("x.yaml:"), std::string::npos) << r.error().message;
  r = calibrationFromYaml(with("format: relcam.rig-calibration", "format: other"), "x.yaml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("expected \"relcam.rig-calibration\""), std::string::npos);
  r = calibrationFromYaml(with("{value: 0, fixed: true}", "{value: 0, fixed: true, std: 1}"),
                          "x.yaml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("exactly one of"), std::string::npos) << r.error().message;
  r = calibrationFromYaml(with("  camera_offset_y_mm:", "  camera_offset_q_mm:"), "x.yaml");
  ASSERT_FALSE(r);
  r = calibrationFromYaml(with("schema_version: 1", "schema_version: 2"), "x.yaml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not supported"), std::string::npos);
}

TEST(CalibrationFile, ASolvedCalibrationRoundTrips) {
  const SyntheticCapture cap = smallCapture(true);
  const auto cal = calibrateRig(cap.input, fixtures::nominalOptions());
  ASSERT_TRUE(cal);
  const auto r = calibrationFromYaml(calibrationToYaml(*cal), "solved.yaml");
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(calibrationToYaml(*r), calibrationToYaml(*cal));
  EXPECT_EQ(r->kinematics.camera_offset_mm, cal->kinematics.camera_offset_mm);
}

}  // namespace
}  // namespace relcam::calib
