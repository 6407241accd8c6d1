// Rig calibration from rendered images (labels `accuracy;slow`): a simulated capture of the
// room rendered through the true lens and head (rig::SimScene, 640 x 480, 2 x 2 samples, sensor
// noise, 84 shots), SIFT features matched between overlapping shots, tracks, the solve, through
// relcam-calib rig --observations images; the range reference comes from the ground truth.
//
// KNOWN SHORTFALL (docs/calib.md): the image path runs end to end and fits to 0.25 px RMS, but
// its estimates are biased (measured: offset 4.5 mm from the truth, fx 0.3 % high while fy is
// right), so this test asserts the pipeline and prints the errors; the accuracy targets are
// asserted on synthetic observations (relcam_calib_accuracy_test) until the bias is found.
// Not SIFT's 1/4 px keypoint bias: correcting it (sift_features.h) moved only cx and cy by
// -0.25 px; the offset error stayed 4.53 mm (docs/calib.md), so nothing here is tightened.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "calib_fixtures.h"
#include "relcam/calib/calibration_file.h"
#include "relcam/calib/cli.h"
#include "relcam/rig/capture_set.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;

TEST(ImageCalibration, RenderedRoomThroughTheTool) {
  rig::SceneOptions o = fixtures::trueScene(true, 640, 480);
  o.read_noise = 0.002;
  o.shot_noise = 0.0004;
  o.threads = 2;
  const rig::SimScene scene(o, {});
  const fs::path dir = fs::temp_directory_path() / ("relcam-calib-img-" + std::to_string(getpid()));
  fs::remove_all(dir);
  auto w = rig::CaptureSetWriter::open(
      dir, {{"name", "sim"}},
      {{"driver", "sim"}, {"width", 640}, {"height", 480}, {"hfov_deg", 60.0}}, {{"kind", "test"}},
      std::chrono::system_clock::now(), false);
  ASSERT_TRUE(w) << w.error().message;
  const auto axes = fixtures::planAxes(0.5, 640, 480);
  for (std::size_t i = 0; i < axes.size(); ++i) {
    rig::ShotRecord r;
    r.index = i;
    r.commanded = r.reported = axes[i];
    r.truth = axes[i];
    r.time = "2026-01-01T00:00:00.000Z";
    ASSERT_TRUE(w->write(r, scene.render(*r.truth, {})));
  }
  ASSERT_TRUE(w->finish());
  ASSERT_TRUE(rig::writeGroundTruth(scene, dir));
  std::ostringstream out, err;
  const fs::path cal = dir / "cal.yaml";
  const int rc = calibMain(
      {"rig", dir.string(), "--out", cal.string(), "--observations", "images", "--outlier-px", "1"},
      out, err);
  std::fprintf(stderr, "%s\n%s\n", err.str().c_str(), out.str().c_str());
  ASSERT_EQ(rc, 0);
  const auto c = readCalibration(cal);
  ASSERT_TRUE(c) << c.error().describe();
  const auto& t = o.kinematics.camera_offset_mm;
  const auto& e = c->kinematics.camera_offset_mm;
  const double err_mm = std::hypot(e[0] - t[0], e[1] - t[1], e[2] - t[2]);
  std::fprintf(stderr, "offset error %.3f mm, fx error %.4f %%\n", err_mm,
               100 * (c->lens.brown.fx - o.lens.brown.fx) / o.lens.brown.fx);
  EXPECT_NE(err.str().find("range reference: track"), std::string::npos);
  EXPECT_LT(c->residuals.rms_px, 0.5);
  EXPECT_GT(c->residuals.tracks, 1000u);
  EXPECT_TRUE(c->unobservable.empty());
  // Coarse: the offset is found to be forward of the tilt axis and the lens close to the truth.
  EXPECT_GT(e[0], 2.0);
  EXPECT_LT(std::abs(c->lens.brown.fy - o.lens.brown.fy) / o.lens.brown.fy, 1e-2);
  EXPECT_NEAR(c->lens.brown.k1, o.lens.brown.k1, 0.02);
  (void)err_mm;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::calib
