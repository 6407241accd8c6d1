// relcam-calib's command line in-process (calib/src/cli.cpp) on simulated capture sets written
// with their ground truth: rig writes the calibration and prints the plate advice, verify
// passes or fails on the offset, errors are clear.
#include "relcam/calib/cli.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <sstream>

#include "calib_fixtures.h"
#include "relcam/calib/calibration_file.h"
#include "relcam/rig/capture_set.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;

using fixtures::CliRun;
CliRun run(const std::vector<std::string>& args) { return fixtures::runCalib(args); }

/// A small simulated capture (320 x 240, 84 shots) with ground-truth.json; the head's true
/// angles differ a little from the commanded ones, as SimMount's would. The images are blank
/// (cheap to write): --observations ground-truth reads the truth, not the pixels.
fs::path writeCapture(const std::string& name, std::array<double, 3> offset_mm) {
  rig::SceneOptions o = fixtures::trueScene(true, 320, 240);
  o.kinematics.camera_offset_mm = offset_mm;
  const rig::SimScene scene(o, {});
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-calib-cli-" + name + "-" + std::to_string(getpid()));
  fs::remove_all(dir);
  auto w = rig::CaptureSetWriter::open(
      dir, {{"name", "sim"}},
      {{"driver", "sim"}, {"width", 320}, {"height", 240}, {"hfov_deg", 60.0}}, {{"kind", "test"}},
      std::chrono::system_clock::now(), false);
  EXPECT_TRUE(w) << w.error().message;
  const auto axes = fixtures::planAxes(0.5, 320, 240);
  for (std::size_t i = 0; i < axes.size(); ++i) {
    rig::ShotRecord r;
    r.index = i;
    r.commanded = r.reported = axes[i];
    r.truth = rig::MountPose{axes[i].pan_deg + 0.003, axes[i].tilt_deg - 0.002, {}};
    r.time = "2026-01-01T00:00:00.000Z";
    rig::Frame blank;
    blank.width = o.width;
    blank.height = o.height;
    blank.data.assign(static_cast<std::size_t>(3 * o.width * o.height), 0);
    EXPECT_TRUE(w->write(r, blank));
  }
  EXPECT_TRUE(w->finish());
  EXPECT_TRUE(rig::writeGroundTruth(scene, dir));
  return dir;
}

