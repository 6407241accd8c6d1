// relcam-calib live (calib/live_view.h): on the simulated head with the scene camera, the
// tracker sees near features slip against far ones when the optical centre is off the axes
// (8 mm, 40 mm), and less once it is on them; the window runs under Xvfb and its screenshot shows
// the camera's picture with the tracks and the text band drawn over it.
#include "relcam/calib/live_view.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "relcam/common/atomic_file.h"
#include "relcam/common/process.h"
#include "relcam/rig/fake_v4l2.h"
#include "relcam/rig/rig_config.h"
#include "relcam/rig/v4l2_camera.h"
#include "support/temp_dir.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;
const fs::path kConfig = fs::path(RELCAM_SOURCE_DIR) / "config" / "rig-sim-scene.yaml";

/// A pan sweep of 12 degrees in 1.5 degree steps on the scene rig whose camera offset is
/// `offset` (YAML flow list) and tilt-axis offset `tilt_axis` mm; the tracker's last
/// measurement.
LiveStats sweep(const std::string& offset, const std::string& tilt_axis) {
  auto text = readFile(kConfig, 1 << 20);
  EXPECT_TRUE(text);
  const std::string from = "camera_offset_mm: [8, 0, 3]";
  const auto at = text->find(from);
  EXPECT_NE(at, std::string::npos);
  text->replace(at, from.size(), "camera_offset_mm: " + offset);
  const std::string tilt = "tilt_axis_offset_mm: 1.5";
  EXPECT_NE(text->find(tilt), std::string::npos);
  text->replace(text->find(tilt), tilt.size(), "tilt_axis_offset_mm: " + tilt_axis);
  auto cfg = rig::parseRigConfig(*text, "rig-sim-scene.yaml");
  EXPECT_TRUE(cfg) << cfg.error().message;
  rig::ManualClock clock;
  auto r = rig::makeRig(*cfg, clock);
  EXPECT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->mount->connect());
  EXPECT_TRUE(r->camera->open());
  LiveTracker tracker(r->scene->options().lens);  // the true lens: no distortion as parallax
  LiveStats st;
  for (int i = 0; i <= 8; ++i) {
    auto m = r->mount->moveTo({-6.0 + 1.5 * i, 0.0, {}});
    EXPECT_TRUE(m);
    auto f = r->camera->capture(clock.now());
    EXPECT_TRUE(f) << f.error().message;
    st = tracker.update(*f, {"test"});
  }
  return st;
}

TEST(LiveView, ParallaxShowsTheOffsetAndFallsWhenItIsGone) {
  const LiveStats off = sweep("[8, 0, 3]", "1.5");
  const LiveStats on = sweep("[0, 0, 0]", "0");
  const LiveStats big = sweep("[40, 0, 0]", "0");
  for (const auto& [name, st] : {std::pair{"8 mm offset", off}, std::pair{"on the axes", on},
                                 std::pair{"40 mm offset", big}}) {
    std::printf(
        "%s: %zu tracks, parallax median %.3f px, 90 %% %.3f px, max %.2f px, rotation "
        "%.2f deg\n",
        name, st.tracks, st.parallax_median_px, st.parallax_p90_px, st.parallax_max_px,
        st.rotation_deg);
  }
  EXPECT_GT(off.tracks, 100u);
  EXPECT_GT(on.tracks, 100u);
  EXPECT_NEAR(off.rotation_deg, 12.0, 0.5);  // the sweep, seen through the tracks
  EXPECT_NEAR(on.rotation_deg, 12.0, 0.5);
  // The near features (the upper tail) slip with the offset. On the axes what remains is the
  // tracker's own floor (Lucas-Kanade's translation model on patches that the lens and the
  // perspective shear over the sweep): measured 0.35 px at the 90th percentile, against 0.47 px
  // at 8 mm and 1.47 px at 40 mm. The simulation is seeded, so the order is stable; the margins
  // are what it measured, less a third.
  EXPECT_GT(off.parallax_p90_px, 1.2 * on.parallax_p90_px);
  EXPECT_GT(big.parallax_p90_px, 3.0 * on.parallax_p90_px);
  EXPECT_GT(big.parallax_p90_px, 2.0 * off.parallax_p90_px);
}

