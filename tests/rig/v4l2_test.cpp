// The V4L2 camera driver against the fake UVC kernel: format negotiation, control ordering and
// read-back, stale and corrupt frames, stall watchdog, unplug with full re-initialisation, and a
// capture session writing the camera's MJPEG bytes unchanged.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>

#include "relcam/common/atomic_file.h"
#include "relcam/rig/capture_session.h"
#include "relcam/rig/fake_v4l2.h"
#include "relcam/rig/sim_mount.h"
#include "relcam/rig/v4l2_camera.h"
#include "relcam/rig/v4l2_io.h"

namespace relcam::rig {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

const char* kPath = "/dev/v4l/by-id/usb-fake-video-index0";

V4l2CameraOptions opts() {
  V4l2CameraOptions o;
  o.device = kPath;
  o.width = 640;
  o.height = 480;
  o.exposure.time_us = 20000;
  o.exposure.white_balance_k = 5000;
  return o;
}

TEST(V4l2Camera, OpensLocksControlsInUvcOrderAndStreams) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  V4l2Camera cam(dev, clock, opts());
  ASSERT_TRUE(cam.open());
  EXPECT_TRUE(dev.streaming());
  EXPECT_EQ(dev.controlLog(),
            (std::vector<std::uint32_t>{V4L2_CID_EXPOSURE_AUTO, V4L2_CID_EXPOSURE_AUTO_PRIORITY,
                                        V4L2_CID_EXPOSURE_ABSOLUTE, V4L2_CID_AUTO_WHITE_BALANCE,
                                        V4L2_CID_WHITE_BALANCE_TEMPERATURE}));
  EXPECT_EQ(dev.controlValue(V4L2_CID_EXPOSURE_ABSOLUTE), 200);  // 100 us units
  EXPECT_EQ(dev.controlValue(V4L2_CID_WHITE_BALANCE_TEMPERATURE), 5000);
  EXPECT_EQ(dev.controlValue(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
  auto f = cam.capture(clock.now());
  ASSERT_TRUE(f) << f.error().message;
  EXPECT_EQ(f->format, PixelFormat::kMjpeg);
  ASSERT_GE(f->data.size(), 4u);
  EXPECT_EQ(f->data[0], 0xFF);
  EXPECT_EQ(f->data[1], 0xD8);
  cam.close();
  EXPECT_EQ(dev.openFds(), 0);
}

TEST(V4l2Camera, FakeKernelRefusesTheWrongControlOrder) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  const int fd = dev.open(kPath, 0);
  ASSERT_GE(fd, 0);
  v4l2_control c{V4L2_CID_EXPOSURE_ABSOLUTE, 100};
  EXPECT_EQ(dev.ioctl(fd, VIDIOC_S_CTRL, &c), -EACCES);  // auto exposure still on
  v4l2_control wb{V4L2_CID_WHITE_BALANCE_TEMPERATURE, 5000};
  EXPECT_EQ(dev.ioctl(fd, VIDIOC_S_CTRL, &wb), -EACCES);
  v4l2_control bad{V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_SHUTTER_PRIORITY};
  EXPECT_EQ(dev.ioctl(fd, VIDIOC_S_CTRL, &bad), -EINVAL);  // UVC offers 1 and 3
  EXPECT_EQ(dev.close(fd), 0);
}

TEST(V4l2Camera, AdjustedModeIsRefusedWithWhatTheDeviceOffers) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  auto o = opts();
  o.width = 1920;
  o.height = 1080;
  V4l2Camera cam(dev, clock, o);
  auto r = cam.open();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kUnsupported);
  EXPECT_NE(r.error().message.find("offers 640x480 MJPG"), std::string::npos) << r.error().message;
  EXPECT_EQ(dev.openFds(), 0);
}

TEST(V4l2Camera, StaleFramesDroppedByTimestampNotCount) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  V4l2Camera cam(dev, clock, opts());
  ASSERT_TRUE(cam.open());
  clock.advance(200ms);  // four buffers fill with frames exposed during a "move"
  const auto settled = clock.now();
  auto f = cam.capture(settled);
  ASSERT_TRUE(f) << f.error().message;
  EXPECT_GE(f->exposure_start, settled);
  EXPECT_LT(f->exposure_start - settled, 33ms);
  // The four buffered frames are stale, and so is the one exposed from 198 ms (started before
  // the head settled at 200 ms although it completed after): dropping a fixed count of
  // buffers would have kept it.
  EXPECT_EQ(cam.staleDropped(), 5);
  EXPECT_EQ(f->exposure_start.time_since_epoch(), 231ms);
}

TEST(V4l2Camera, CorruptFramesAreRequeued) {
  for (auto kind : {FakeV4l2Device::Corruption::kErrorFlag, FakeV4l2Device::Corruption::kEmpty,
                    FakeV4l2Device::Corruption::kTruncated}) {
    ManualClock clock;
    FakeV4l2Device dev(clock, kPath);
    V4l2Camera cam(dev, clock, opts());
    ASSERT_TRUE(cam.open());
    dev.corruptNext(2, kind);
    auto f = cam.capture(clock.now());
    ASSERT_TRUE(f) << f.error().message;
    EXPECT_EQ(cam.corruptDropped(), 2);
    EXPECT_EQ(f->data.back(), 0xD9);
  }
}