/// The capture with the 8 mm offset, written once for the tests that read it.
const fs::path& offsetCapture() {
  struct Owned {
    fs::path dir = writeCapture("off", {8.0, 0.0, 3.0});
    ~Owned() {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  };
  static const Owned capture;
  return capture.dir;
}

TEST(CalibCli, HelpExplains) {
  const CliRun r = run({"--help"});
  EXPECT_EQ(r.rc, 0);
  EXPECT_NE(r.out.find("parallax"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("verify"), std::string::npos);
  const CliRun s = run({"rig", "--help"});
  EXPECT_EQ(s.rc, 0);
  EXPECT_NE(s.out.find("--out"), std::string::npos) << s.out;
  EXPECT_EQ(run({}).rc, 2);
}

TEST(CalibCli, RigWritesTheCalibrationAndTheAdvice) {
  const fs::path& dir = offsetCapture();
  const fs::path cal = dir / "cal.yaml";
  const CliRun r =
      run({"rig", dir.string(), "--out", cal.string(), "--points", "2000", "--noise-px", "0.1"});
  ASSERT_EQ(r.rc, 0) << r.err << r.out;
  EXPECT_NE(r.err.find("rotation stage"), std::string::npos) << r.err;  // progress on stderr
  EXPECT_NE(r.out.find("Slide the camera"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("mm back"), std::string::npos) << r.out;
  const auto c = readCalibration(cal);
  ASSERT_TRUE(c) << c.error().describe();
  EXPECT_EQ(c->width, 320);
  EXPECT_NEAR(c->kinematics.camera_offset_mm[0], 8.0, 1.0);  // coarse: 320 x 240
  // report prints the file again: the estimates and the same advice.
  const CliRun rep = run({"report", cal.string()});
  ASSERT_EQ(rep.rc, 0) << rep.err;
  EXPECT_NE(rep.out.find("camera_offset_x_mm"), std::string::npos) << rep.out;
  EXPECT_NE(rep.out.find("Slide the camera"), std::string::npos) << rep.out;
  const auto advice = r.out.substr(r.out.find("Slide the camera"));
  EXPECT_NE(rep.out.find(advice), std::string::npos) << rep.out;
  EXPECT_EQ(run({"report", (dir / "missing.yaml").string()}).rc, 2);
}

TEST(CalibCli, VerifyFailsUntilTheCameraIsMoved) {
  const CliRun v =
      run({"verify", offsetCapture().string(), "--points", "800", "--noise-px", "0.1"});
  EXPECT_EQ(v.rc, 1);
  EXPECT_NE(v.out.find("verify: FAILED"), std::string::npos) << v.out;
  const fs::path moved = writeCapture("on", {0.0, 0.0, 0.0});
  const CliRun ok = run(
      {"verify", moved.string(), "--points", "2000", "--noise-px", "0.1", "--threshold-mm", "1.0"});
  EXPECT_EQ(ok.rc, 0) << ok.out << ok.err;
  EXPECT_NE(ok.out.find("verify: OK"), std::string::npos) << ok.out;
  fs::remove_all(moved);
}

TEST(CalibCli, RigHoldsALensCalibratedBeforehand) {
  const fs::path& dir = offsetCapture();
  // A lens file as relcam-calib intrinsics writes it: the true lens, a nominal head.
  rig::SceneOptions o = fixtures::trueScene(true, 320, 240);
  RigCalibration lens_only;
  lens_only.width = 320;
  lens_only.height = 240;
  lens_only.lens = o.lens;
  lens_only.lens_free.assign(lensParamNames(o.lens.model).size(), true);
  lens_only.kinematics_free.fill(false);
  const fs::path lens_file = dir / "lens.yaml";
  ASSERT_TRUE(writeCalibration(lens_file, lens_only));
  const fs::path cal = dir / "cal-held.yaml";
  const CliRun r = run({"rig", dir.string(), "--intrinsics", lens_file.string(), "--out",
                        cal.string(), "--points", "1500", "--noise-px", "0.1"});
  ASSERT_EQ(r.rc, 0) << r.err << r.out;
  EXPECT_NE(r.err.find("(held)"), std::string::npos) << r.err;
  const auto c = readCalibration(cal);
  ASSERT_TRUE(c) << c.error().describe();
  EXPECT_EQ(lensToArray(c->lens), lensToArray(o.lens));  // held exactly
  for (bool f : c->lens_free) EXPECT_FALSE(f);
  EXPECT_NEAR(c->kinematics.camera_offset_mm[0], 8.0, 1.0);
  // --free refines one of its parameters.
  const CliRun f = run({"rig", dir.string(), "--intrinsics", lens_file.string(), "--free", "fx",
                        "--out", cal.string(), "--points", "1500", "--noise-px", "0.1"});
  ASSERT_EQ(f.rc, 0) << f.err;
  const auto cf = readCalibration(cal);
  ASSERT_TRUE(cf);
  EXPECT_TRUE(cf->lens_free[0]);
  EXPECT_FALSE(cf->lens_free[1]);
  // A lens for another image size is refused.
  lens_only.width = 640;
  ASSERT_TRUE(writeCalibration(lens_file, lens_only));
  const CliRun bad = run({"rig", dir.string(), "--intrinsics", lens_file.string(), "--out",
                          (dir / "never.yaml").string()});
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.err.find("calibrated for 640x240 images, the capture's are 320x240"),
            std::string::npos)
      << bad.err;
  EXPECT_FALSE(fs::exists(dir / "never.yaml"));
}

TEST(CalibCli, ClearErrors) {
  // A copy without ground truth, so the shared capture stays whole.
  const fs::path dir = offsetCapture().string() + "-nogt";
  fs::remove_all(dir);
  fs::copy(offsetCapture(), dir);
  CliRun r =
      run({"rig", dir.string(), "--out", (dir / "c.yaml").string(), "--observations", "images"});
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("no feature tracks"), std::string::npos) << r.err;
  r = run({"rig", dir.string(), "--out", (dir / "c.yaml").string(), "--fix", "camera_offset"});
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("unknown parameter \"camera_offset\""), std::string::npos) << r.err;
  fs::remove(dir / rig::kGroundTruthJson);
  r = run({"rig", dir.string(), "--out", (dir / "c.yaml").string()});
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("ground-truth.json"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "c.yaml"));
  r = run({"rig", (dir / "missing").string(), "--out", (dir / "c.yaml").string()});
  EXPECT_EQ(r.rc, 2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::calib