// A real rig's UVC camera delivers MJPEG: through the fake kernel and the real V4L2 driver,
// the frame is decoded for the tracker; bytes that are not a JPEG are an error, not garbage on
// screen (the driver already requeues the truncated frames it can tell).
TEST(LiveView, MjpegFramesAreDecoded) {
  rig::ManualClock clock;
  const char* path = "/dev/v4l/by-id/usb-fake-video-index0";
  rig::FakeV4l2Device dev(clock, path);
  rig::V4l2CameraOptions o;
  o.device = path;
  o.width = 640;
  o.height = 480;
  rig::V4l2Camera cam(dev, clock, o);
  ASSERT_TRUE(cam.open());
  auto f = cam.capture(clock.now());
  ASSERT_TRUE(f) << f.error().message;
  ASSERT_EQ(f->format, rig::PixelFormat::kMjpeg);
  rig::Frame bad = *f;
  ASSERT_TRUE(decodeToRgb(*f));
  EXPECT_EQ(f->format, rig::PixelFormat::kRgb8);
  ASSERT_EQ(f->data.size(), 640u * 480u * 3u);
  // The fake's picture is BGR (level, level / 2, 255 - level): red = 255 - level in RGB.
  const int r = f->data[0], g = f->data[1], b = f->data[2];
  EXPECT_NEAR(r + b, 255, 6);
  EXPECT_NEAR(g, b / 2, 4);
  LiveTracker tracker(lens::Lens::pinhole(640, 480, 1.0));
  (void)tracker.update(*f, {"mjpeg"});  // draws on the decoded picture
  std::fill(bad.data.begin(), bad.data.begin() + 64, std::uint8_t{0});  // no JPEG header
  auto d = decodeToRgb(bad);
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::kCorrupt);
}

TEST(LiveView, TextIsWrappedAtSpaces) {
  const auto lines = wrapText("slide the camera 6.4 mm back and 1.2 mm left", 16);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0], "slide the camera");
  EXPECT_EQ(lines[1], "6.4 mm back and");
  EXPECT_EQ(lines[2], "1.2 mm left");
}

TEST(LiveView, WindowUnderXvfbShowsTracksAndText) {
  const fs::path dir = testing_support::testTempDir("relcam-live");
  const fs::path shot = dir / "live.png";
  if (const char* asan = std::getenv("ASAN_OPTIONS")) {  // as tests/render/preview_test.cpp
    setenv("ASAN_OPTIONS", (std::string(asan) + ":detect_leaks=0").c_str(), 1);
  }
  auto rc = runProgram({"xvfb-run", "-a", "-s", "-screen 0 1024x768x24",
                        std::string(RELCAM_BINARY_DIR) + "/calib/relcam-calib", "live", "--rig",
                        kConfig.string(), "--frames", "6", "--step-deg", "1", "--screenshot",
                        shot.string()});
  ASSERT_TRUE(rc.has_value()) << "xvfb-run is missing (Debian package xvfb)";
  ASSERT_EQ(*rc, 0);
  const cv::Mat img = cv::imread(shot.string(), cv::IMREAD_COLOR);  // BGR
  ASSERT_FALSE(img.empty());
  ASSERT_EQ(img.cols, 640);
  ASSERT_EQ(img.rows, 480);
  // The text band: black with white letters; the tracks: pure green, yellow or red dots.
  int black = 0, white = 0, tracks = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      if (y < 20) {
        black += p == cv::Vec3b(0, 0, 0);
        white += p[0] > 200 && p[1] > 200 && p[2] > 200;
      } else {
        tracks +=
            p == cv::Vec3b(0, 230, 0) || p == cv::Vec3b(0, 230, 230) || p == cv::Vec3b(0, 0, 240);
      }
    }
  }
  EXPECT_GT(black, 640 * 10);
  EXPECT_GT(white, 50);
  EXPECT_GT(tracks, 200);
}

}  // namespace
}  // namespace relcam::calib