TEST(V4l2Camera, StallTripsTheWatchdogThenReopens) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  auto o = opts();
  o.capture_timeout = 500ms;
  V4l2Camera cam(dev, clock, o);
  ASSERT_TRUE(cam.open());
  dev.stall(true);
  const auto t0 = clock.now();
  auto f = cam.capture(clock.now());
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().sys_errno, ETIMEDOUT);
  EXPECT_NEAR(std::chrono::duration<double>(clock.now() - t0).count(), 0.5, 0.01);
  EXPECT_EQ(dev.openFds(), 0);  // torn down
  dev.stall(false);
  ASSERT_TRUE(cam.open());
  EXPECT_EQ(dev.opens(), 2);
  EXPECT_TRUE(cam.capture(clock.now()));
}

TEST(V4l2Camera, UnplugMidCaptureThenFullReinitAfterReplug) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  V4l2Camera cam(dev, clock, opts());
  ASSERT_TRUE(cam.open());
  ASSERT_TRUE(cam.capture(clock.now()));
  dev.unplug();
  auto f = cam.capture(clock.now());
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().sys_errno, ENODEV);
  EXPECT_EQ(dev.openFds(), 0);
  auto absent = cam.open();
  ASSERT_FALSE(absent);
  EXPECT_EQ(absent.error().sys_errno, ENOENT);
  dev.replug();
  const auto before = dev.controlLog().size();
  ASSERT_TRUE(cam.open());
  EXPECT_EQ(dev.controlLog().size(), before + 5);  // controls re-applied after the reopen
  EXPECT_TRUE(cam.capture(clock.now()));
}

TEST(V4l2Camera, MissingAtStart) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  dev.unplug();
  V4l2Camera cam(dev, clock, opts());
  auto r = cam.open();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ENOENT);
  EXPECT_NE(r.error().message.find("plugged in"), std::string::npos);
}

// The real system seam opens only Video4Linux character devices: anything else a job's
// configuration names (a regular file, /dev/null, a directory) is refused before open(2), and
// the camera reports it as a configuration error, not a transient one to retry.
TEST(V4l2Camera, SystemIoOpensOnlyVideoDevices) {
  SystemV4l2Io io;
  const fs::path file =
      fs::temp_directory_path() / ("relcam-not-a-camera-" + std::to_string(::getpid()));
  ASSERT_TRUE(writeFileAtomic(file, std::string_view("x")));
  for (const std::string& p : {file.string(), std::string("/dev/null"), std::string("/tmp")}) {
    EXPECT_EQ(io.open(p.c_str(), O_RDWR | O_NONBLOCK), -ENOTTY) << p;
  }
  EXPECT_EQ(io.open("/dev/no-such-video-node", O_RDWR), -ENOENT);
  ManualClock clock;
  V4l2CameraOptions o = opts();
  o.device = "/dev/null";
  V4l2Camera cam(io, clock, o);
  auto r = cam.open();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kUnsupported);  // not retried as a device hiccup
  EXPECT_NE(r.error().message.find("not a V4L2 video device"), std::string::npos)
      << r.error().message;
  fs::remove(file);
}

TEST(V4l2Camera, YuyvIsConvertedToRgb) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  auto o = opts();
  o.mjpeg = false;
  V4l2Camera cam(dev, clock, o);
  ASSERT_TRUE(cam.open());
  auto f = cam.capture(clock.now());
  ASSERT_TRUE(f) << f.error().message;
  EXPECT_EQ(f->format, PixelFormat::kRgb8);
  ASSERT_EQ(f->data.size(), 640u * 480u * 3u);
  EXPECT_EQ(f->data[0], f->data[1]);  // grey (U = V = 128)
  EXPECT_EQ(f->data[1], f->data[2]);
}

TEST(V4l2Camera, SessionStoresTheCameraJpegUnchangedAndSurvivesAnUnplug) {
  ManualClock clock;
  FakeV4l2Device dev(clock, kPath);
  V4l2Camera cam(dev, clock, opts());
  ServoMountConfig mc;
  mc.pan.us_per_unit = 1000.0 / 180.0;
  mc.pan.limits = {-180, 180};
  mc.tilt.channel = 1;
  mc.tilt.us_per_unit = 1000.0 / 180.0;
  mc.tilt.limits = {-90, 90};
  mc.pan.max_speed = mc.tilt.max_speed = 120;
  SimMount mount(clock, mc, {});
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = 45;
  rq.region = Region{-30, 30, -10, 10};
  const auto plan = *CapturePlan::make(rq);
  const auto dir = fs::temp_directory_path() / ("relcam-v4l2-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  CaptureOptions o;
  o.out_dir = dir;
  o.retry_delay = 100ms;
  bool unplugged = false;
  o.progress = [&](const CaptureProgress& p) {
    if (p.event == CaptureProgress::Event::kCapturing && p.shot == 1 && !unplugged) {
      unplugged = true;
      dev.unplug();
    }
    if (p.event == CaptureProgress::Event::kRetry) dev.replug();
  };
  auto r = CaptureSession(mount, cam, clock, plan, o).run();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->retries, 1u);
  auto set = readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  EXPECT_EQ(set->camera["pixel_format"], "mjpeg");
  ASSERT_EQ(set->shots.size(), plan.shots().size());
  EXPECT_EQ(set->shots[0].file, "shot-00000.jpg");
  auto bytes = readFile(dir / set->shots[0].file, 1 << 24);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(static_cast<unsigned char>((*bytes)[0]), 0xFF);
  EXPECT_EQ(static_cast<unsigned char>((*bytes)[1]), 0xD8);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::rig
