// Rig config: the shipped files parse, malformed ones fail with file:line:column, and the
// registry builds the simulated rig end to end (a full-sphere capture from config/rig-sim.yaml).

#include "relcam/rig/rig_config.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cerrno>
#include <chrono>
#include <filesystem>

#include "relcam/common/atomic_file.h"
#include "relcam/rig/capture_session.h"
#include "relcam/rig/libusb_transport.h"

#ifndef RELCAM_SOURCE_DIR
#error "RELCAM_SOURCE_DIR must be defined"
#endif

namespace relcam::rig {
namespace {

namespace fs = std::filesystem;

const fs::path kConfigDir = fs::path(RELCAM_SOURCE_DIR) / "config";

std::string simText() { return *readFile(kConfigDir / "rig-sim.yaml", 1 << 20); }

/// rig-sim.yaml with one line replaced.
std::string edited(std::string_view from, std::string_view to) {
  std::string t = simText();
  const auto at = t.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) t.replace(at, from.size(), to);
  return t;
}

void expectConfigError(const std::string& text, std::string_view where, std::string_view what) {
  auto r = parseRigConfig(text, "rig.yaml");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kParse) << r.error().message;
  EXPECT_NE(r.error().message.find(where), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find(what), std::string::npos) << r.error().message;
}

TEST(RigConfig, ShippedConfigsParse) {
  auto sim = loadRigConfig(kConfigDir / "rig-sim.yaml");
  ASSERT_TRUE(sim) << sim.error().message;
  EXPECT_EQ(sim->mount_driver, "sim");
  EXPECT_EQ(sim->mount.pan.limits.min, -180);
  EXPECT_EQ(sim->mount.tilt.park, -90);
  EXPECT_EQ(sim->mount.settle, std::chrono::milliseconds(300));
  EXPECT_EQ(sim->camera.width, 640);
  EXPECT_DOUBLE_EQ(sim->sim_mount.backlash_deg, 0.1);
  auto hw = loadRigConfig(kConfigDir / "rig-maestro-uvc.yaml");
  ASSERT_TRUE(hw) << hw.error().message;
  EXPECT_EQ(hw->mount_driver, "maestro");
  EXPECT_EQ(hw->maestro_serial, "00123456");
  EXPECT_EQ(*hw->mount.maestro.serial_timeout_ms, 2000u);
  EXPECT_LT(hw->mount.tilt.us_per_unit, 0);
  EXPECT_EQ(hw->camera_driver, "v4l2");
  EXPECT_EQ(hw->camera_device.rfind("/dev/v4l/by-id/", 0), 0u);
}

TEST(RigConfig, MalformedConfigsNameFileLineColumn) {
  // Line numbers refer to config/rig-sim.yaml as shipped (the edits keep the line count).
  expectConfigError(edited("  settle_ms: 300", "  settle_msec: 300"), "rig.yaml:7:3",
                    "unknown key 'settle_msec' in mount");
  expectConfigError(edited("      channel: 1", "      channel: 7"), "rig.yaml:", "outside [0, 5]");
  expectConfigError(edited("      max_speed: 180        # deg/s", "      max_speed: fast"),
                    "rig.yaml:", "'fast' is not a finite number");
  expectConfigError(edited("  driver: sim               # sim | v4l2", "  driver: gphoto"),
                    "rig.yaml:", "camera driver 'gphoto'");
  expectConfigError(edited("      channel: 1", "      channel: 0"),
                    "rig.yaml:", "same servo channel");
  expectConfigError(edited("      park: -90             # camera pointing down", "      park: -95"),
                    "rig.yaml:", "park = -95 is outside min..max");
  expectConfigError(edited("  width: 640", "  width: 640\n  width: 800"),
                    "rig.yaml:", "duplicate key 'width'");
  expectConfigError(
      edited(
          "      max_pulse_us: 2510\n      max_speed: 180\n      max_accel: 720\n      park: -90",
          "      max_pulse_us: 2400\n      max_speed: 180\n      max_accel: 720\n      park: -90"),
      "rig.yaml:", "outside the servo's range");
  expectConfigError(edited("name: sim-forkarm", "name: &a sim-forkarm"), "rig.yaml:3:7", "anchors");
  expectConfigError(edited("    seed: 1", "    seed: 1\n    seeds: 2"),
                    "rig.yaml:", "unknown key 'seeds' in mount.sim");
  expectConfigError("name: x\n", "rig.yaml:1:1", "missing key 'mount'");
  auto missing = loadRigConfig(kConfigDir / "no-such-rig.yaml");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("no-such-rig.yaml"), std::string::npos);
}

