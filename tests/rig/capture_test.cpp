// Simulated camera, capture-set format and CaptureSession on the simulated rig (the real
// ServoMount + Maestro driver over the fake Maestro), including interrupted and faulty runs.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/rig/capture_session.h"
#include "relcam/rig/sim_camera.h"
#include "relcam/rig/sim_mount.h"
#include "support/temp_dir.h"

namespace relcam::rig {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

/// A fresh path (not created: the capture creates it), removed when the test passes.
fs::path tempDir() {
  auto d = testing_support::testTempDir("relcam-rig");
  fs::remove_all(d);
  return d;
}

ServoMountConfig simHead() {
  ServoMountConfig c;
  c.pan.channel = 0;
  c.pan.us_per_unit = 1000.0 / 180.0;
  c.pan.limits = {-180, 180};
  c.pan.max_speed = 120;
  c.pan.max_accel = 400;
  c.tilt.channel = 1;
  c.tilt.us_per_unit = 1000.0 / 180.0;
  c.tilt.limits = {-90, 90};
  c.tilt.max_speed = 120;
  c.tilt.max_accel = 400;
  c.tilt.park = -90;
  c.settle = 200ms;
  return c;
}

SimCameraOptions smallCamera() {
  SimCameraOptions o;
  o.width = 64;
  o.height = 48;
  o.hfov_deg = 60;
  return o;
}

struct Rig {
  ManualClock clock;
  SimMount mount;
  SimCamera camera;
  explicit Rig(SimMountOptions mo = {})
      : mount(clock, simHead(), mo),
        camera(clock, smallCamera(), defaultEnvironment, [this] { return mount.truePose(); }) {}
};

CapturePlan smallPlan() {
  PlanRequest rq;
  rq.hfov_deg = 60;
  rq.vfov_deg = verticalFov(60, 64, 48);
  rq.overlap = 0.25;
  rq.region = Region{-60, 60, -20, 20};
  return *CapturePlan::make(rq);
}

std::vector<std::string> hashes(const fs::path& dir) {
  auto set = readCaptureSet(dir);
  EXPECT_TRUE(set) << set.error().message;
  std::vector<std::string> h;
  if (set) {
    for (const auto& s : set->shots) h.push_back(s.sha256);
  }
  return h;
}

// --- sim camera -----------------------------------------------------------------------------

TEST(SimCamera, CentrePixelLooksAlongTheCommandedDirection) {
  ManualClock clock;
  SimCameraOptions o = smallCamera();
  o.width = 65;  // odd: a pixel centre on the optical axis
  o.height = 49;
  SimCamera cam(clock, o, defaultEnvironment, {});
  const Frame f = cam.render(37.0, 21.0);
  const Eigen::Vector3f c = defaultEnvironment(directionFromYawPitch(degToRad(37), degToRad(21)));
  const std::size_t k = (24 * 65 + 32) * 3;
  auto srgb = [](float v) {
    return static_cast<int>(std::lround(
        255 * (v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1 / 2.4f) - 0.055f)));
  };
  EXPECT_EQ(f.data[k], srgb(c.x()));
  EXPECT_EQ(f.data[k + 1], srgb(c.y()));
  EXPECT_EQ(f.data[k + 2], srgb(c.z()));
  // The left edge of the image sees yaw less than the centre (yaw grows turning right).
  auto env_yaw_probe = [&](const Eigen::Vector3d& d) {
    const double y = radToDeg(yawPitchFromDirection(d).yaw);
    return Eigen::Vector3f(static_cast<float>((y + 180) / 360), 0, 0);
  };
  SimCamera probe(clock, o, env_yaw_probe, {});
  const Frame g = probe.render(0, 0);
  EXPECT_LT(g.data[(24 * 65 + 0) * 3], g.data[(24 * 65 + 64) * 3]);
  EXPECT_EQ(cam.render(37.0, 21.0).data, f.data);  // deterministic
  EXPECT_NE(cam.render(37.5, 21.0).data, f.data);
}

