// Job files: the examples parse, and every case of the hostile corpus gets a clear error that
// names file:line:column and the field.
#include "relcam/daemon/job.h"

#include <gtest/gtest.h>

#include <cctype>
#include <filesystem>
#include <fstream>

#include "bad_jobs.h"
#include "relcam/daemon/paths.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace relcam;
using namespace relcam::daemon;

namespace {

class JobTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("relcam-job-test-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "root/sub");
    std::ofstream(dir_ / "root/pano.exr") << "not really an exr: the parser only checks the path";
    std::ofstream(dir_ / "outside.exr") << "x";
    fs::create_symlink("/etc/passwd", dir_ / "root/escape.exr");
    fs::create_symlink(dir_ / "outside.exr", dir_ / "root/sub/out.exr");
    fs::create_symlink(dir_ / "root/pano.exr", dir_ / "root/sub/in.exr");
    Roots r;
    r.inputs = {dir_ / "root"};
    roots_ = *r.resolved();
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  Roots roots_;
};

TEST_F(JobTest, GoodJobParsesWithEveryField) {
  auto job = parseJob(test::goodJobText(), "probe.yaml", roots_, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  EXPECT_EQ(job->name, "probe");
  EXPECT_EQ(job->frames, 4);
  EXPECT_EQ(job->frame.settings.camera.width, 64);
  EXPECT_EQ(job->frame.view.metric.kind, physics::MetricKind::kSchwarzschild);
  ASSERT_TRUE(job->panorama_path);
  EXPECT_EQ(*job->panorama_path, fs::canonical(dir_ / "root/pano.exr"));
  // Keyframes: r_obs goes 6 -> 4 over the 4 frames.
  auto f0 = job->frameAt(0), f3 = job->frameAt(3), f1 = job->frameAt(1);
  ASSERT_TRUE(f0 && f1 && f3);
  EXPECT_DOUBLE_EQ(f0->view.metric.r_obs, 6.0);
  EXPECT_DOUBLE_EQ(f3->view.metric.r_obs, 4.0);
  EXPECT_NEAR(f1->view.metric.r_obs, 6.0 - 2.0 / 3.0, 1e-12);
  // The hash follows the content.
  auto other = parseJob(test::goodJobText() + "priority: 1\n", "p.yaml", roots_, JobLimits{});
  EXPECT_FALSE(other);  // duplicate key
  std::string t = test::goodJobText();
  t.replace(t.find("width: 64"), 9, "width: 65");
  auto changed = parseJob(t, "probe.yaml", roots_, JobLimits{});
  ASSERT_TRUE(changed);
  EXPECT_NE(jobHash(*job), jobHash(*changed));
  EXPECT_EQ(jobHash(*job), jobHash(*parseJob(test::goodJobText(), "probe.yaml", roots_, {})));
}

TEST_F(JobTest, SymlinkInsideTheRootIsFollowedOneOutsideIsRefused) {
  std::string t = test::goodJobText();
  t.replace(t.find("panorama: pano.exr"), 18, "panorama: sub/in.exr");
  auto in = parseJob(t, "j.yaml", roots_, {});
  ASSERT_TRUE(in) << in.error().describe();
  EXPECT_EQ(*in->panorama_path, fs::canonical(dir_ / "root/pano.exr"));
  t = test::goodJobText();
  t.replace(t.find("panorama: pano.exr"), 18, "panorama: sub/out.exr");
  auto out = parseJob(t, "j.yaml", roots_, {});
  ASSERT_FALSE(out);
  EXPECT_NE(out.error().message.find("outside its root"), std::string::npos) << out.error().message;
  // An absolute path inside the root is fine.
  t = test::goodJobText();
  t.replace(t.find("panorama: pano.exr"), 18, "panorama: " + (dir_ / "root/pano.exr").string());
  EXPECT_TRUE(parseJob(t, "j.yaml", roots_, {}));
}

TEST_F(JobTest, ExampleJobsInConfigParse) {
  Roots r;
  r.inputs = {fs::path(RELCAM_SOURCE_DIR) / "data", fs::path(RELCAM_SOURCE_DIR) / "config"};
  r = *r.resolved();
  int n = 0;
  for (const auto& e : fs::directory_iterator(fs::path(RELCAM_SOURCE_DIR) / "config/jobs")) {
    if (e.path().extension() != ".yaml") continue;
    auto job = loadJob(e.path(), r, JobLimits{});
    EXPECT_TRUE(job) << e.path() << ": " << job.error().describe();
    if (job) {
      EXPECT_EQ(job->name, e.path().stem().string());
    }
    ++n;
  }
  EXPECT_GE(n, 4);
}

TEST_F(JobTest, HostileCorpusGetsClearErrors) {
  const auto cases = test::badJobs((dir_ / "root").string());
  ASSERT_GE(cases.size(), 200u);
  // "FILE.yaml:LINE:COLUMN: " at the start (std::regex trips GCC 12's -Wmaybe-uninitialized
  // under the sanitizer build).
  auto hasPosition = [](const std::string& msg) {
    const auto y = msg.find(".yaml:");
    if (y == std::string::npos) return false;
    std::size_t i = y + 6;
    for (int field = 0; field < 2; ++field) {
      const std::size_t start = i;
      while (i < msg.size() && std::isdigit(static_cast<unsigned char>(msg[i]))) ++i;
      if (i == start || i >= msg.size() || msg[i] != ':') return false;
      ++i;
    }
    return msg.compare(i, 1, " ") == 0;
  };
  int with_position = 0;
  for (const auto& c : cases) {
    const std::string file = (dir_ / (c.name + ".yaml")).string();
    auto job = parseJob(c.text, file, roots_, JobLimits{});
    ASSERT_FALSE(job) << c.name << " was accepted:\n" << c.text.substr(0, 2000);
    const std::string msg = job.error().describe();
    EXPECT_NE(msg.find(file), std::string::npos) << c.name << ": no file name in " << msg;
    if (hasPosition(msg)) {
      ++with_position;
    } else {
      // Only the size cap is checked before parsing, so it has no line.
      EXPECT_NE(msg.find("size limit"), std::string::npos)
          << c.name << ": no line:column in " << msg;
    }
    EXPECT_NE(msg.find(c.expect), std::string::npos)
        << c.name << ": '" << c.expect << "' not in: " << msg;
  }
  EXPECT_GE(with_position, int(cases.size()) - 2);
}

TEST_F(JobTest, LimitsComeFromTheConfiguration) {
  JobLimits tight;
  tight.max_width = 32;
  auto job = parseJob(test::goodJobText(), "probe.yaml", roots_, tight);
  ASSERT_FALSE(job);
  EXPECT_NE(job.error().message.find("render.camera.width: 64 is outside [1, 32]"),
            std::string::npos)
      << job.error().message;
  EXPECT_NE(job.error().message.find("probe.yaml:15:"), std::string::npos) << job.error().message;
}

TEST(Paths, WithinIsComponentWise) {
  EXPECT_TRUE(isWithin("/a/b/c", "/a/b"));
  EXPECT_TRUE(isWithin("/a/b", "/a/b"));
  EXPECT_FALSE(isWithin("/a/bc", "/a/b"));
  EXPECT_FALSE(isWithin("/a", "/a/b"));
  EXPECT_TRUE(isWithin("/a/b/c", "/a/b/"));
}

}  // namespace

namespace {

// A job that captures and stitches: the good one parses (the rig read, its plan counted), and
// every hostile variant of its capture, capture_set and stitch sections gets an error naming
// file:line:column and the field.
TEST(CaptureJob, ValidAndHostileCaptureSections) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-capture-job-test-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "sets/empty");
  const std::string good = test::writeCaptureJob(dir, "cap", 4);
  std::ofstream(dir / "garbage.yaml") << "format: something-else\n";
  std::ofstream(dir / "pano.exr") << "x";
  fs::create_symlink("/etc/passwd", dir / "escape.yaml");
  Roots r;
  r.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  r = *r.resolved();
  auto job = parseJob(good, "cap.yaml", r, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  ASSERT_TRUE(job->capture && job->stitch && !job->panorama_path);
  EXPECT_EQ(job->capture->plan_shots, 48u);
  EXPECT_EQ(job->stitch->width, 512);
  EXPECT_FALSE(job->stitch->width_from_render);
  EXPECT_EQ(job->capture->rig, fs::canonical(dir / "rig.yaml"));

  auto sub = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) t.replace(at, from.size(), to);
    return t;
  };
  // The width: the frames' by default and with `render`, the lens' with `lens` or 0; each its
  // own job (the stitch differs).
  {
    auto absent = parseJob(sub("  width: 512\n", ""), "cap.yaml", r, JobLimits{});
    auto render = parseJob(sub("width: 512", "width: render"), "cap.yaml", r, JobLimits{});
    auto lens = parseJob(sub("width: 512", "width: lens"), "cap.yaml", r, JobLimits{});
    auto zero = parseJob(sub("width: 512", "width: 0"), "cap.yaml", r, JobLimits{});
    ASSERT_TRUE(absent && render && lens && zero);
    EXPECT_TRUE(absent->stitch->width_from_render);
    EXPECT_TRUE(render->stitch->width_from_render);
    EXPECT_FALSE(lens->stitch->width_from_render);
    EXPECT_EQ(lens->stitch->width, 0);
    EXPECT_EQ(jobHash(*absent), jobHash(*render));
    EXPECT_EQ(jobHash(*lens), jobHash(*zero));
    EXPECT_NE(jobHash(*render), jobHash(*lens));
    EXPECT_NE(jobHash(*lens), jobHash(*job));
  }
  // The rig without its dolly axis (the block from "    dolly:" to its "home").
  {
    std::string rig = test::slurp(dir / "rig.yaml");
    const auto a = rig.find("    dolly:");
    const auto b = rig.find("      home: 0\n", a);
    ASSERT_NE(a, std::string::npos);
    rig.erase(a, b + 14 - a);
    std::ofstream(dir / "rig-no-dolly.yaml") << rig;
  }
  const std::string track = "r_obs: [[0, 10], [1, 5]]";
  auto stops = [&](const std::string& list, const std::string& dolly = "") {
    std::string t = sub("overlap: 0.3", "overlap: 0.3\n  stops_mm: " + list);
    if (!dolly.empty()) t.replace(t.find(track), track.size(), track + "\n    dolly_mm: " + dolly);
    return t;
  };
  std::string many_stops = "[0";
  for (int i = 1; i < 65; ++i) many_stops += fmt::format(", {}", i);
  many_stops += "]";
  const std::string dolly_track = sub(track, track + "\n    dolly_mm: [[0, 0], [1, 100]]");

  // Two stops and a path between them: twice the shots; frame k's stop is the nearest one.
  {
    auto two = parseJob(stops("[0, 250]", "[[0, 0], [1, 250]]"), "two.yaml", r, JobLimits{});
    ASSERT_TRUE(two) << two.error().describe();
    EXPECT_EQ(two->capture->stops_mm, (std::vector<double>{0, 250}));
    EXPECT_EQ(two->capture->plan_shots, 96u);
    ASSERT_EQ(two->dolly_keys.size(), 2u);
    EXPECT_FALSE(two->keyframes.count("dolly_mm")) << "the renderer's tracks stay its own";
    // 4 frames at 0, 83.3, 166.7 and 250 mm.
    std::vector<std::size_t> at;
    for (int k = 0; k < 4; ++k) at.push_back(two->stopAt(k, two->capture->stops_mm));
    EXPECT_EQ(at, (std::vector<std::size_t>{0, 0, 1, 1}));
    EXPECT_NEAR(two->dollyAt(1, two->capture->stops_mm), 250.0 / 3, 1e-9);
    EXPECT_NE(jobHash(*two), jobHash(*job)) << "the stops are part of the job";
    auto back = parseJob(stops("[0, 250]", "[[0, 250], [1, 0]]"), "back.yaml", r, JobLimits{});
    ASSERT_TRUE(back) << back.error().describe();
    EXPECT_EQ(back->stopAt(0, back->capture->stops_mm), 1u);
    EXPECT_NE(jobHash(*two), jobHash(*back)) << "so is the path";
  }

  struct Case {
    std::string name, text, expect;
  };
  const std::vector<Case> cases = {
      {"rig-traversal", sub("rig: rig.yaml", "rig: ../rig.yaml"), "capture.rig"},
      {"rig-absolute", sub("rig: rig.yaml", "rig: /etc/passwd"), "capture.rig"},
      {"rig-symlink-out", sub("rig: rig.yaml", "rig: escape.yaml"), "capture.rig"},
      {"rig-missing", sub("rig: rig.yaml", "rig: nope.yaml"), "capture.rig"},
      {"rig-not-a-rig", sub("rig: rig.yaml", "rig: garbage.yaml"), "capture.rig"},
      {"rig-list", sub("rig: rig.yaml", "rig: [a, b]"), "capture.rig"},
      {"plan-bogus", sub("plan: full", "plan: everything"), "capture.plan"},
      {"plan-region-bad", sub("plan: full", "plan: region:0:10:80:95"), "capture.plan"},
      {"plan-region-text", sub("plan: full", "plan: region:a:b:c:d"), "capture.plan"},
      {"overlap-nan", sub("overlap: 0.3", "overlap: .nan"), "capture.overlap"},
      {"overlap-1", sub("overlap: 0.3", "overlap: 1"), "capture.overlap"},
      {"overlap-too-many-shots", sub("overlap: 0.3", "overlap: 0.9"), "limit"},
      {"attempts-0", sub("overlap: 0.3", "overlap: 0.3\n  max_attempts: 0"),
       "capture.max_attempts"},
      {"attempts-huge", sub("overlap: 0.3", "overlap: 0.3\n  max_attempts: 1e9"),
       "capture.max_attempts"},
      {"capture-unknown", sub("overlap: 0.3", "overlap: 0.3\n  exposure: 5"), "exposure"},
      {"scene-traversal", sub("scene: panoramas/forest.exr", "scene: ../../etc/shadow"),
       "capture.scene"},
      {"scene-missing", sub("scene: panoramas/forest.exr", "scene: panoramas/none.exr"),
       "capture.scene"},
      {"no-stitch", good.substr(0, good.find("stitch:")) + good.substr(good.find("render:")),
       "stitch"},
      {"two-sources", "panorama: pano.exr\n" + good, "capture"},
      {"set-and-capture", "capture_set: sets/empty\n" + good, "capture_set"},
      {"calibration-missing", sub("calibration: calibration.yaml", "calibration: none.yaml"),
       "stitch.calibration"},
      {"calibration-garbage", sub("calibration: calibration.yaml", "calibration: garbage.yaml"),
       "stitch.calibration"},
      {"calibration-escape", sub("calibration: calibration.yaml", "calibration: escape.yaml"),
       "stitch.calibration"},
      {"stitch-width-odd", sub("width: 512", "width: 513"), "stitch.width"},
      {"stitch-width-huge", sub("width: 512", "width: 100000"), "stitch.width"},
      {"stitch-width-word", sub("width: 512", "width: wide"),
       "stitch.width: expected render, lens or an even integer, got 'wide'"},
      {"stitch-bands", sub("bands: 4", "bands: 99"), "stitch.bands"},
      {"stitch-unknown", sub("bands: 4", "bands: 4\n  seams: graphcut"), "seams"},
      // Dolly stops: a list of distinct positions within the rail's soft limits, on a rig that
      // has a dolly; the dolly_mm track only with stops.
      {"stops-scalar", stops("5"), "capture.stops_mm: expected a list"},
      {"stops-empty", stops("[]"), "capture.stops_mm: expected a list"},
      {"stops-text", stops("[0, far]"), "capture.stops_mm: expected a finite number"},
      {"stops-nan", stops("[0, .nan]"), "capture.stops_mm: expected a finite number"},
      {"stops-outside", stops("[0, 600]"), "600 mm is outside the dolly's soft limits [-500, 500]"},
      {"stops-twice", stops("[0, 100, 0]"), "0 mm is named twice"},
      {"stops-too-many", stops(many_stops), "65 stops exceed the limit of 64"},
      {"stops-too-many-shots", stops("[0, 100, 200, 300, 400]"), "240 shots, more than the limit"},
      {"stops-no-dolly", sub("rig: rig.yaml", "rig: rig-no-dolly.yaml\n  stops_mm: [0, 100]"),
       "has no dolly axis"},
      {"dolly-track-without-stops", dolly_track, "needs dolly stops"},
      {"dolly-track-scalar", stops("[0, 100]", "5"),
       "sequence.keyframes.dolly_mm: expected a list"},
  };
  std::string set_job = good.substr(good.find("stitch:"));
  const std::vector<Case> set_cases = {
      {"set-file", "version: 1\ncapture_set: rig.yaml\n" + set_job, "capture_set"},
      {"set-traversal", "version: 1\ncapture_set: ../sets\n" + set_job, "capture_set"},
      {"set-missing", "version: 1\ncapture_set: sets/none\n" + set_job, "capture_set"},
      {"panorama-and-stitch", "version: 1\npanorama: pano.exr\n" + set_job, "stitch"},
  };
  JobLimits limits;
  limits.max_shots = 200;  // the good job's plan has 48
  int n = 0;
  for (const auto* list : {&cases, &set_cases}) {
    for (const Case& c : *list) {
      const std::string file = (dir / (c.name + ".yaml")).string();
      auto j = parseJob(c.text, file, r, limits);
      ASSERT_FALSE(j) << c.name << " was accepted:\n" << c.text;
      const std::string msg = j.error().describe();
      EXPECT_NE(msg.find(file + ":"), std::string::npos) << c.name << ": " << msg;
      EXPECT_NE(msg.find(c.expect), std::string::npos)
          << c.name << ": '" << c.expect << "' not in: " << msg;
      ++n;
    }
  }
  EXPECT_EQ(n, 43);
  // A capture set directory parses.
  auto ok = parseJob("version: 1\ncapture_set: sets/empty\n" + set_job, "set.yaml", r, JobLimits{});
  ASSERT_TRUE(ok) << ok.error().describe();
  EXPECT_EQ(*ok->capture_set, fs::canonical(dir / "sets/empty"));
  fs::remove_all(dir);
}

}  // namespace