TEST(RigConfig, ExactPositionOfAnUnknownKey) {
  auto r = parseRigConfig(
      "name: a\nmount:\n  driver: sim\n  axes:\n    pan: {channel: 0, us_per_unit: 5, min: -90, "
      "max: 90, speed: 3}\n    tilt: {channel: 1, us_per_unit: 5, min: -90, max: 90}\n"
      "camera: {driver: sim, width: 64, height: 48, hfov_deg: 60}\n",
      "inline.yaml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("inline.yaml:5:58: unknown key 'speed' in axis 'pan'"),
            std::string::npos)
      << r.error().message;
}

TEST(RigConfig, FaultSchedulesParseStrictlyAndStayOutOfTheRigsIdentity) {
  const std::string mount_faults =
      "    seed: 1\n    faults:\n      - {at_move: 30, fault: unplug, for_s: 20, power_cycled: "
      "true}\n      - {at_move: 50, fault: timeout, count: 2}";
  const std::string camera_faults =
      "    frame_interval_ms: 33\n    faults:\n      - {at_capture: 12, fault: unplug}\n"
      "      - {at_capture: 20, fault: stall, count: 3}";
  std::string text = edited("    seed: 1", mount_faults);
  const auto at = text.find("    frame_interval_ms: 33");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, std::string_view("    frame_interval_ms: 33").size(), camera_faults);
  auto c = parseRigConfig(text, "rig.yaml");
  ASSERT_TRUE(c) << c.error().message;
  ASSERT_EQ(c->sim_mount_faults.size(), 2u);
  EXPECT_EQ(c->sim_mount_faults[0].kind, SimFault::Kind::kUnplug);
  EXPECT_EQ(c->sim_mount_faults[0].at, 30);
  EXPECT_EQ(c->sim_mount_faults[0].duration,
            std::optional<Clock::Duration>(std::chrono::seconds(20)));
  EXPECT_TRUE(c->sim_mount_faults[0].power_cycled);
  EXPECT_EQ(c->sim_mount_faults[1].kind, SimFault::Kind::kTimeout);
  EXPECT_EQ(c->sim_mount_faults[1].count, 2);
  ASSERT_EQ(c->sim_camera_faults.size(), 2u);
  EXPECT_FALSE(c->sim_camera_faults[0].duration);  // never comes back
  EXPECT_EQ(c->sim_camera_faults[1].kind, SimFault::Kind::kStall);
  EXPECT_EQ(c->sim_camera_faults[1].count, 3);
  auto plain = parseRigConfig(simText(), "rig.yaml");
  ASSERT_TRUE(plain);
  EXPECT_EQ(c->toJson(), plain->toJson());  // a set resumes once the fault is taken out

  auto bad = [&](std::string_view fault_line, std::string_view what) {
    expectConfigError(
        edited("    seed: 1", fmt::format("    seed: 1\n    faults:\n      - {}", fault_line)),
        "rig.yaml:17:", what);
  };
  bad("{at_move: -1, fault: unplug}", "outside [0, 1000000]");
  bad("{at_move: 0, fault: timeout}", "at_move = 0 (before the first move) is for an unplug only");
  bad("{at_move: 3, fault: stall}", "fault 'stall': unplug or timeout");
  bad("{at_capture: 3, fault: unplug}", "missing key 'at_move'");
  bad("{at_move: 3, fault: unplug, for_s: -1}", "for_s = -1 is outside");
  bad("{at_move: 3, fault: unplug, for_s: .nan}", "not a finite number");
  bad("{at_move: 3, fault: timeout, count: 0}", "outside [1, 1000]");
  bad("{at_move: 3, fault: timeout, power_cycled: true}", "unknown key 'power_cycled'");
  expectConfigError(edited("    seed: 1", "    seed: 1\n    faults: {at_move: 3}"),
                    "rig.yaml:", "expected a list of faults");
  expectConfigError(edited("    frame_interval_ms: 33",
                           "    frame_interval_ms: 33\n    faults: [{at_capture: 2, fault: "
                           "timeout}]"),
                    "rig.yaml:", "fault 'timeout': unplug or stall");
}