TEST(SimCamera, DropsFramesExposedBeforeNotBefore) {
  ManualClock clock;
  SimCamera cam(clock, smallCamera(), defaultEnvironment, {});
  ASSERT_TRUE(cam.open());
  clock.advance(100ms);
  const auto after = clock.now() + 5ms;
  auto f = cam.capture(after);
  ASSERT_TRUE(f);
  EXPECT_GE(f->exposure_start, after);
  EXPECT_LT(f->exposure_start - after, 33ms);
  EXPECT_GE(clock.now(), f->exposure_start + 10ms);  // exposure 10 ms ran before it returned
  cam.unplug();
  auto u = cam.capture(clock.now());
  ASSERT_FALSE(u);
  EXPECT_EQ(u.error().sys_errno, ENODEV);
  EXPECT_FALSE(cam.open());
  cam.replug();
  ASSERT_TRUE(cam.open());
  cam.stallNext(1);
  auto s = cam.capture(clock.now());
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().sys_errno, ETIMEDOUT);
  EXPECT_TRUE(cam.capture(clock.now()));
}

// --- capture set ----------------------------------------------------------------------------

TEST(CaptureSet, WritesReadsAndVerifies) {
  const auto dir = tempDir();
  ManualClock clock;
  SimCamera cam(clock, smallCamera(), defaultEnvironment, {});
  const auto plan = smallPlan();
  auto w = CaptureSetWriter::open(dir, {{"name", "test"}}, cam.info().toJson(), plan.toJson(),
                                  clock.wallNow(), false);
  ASSERT_TRUE(w) << w.error().message;
  ShotRecord r;
  r.index = 2;
  r.commanded = {10, 5, std::nullopt};
  r.reported = {10.01, 5, std::nullopt};
  r.time = formatUtc(clock.wallNow());
  const Frame f = cam.render(10, 5);
  auto rec = w->write(r, f);
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->file, "shot-00002.png");
  // The record's hash is the file's.
  auto bytes = readFile(dir / rec->file, 1 << 20);
  ASSERT_TRUE(bytes);
  EXPECT_EQ(rec->sha256, sha256Hex(std::span<const std::uint8_t>(
                             reinterpret_cast<const std::uint8_t*>(bytes->data()), bytes->size())));
  // PNG decodes to the same pixels (RGB order kept).
  cv::Mat img = cv::imread((dir / rec->file).string(), cv::IMREAD_COLOR);
  ASSERT_EQ(img.cols, 64);
  EXPECT_EQ(img.at<cv::Vec3b>(10, 20)[2], f.data[(10 * 64 + 20) * 3]);      // R
  EXPECT_EQ(img.at<cv::Vec3b>(10, 20)[0], f.data[(10 * 64 + 20) * 3 + 2]);  // B

  auto set = readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  EXPECT_FALSE(set->complete);
  ASSERT_EQ(set->shots.size(), 1u);
  EXPECT_EQ(set->shots[0].reported.pan_deg, 10.01);
  EXPECT_EQ(set->rig["name"], "test");
  ASSERT_TRUE(w->finish());
  EXPECT_TRUE(readCaptureSet(dir)->complete);
  // The documented top-level keys.
  auto j = nlohmann::json::parse(*readFile(dir / kCaptureJson, 1 << 20));
  EXPECT_EQ(j["format"], "relcam.capture-set");
  EXPECT_EQ(j["schema_version"], 1);
  for (const char* key : {"created", "complete", "rig", "camera", "plan", "shots"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  for (const char* key : {"index", "stop", "file", "commanded", "reported", "exposure", "time",
                          "sha256", "width", "height"}) {
    EXPECT_TRUE(j["shots"][0].contains(key)) << key;
  }
  // Tamper with the image: reading with verification fails and names the file.
  std::ofstream(dir / rec->file, std::ios::binary | std::ios::app) << "x";
  auto bad = readCaptureSet(dir);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(bad.error().message.find("shot-00002.png"), std::string::npos);
  EXPECT_TRUE(readCaptureSet(dir, false));
}

TEST(CaptureSet, RejectsHostileRecords) {
  const auto dir = tempDir();
  fs::create_directories(dir);
  auto base = [] {
    return nlohmann::json{
        {"format", "relcam.capture-set"},        {"schema_version", 1},
        {"created", "2026-01-01T00:00:00.000Z"}, {"complete", false},
        {"rig", nlohmann::json::object()},       {"camera", nlohmann::json::object()},
        {"plan", nlohmann::json::object()},      {"shots", nlohmann::json::array()}};
  };
  auto shot = [](std::string file) {
    return nlohmann::json{{"index", 0},
                          {"stop", 0},
                          {"file", file},
                          {"commanded", {{"pan_deg", 0}, {"tilt_deg", 0}}},
                          {"reported", {{"pan_deg", 0}, {"tilt_deg", 0}}},
                          {"exposure", {{"time_us", 1}, {"gain", 1}, {"white_balance_k", 5000}}},
                          {"time", "t"},
                          {"sha256", std::string(64, 'a')},
                          {"width", 1},
                          {"height", 1}};
  };
  auto tryRead = [&](const nlohmann::json& j) {
    EXPECT_TRUE(writeFileAtomic(dir / kCaptureJson, j.dump()));
    return readCaptureSet(dir, false);
  };
  EXPECT_TRUE(tryRead(base()));
  auto j = base();
  j["shots"].push_back(shot("../etc/passwd"));
  EXPECT_EQ(tryRead(j).error().code, ErrorCode::kCorrupt);
  j = base();
  j["shots"].push_back(shot("a.png"));
  j["shots"].push_back(shot("b.png"));
  EXPECT_NE(tryRead(j).error().message.find("twice"), std::string::npos);
  j = base();
  j["schema_version"] = 2;
  EXPECT_EQ(tryRead(j).error().code, ErrorCode::kUnsupported);
  j = base();
  j.erase("plan");
  EXPECT_EQ(tryRead(j).error().code, ErrorCode::kCorrupt);
  EXPECT_TRUE(writeFileAtomic(dir / kCaptureJson, std::string_view("{not json")));
  EXPECT_EQ(readCaptureSet(dir).error().code, ErrorCode::kCorrupt);
}

// --- capture session ------------------------------------------------------------------------

TEST(CaptureSession, CapturesThePlanAndParks) {
  const auto dir = tempDir();
  Rig rig;
  const auto plan = smallPlan();
  std::vector<CaptureProgress::Event> events;
  CaptureOptions o;
  o.out_dir = dir;
  o.rig_json = {{"mount", "sim"}};
  o.truth = [&] { return std::optional<MountPose>(rig.mount.truePose()); };
  o.progress = [&](const CaptureProgress& p) { events.push_back(p.event); };
  CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
  auto r = s.run();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->complete);
  EXPECT_EQ(r->captured, plan.shots().size());
  EXPECT_EQ(r->retries, 0u);
  EXPECT_GT(r->budget.move, 200ms * plan.shots().size());  // settle at least
  auto set = readCaptureSet(dir);
  ASSERT_TRUE(set) << set.error().message;
  EXPECT_TRUE(set->complete);
  ASSERT_EQ(set->shots.size(), plan.shots().size());
  for (std::size_t i = 0; i < set->shots.size(); ++i) {
    const auto& rec = set->shots[i];
    EXPECT_EQ(rec.index, i);
    EXPECT_EQ(rec.commanded.pan_deg, plan.shots()[i].yaw_deg);
    EXPECT_NEAR(rec.reported.pan_deg, rec.commanded.pan_deg, 0.05);  // 0.25 us quantisation
    EXPECT_NEAR(rec.reported.tilt_deg, rec.commanded.tilt_deg, 0.05);
    ASSERT_TRUE(rec.truth);
  }
  EXPECT_EQ(set->camera["width"], 64);
  EXPECT_EQ(set->plan, plan.toJson());
  EXPECT_EQ(events.back(), CaptureProgress::Event::kParked);
  EXPECT_NEAR(rig.mount.truePose().tilt_deg, -90.0, 0.05);
}