TEST(RigConfig, TheCameraDeviceIsAPathUnderDev) {
  const std::string hw = *readFile(kConfigDir / "rig-maestro-uvc.yaml", 1 << 20);
  const std::string line = "device: /dev/v4l/by-id/usb-046d_HD_Pro_Webcam_C920-video-index0";
  ASSERT_NE(hw.find(line), std::string::npos);
  for (const char* bad : {"/etc/passwd", "/dev/../etc/shadow", "video0", "/devices/video0",
                          "/dev/v4l/../../etc/passwd"}) {
    std::string t = hw;
    t.replace(t.find(line), line.size(), std::string("device: ") + bad);
    expectConfigError(t, "rig.yaml:", "a video device under /dev");
  }
  std::string ok = hw;
  ok.replace(ok.find(line), line.size(), "device: /dev/video2");
  EXPECT_TRUE(parseRigConfig(ok, "rig.yaml"));
}

TEST(RigConfig, HardwareRigBuildsWithoutItsDevices) {
  auto hw = loadRigConfig(kConfigDir / "rig-maestro-uvc.yaml");
  ASSERT_TRUE(hw);
  ManualClock clock;
  auto rig = makeRig(*hw, clock);
  ASSERT_TRUE(rig) << rig.error().message;
  EXPECT_EQ(rig->camera->info().driver, "v4l2");
  EXPECT_EQ(rig->camera->info().format, PixelFormat::kMjpeg);
  // Real open(2) on a path that does not exist here: a clear error naming it.
  auto c = rig->camera->open();
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().sys_errno, ENOENT);
  EXPECT_NE(c.error().message.find("/dev/v4l/by-id/"), std::string::npos);
  auto m = rig->mount->connect();  // real libusb, no Maestro attached
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, ErrorCode::kIo);
}

TEST(LibusbTransport, MissingMaestroIsAClearError) {
  // Real libusb: no Maestro is attached to the build machine.
  LibusbTransport t("NO-SUCH-SERIAL");
  auto r = t.open();
  ASSERT_FALSE(r);
  EXPECT_FALSE(t.isOpen());
  if (r.error().status == UsbStatus::kNotFound) {
    EXPECT_NE(r.error().message.find("NO-SUCH-SERIAL"), std::string::npos) << r.error().message;
  }
  Maestro m(t, {});
  auto c = m.connect();
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().code, ErrorCode::kIo);
}

TEST(SimRig, FullSphereCaptureFromTheShippedConfig) {
  auto cfg = loadRigConfig(kConfigDir / "rig-sim.yaml");
  ASSERT_TRUE(cfg);
  ManualClock clock;
  auto rig = makeRig(*cfg, clock);
  ASSERT_TRUE(rig) << rig.error().message;
  const CameraInfo cam = rig->camera->info();
  PlanRequest rq;
  rq.hfov_deg = cam.hfov_deg;
  rq.vfov_deg = cam.vfov_deg;
  rq.overlap = 0.25;
  auto plan = CapturePlan::make(rq);
  ASSERT_TRUE(plan);
  const auto dir = fs::temp_directory_path() / ("relcam-simrig-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  CaptureOptions o;
  o.out_dir = dir;
  o.rig_json = cfg->toJson();
  o.truth = rig->truth();
  CaptureSession session(*rig->mount, *rig->camera, clock, *plan, o);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = session.run();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(r) << r.error().message;
  auto set = readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  EXPECT_TRUE(set->complete);
  EXPECT_EQ(set->shots.size(), plan->shots().size());
  EXPECT_EQ(set->rig["mount"]["driver"], "sim");
  for (const auto& s : set->shots) {
    ASSERT_TRUE(s.truth);
    EXPECT_NEAR(s.truth->pan_deg, s.reported.pan_deg, 0.2);  // backlash 0.1 + noise 0.02
  }
  const auto n = static_cast<double>(plan->shots().size());
  auto ms = [&](Clock::Duration d) {
    return std::chrono::duration<double, std::milli>(d).count() / n;
  };
  std::printf(
      "sim full sphere: %zu shots 640x480, wall %.2f s (%.0f ms/shot); simulated rig "
      "per shot: move+settle %.0f ms, capture %.0f ms; host per shot: render %.1f ms, "
      "encode+hash+write %.1f ms\n",
      plan->shots().size(), wall, 1000 * wall / n, ms(r->budget.move), ms(r->budget.capture),
      ms(r->budget.host_capture), ms(r->budget.host_write));
  EXPECT_LT(wall, 10.0);  // issue 4: ~40 shots from the simulator in <= 10 s
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relcam::rig