TEST(CaptureSession, InterruptedCaptureResumesWithNothingLost) {
  const auto plan = smallPlan();
  ASSERT_GE(plan.shots().size(), 6u);
  // Reference: one uninterrupted run.
  const auto base = tempDir();
  const auto ref_dir = base / "ref";
  {
    Rig rig;
    CaptureOptions o;
    o.out_dir = ref_dir;
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    ASSERT_TRUE(s.run());
  }
  const auto dir = base / "resumed";
  std::vector<std::string> first_hashes;
  {
    Rig rig;
    CaptureOptions o;
    o.out_dir = dir;
    CaptureSession* sp = nullptr;
    o.progress = [&](const CaptureProgress& p) {
      if (p.event == CaptureProgress::Event::kWritten && p.done == 4) sp->requestStop();
    };
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    sp = &s;
    auto r = s.run();
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("stopped before shot 4"), std::string::npos);
    EXPECT_NEAR(rig.mount.truePose().tilt_deg, -90.0, 0.05);  // parked on stop
    first_hashes = hashes(dir);
    ASSERT_EQ(first_hashes.size(), 4u);
    EXPECT_FALSE(readCaptureSet(dir)->complete);
  }
  // A crash between an image and its record leaves a stray image: it is overwritten.
  ASSERT_TRUE(writeFileAtomic(dir / "shot-00004.png", std::string_view("torn")));
  {
    Rig rig;  // a new process: fresh rig, same configuration
    CaptureOptions o;
    o.out_dir = dir;
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    auto r = s.run();
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_TRUE(r->resume.resumed);
    EXPECT_EQ(r->resume.kept, 4u);
    EXPECT_EQ(r->skipped, 4u);
    EXPECT_EQ(r->captured, plan.shots().size() - 4);
  }
  const auto final_hashes = hashes(dir);
  ASSERT_EQ(final_hashes.size(), plan.shots().size());
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(final_hashes[i], first_hashes[i]);
  // Byte-identical to the uninterrupted run (no noise, no backlash: deterministic).
  EXPECT_EQ(final_hashes, hashes(ref_dir));
  EXPECT_TRUE(readCaptureSet(dir)->complete);
}

// With backlash and pointing noise, a resumed capture photographs what the uninterrupted one
// did when every shot is approached from the same side (approach_deg) and the noise is a hash of
// the position: the true pose of a shot no longer depends on the shot before it. Without the
// one-sided approach, the first shot after the resume settles on the other side of the play.
TEST(CaptureSession, OneSidedApproachMakesAResumedCaptureByteIdentical) {
  const auto plan = smallPlan();
  SimMountOptions mo;
  mo.backlash_deg = 0.5;
  mo.noise_deg = 0.05;
  mo.seed = 7;
  const auto base = tempDir();
  auto capture = [&](const fs::path& dir, double approach, std::size_t stop_at) {
    Rig rig(mo);
    CaptureOptions o;
    o.out_dir = dir;
    o.approach_deg = approach;
    CaptureSession* sp = nullptr;
    o.progress = [&](const CaptureProgress& p) {
      if (stop_at > 0 && p.event == CaptureProgress::Event::kWritten && p.done == stop_at) {
        sp->requestStop();
      }
    };
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    sp = &s;
    return s.run().has_value();
  };
  for (double approach : {1.0, 0.0}) {
    const auto ref = base / fmt::format("ref-{}", approach);
    const auto dir = base / fmt::format("resumed-{}", approach);
    ASSERT_TRUE(capture(ref, approach, 0));
    ASSERT_FALSE(capture(dir, approach, 3));  // stopped after 3 shots, parked
    ASSERT_TRUE(capture(dir, approach, 0));   // a new process resumes
    const auto a = hashes(ref), b = hashes(dir);
    ASSERT_EQ(a.size(), plan.shots().size());
    ASSERT_EQ(b.size(), a.size());
    if (approach > 0) {
      EXPECT_EQ(a, b);
    } else {
      EXPECT_NE(a[3], b[3]) << "without the one-sided approach the 4th shot's pose depends on "
                               "where the head came from";
    }
  }
}

TEST(CaptureSession, CorruptImageIsReshotOnResume) {
  const auto plan = smallPlan();
  const auto dir = tempDir();
  {
    Rig rig;
    CaptureOptions o;
    o.out_dir = dir;
    ASSERT_TRUE(CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run());
  }
  const auto good = hashes(dir);
  std::ofstream(dir / "shot-00001.png", std::ios::binary | std::ios::trunc) << "garbage";
  Rig rig;
  CaptureOptions o;
  o.out_dir = dir;
  auto r = CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run();
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->resume.dropped.size(), 1u);
  EXPECT_NE(r->resume.dropped[0].find("shot 1"), std::string::npos);
  EXPECT_EQ(r->captured, 1u);
  EXPECT_EQ(hashes(dir), good);
}

TEST(CaptureSession, ResumeWithAnotherPlanIsRefused) {
  const auto dir = tempDir();
  Rig rig;
  CaptureOptions o;
  o.out_dir = dir;
  const auto plan = smallPlan();
  ASSERT_TRUE(CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run());
  PlanRequest rq = plan.request();
  rq.overlap = 0.3;
  const auto other = *CapturePlan::make(rq);
  auto r = CaptureSession(rig.mount, rig.camera, rig.clock, other, o).run();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("different plan"), std::string::npos);
  o.resume = false;
  auto r2 = CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run();
  ASSERT_FALSE(r2);
  EXPECT_NE(r2.error().message.find("already holds"), std::string::npos);
}

TEST(CaptureSession, UnplugMidMoveIsRetriedAfterReplug) {
  const auto dir = tempDir();
  Rig rig;
  const auto plan = smallPlan();
  int polls = 0;
  bool unplugged = false;
  rig.mount.device().setTransferHook([&](const ControlSetup& s) {
    if (s.request == maestro::kGetVariables && ++polls == 30 && !unplugged) {
      unplugged = true;
      rig.mount.device().unplug();
    }
  });
  std::vector<std::string> retries;
  CaptureOptions o;
  o.out_dir = dir;
  o.progress = [&](const CaptureProgress& p) {
    if (p.event == CaptureProgress::Event::kRetry) {
      retries.push_back(p.message);
      rig.mount.device().replug(true);  // power-cycled while away
    }
  };
  auto r = CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(unplugged);
  EXPECT_EQ(r->retries, 1u);
  ASSERT_EQ(retries.size(), 1u);
  EXPECT_NE(retries[0].find("unplugged"), std::string::npos);
  EXPECT_EQ(rig.mount.servoMount().maestro().openCount(), 2);
  EXPECT_TRUE(readCaptureSet(dir)->complete);
}

TEST(CaptureSession, DeviceGoneForGoodFailsTheShotKeepsTheRestAndResumes) {
  const auto dir = tempDir();
  const auto plan = smallPlan();
  {
    Rig rig;
    CaptureOptions o;
    o.out_dir = dir;
    o.max_attempts = 3;
    o.progress = [&](const CaptureProgress& p) {
      if (p.event == CaptureProgress::Event::kWritten && p.done == 3) rig.mount.device().unplug();
    };
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    auto r = s.run();
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().sys_errno, ENOENT);  // still absent on the last attempt
    EXPECT_NE(r.error().message.find("shot 3"), std::string::npos);
    EXPECT_NE(r.error().message.find("gave up after 3 attempts"), std::string::npos);
    EXPECT_EQ(s.summary().retries, 2u);
    EXPECT_EQ(hashes(dir).size(), 3u);
  }
  Rig rig;  // plugged back in
  CaptureOptions o;
  o.out_dir = dir;
  auto r = CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->skipped, 3u);
  EXPECT_TRUE(readCaptureSet(dir)->complete);
}

TEST(CaptureSession, ScheduledUnplugsAreWaitedOutAndTheSetIsTheSame) {
  // Camera cable out at its 2nd capture request for 40 s, the controller unplugged (and power
  // cycled) at the 7th move (shot 3's approach) for 25 s: with a 60 s device wait both are waited
  // out, parked, and the set is byte-identical to a fault-free one (the one-sided approach makes
  // the pose independent of the park in between).
  const auto plan = smallPlan();
  SimMountOptions mo;
  mo.backlash_deg = 0.5;
  mo.noise_deg = 0.05;
  const auto base = tempDir();
  struct Seen {
    int waiting = 0, back = 0, parked = 0;
    std::string message;
  };
  auto capture = [&](const fs::path& dir, bool faults, Clock::Duration wait, Seen& seen) {
    Rig rig(mo);
    if (faults) {
      rig.camera.setFaults({{SimFault::Kind::kUnplug, 2, 1, 40s, false}});
      rig.mount.setFaults({{SimFault::Kind::kUnplug, 7, 1, 25s, true}});
    }
    CaptureOptions o;
    o.out_dir = dir;
    o.approach_deg = 1.0;
    o.device_wait = wait;
    o.progress = [&](const CaptureProgress& p) {
      if (p.event == CaptureProgress::Event::kWaiting) {
        ++seen.waiting;
        seen.message = p.message;
      }
      if (p.event == CaptureProgress::Event::kDeviceBack) ++seen.back;
      if (p.event == CaptureProgress::Event::kParked && p.message.empty()) ++seen.parked;
    };
    CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
    auto r = s.run();
    return std::make_pair(r ? Error{} : r.error(), s.summary());
  };
  Seen ref_seen, seen;
  const auto [ref_err, ref] = capture(base / "ref", false, 0s, ref_seen);
  ASSERT_TRUE(ref.complete) << ref_err.message;
  ASSERT_GE(ref.total, 5u);
  const auto [err, got] = capture(base / "faulty", true, 60s, seen);
  ASSERT_TRUE(got.complete) << err.message;
  EXPECT_EQ(got.device_waits, 2u);
  EXPECT_EQ(seen.waiting, 2);
  EXPECT_EQ(seen.back, 2);
  EXPECT_EQ(seen.parked, ref_seen.parked + 1);  // the mount was gone at its wait: no park then
  EXPECT_GE(got.budget.device_wait, 40s + 25s - 2 * 3s);  // the retries spent a few seconds
  EXPECT_LE(got.budget.device_wait, 40s + 25s + 2s);
  EXPECT_EQ(hashes(base / "faulty"), hashes(base / "ref"));

  // A wait shorter than the outage: the run fails naming the shot, the cause and the wait,
  // the head parked; every shot before stays, and a run without the fault resumes there.
  Seen short_seen;
  const auto [short_err, short_sum] = capture(base / "short", true, 20s, short_seen);
  ASSERT_FALSE(short_sum.complete);
  EXPECT_NE(short_err.message.find("unplugged"), std::string::npos) << short_err.message;
  EXPECT_NE(short_err.message.find("20 s waiting for the device"), std::string::npos)
      << short_err.message;
  EXPECT_EQ(short_err.sys_errno, ENODEV);
  EXPECT_EQ(short_seen.waiting, 1);
  EXPECT_EQ(short_seen.back, 0);
  const std::size_t kept = hashes(base / "short").size();
  EXPECT_GE(kept, 1u);
  EXPECT_LT(kept, plan.shots().size());
  Seen resume_seen;
  const auto [resume_err, resumed] = capture(base / "short", false, 0s, resume_seen);
  ASSERT_TRUE(resumed.complete) << resume_err.message;
  EXPECT_EQ(resumed.skipped, kept);
  EXPECT_EQ(hashes(base / "short"), hashes(base / "ref"));
}

TEST(CaptureSession, ADeviceThatAnswersButNeverDeliversFailsAfterOneWait) {
  // The camera opens but stalls on every capture: the wait ends at once (it answers), the
  // shot gets max_attempts afresh, and then the run fails instead of waiting again.
  const auto dir = tempDir();
  Rig rig;
  rig.camera.setFaults({{SimFault::Kind::kStall, 1, 1000, std::nullopt, false}});
  CaptureOptions o;
  o.out_dir = dir;
  o.device_wait = 600s;
  int waits = 0;
  o.progress = [&](const CaptureProgress& p) {
    if (p.event == CaptureProgress::Event::kWaiting) ++waits;
  };
  const auto plan = smallPlan();
  CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
  auto r = s.run();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ETIMEDOUT);
  EXPECT_NE(r.error().message.find("shot 0"), std::string::npos) << r.error().message;
  EXPECT_EQ(waits, 1);
  EXPECT_EQ(s.summary().device_waits, 1u);
  EXPECT_LT(s.summary().budget.device_wait, 5s);
}

TEST(CaptureSession, AStopEndsAWaitForADevice) {
  // No progress comes while waiting: should_stop is polled there, so SIGTERM does not have to
  // wait out an hour's device_wait.
  const auto dir = tempDir();
  Rig rig;
  rig.camera.setFaults({{SimFault::Kind::kUnplug, 2, 1, std::nullopt, false}});
  CaptureOptions o;
  o.out_dir = dir;
  o.device_wait = 3600s;
  int polls = 0;
  bool waiting = false;
  o.progress = [&](const CaptureProgress& p) {
    if (p.event == CaptureProgress::Event::kWaiting) waiting = true;
  };
  o.should_stop = [&] { return waiting && ++polls >= 5; };
  const auto plan = smallPlan();
  CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
  auto r = s.run();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ECANCELED);
  EXPECT_NE(r.error().message.find("stopped while waiting for a device at shot 1"),
            std::string::npos)
      << r.error().message;
  EXPECT_EQ(polls, 5);
  EXPECT_LT(s.summary().budget.device_wait, 10s);
  EXPECT_EQ(hashes(dir).size(), 1u);
}

TEST(CaptureSession, CameraStallAndLatchedErrorsAreTransient) {
  const auto dir = tempDir();
  Rig rig;
  const auto plan = smallPlan();
  CaptureOptions o;
  o.out_dir = dir;
  o.progress = [&](const CaptureProgress& p) {
    if (p.event == CaptureProgress::Event::kWritten && p.done == 1) rig.camera.stallNext(1);
    if (p.event == CaptureProgress::Event::kWritten && p.done == 2) {
      rig.mount.device().latchErrors(maestro::kErrSerialOverrun);
    }
  };
  auto r = CaptureSession(rig.mount, rig.camera, rig.clock, plan, o).run();
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->retries, 2u);
  EXPECT_EQ(rig.camera.opens(), 3);  // torn down and reopened after each fault
  EXPECT_EQ(rig.mount.device().errors(), 0);
}

TEST(CaptureSession, OutOfReachPlanFailsBeforeMoving) {
  const auto dir = tempDir();
  Rig rig;
  PlanRequest rq;  // full sphere
  const auto plan = *CapturePlan::make(rq);
  ServoMountConfig c = simHead();
  c.pan.limits = {-135, 135};
  ManualClock clock;
  SimMount narrow(clock, c, {});
  CaptureOptions o;
  o.out_dir = dir;
  auto r = CaptureSession(narrow, rig.camera, clock, plan, o).run();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(dir));
  EXPECT_TRUE(narrow.device().log().empty());
}

TEST(CaptureSession, EmergencyStopIsNotRetriedNorParked) {
  const auto dir = tempDir();
  Rig rig;
  const auto plan = smallPlan();
  int polls = 0;
  rig.mount.device().setTransferHook([&](const ControlSetup& s) {
    if (s.request == maestro::kGetVariables && ++polls == 40) rig.mount.emergencyStop();
  });
  CaptureOptions o;
  o.out_dir = dir;
  bool parked = false;
  o.progress = [&](const CaptureProgress& p) {
    parked |= p.event == CaptureProgress::Event::kParked;
  };
  CaptureSession s(rig.mount, rig.camera, rig.clock, plan, o);
  auto r = s.run();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().sys_errno, ECANCELED);
  EXPECT_EQ(s.summary().retries, 0u);
  EXPECT_FALSE(parked);
}

}  // namespace
}  // namespace relcam::rig
