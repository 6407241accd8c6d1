// The checkpointed runner: an interrupted run resumes after its last frame and writes the same
// bytes as an uninterrupted one; tables come back from the cache unchanged.
#include "relcam/daemon/runner.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "relcam/daemon/job.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace relcam;
using namespace relcam::daemon;

namespace {

using relcam::test::slurp;

constexpr const char* kJob = R"(version: 1
name: resume
panorama: grid:256
render:
  metric: {kind: schwarzschild, r_obs: 8}
  axis: {yaw: 180}
  camera: {width: 48, height: 27, fov_deg: 100}
sequence:
  frames: 6
  fps: 12
  keyframes:
    r_obs: [[0, 8], [1, 4]]
outputs: {png: true, exr: true, movie: true}
)";

class RunnerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("relcam-runner-test-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto j = parseJob(kJob, "resume.yaml", Roots{}, JobLimits{});
    ASSERT_TRUE(j) << j.error().describe();
    job_ = *j;
  }
  void TearDown() override {
    if (!::testing::Test::HasFailure()) fs::remove_all(dir_);
  }
  RunOptions options(const std::string& out) {
    RunOptions o;
    o.out_dir = dir_ / out;
    o.table_cache = dir_ / "cache";
    o.threads = 1;
    return o;
  }
  void expectSameOutputs(const fs::path& a, const fs::path& b, const RunResult& r) {
    ASSERT_FALSE(r.outputs.empty());
    for (const auto& name : r.outputs) {
      ASSERT_TRUE(fs::exists(a / name)) << name;
      ASSERT_TRUE(fs::exists(b / name)) << name;
      EXPECT_TRUE(slurp(a / name) == slurp(b / name)) << name << " differs";
    }
  }
  fs::path dir_;
  Job job_;
};

TEST_F(RunnerTest, InterruptedRunResumesAndWritesTheSameBytes) {
  auto full = runJob(job_, options("full"));
  ASSERT_TRUE(full) << full.error().describe();
  EXPECT_TRUE(full->completed);
  EXPECT_EQ(full->frames_done, 6);
  EXPECT_EQ(full->outputs.size(), 13u);  // 6 PNG + 6 EXR + movie
  EXPECT_EQ(full->tables_built, 6);      // r_obs changes every frame
  EXPECT_GT(fs::file_size(dir_ / "full/movie.mp4"), 1000u);

  // Stop after the third frame, as SIGTERM or a cancel would.
  RunOptions o = options("part");
  int seen = 0;
  o.progress = [&](const Progress& p) {
    if (p.stage == "frames") seen = p.frames_done;
  };
  o.should_stop = [&] { return seen >= 3; };
  auto part = runJob(job_, o);
  ASSERT_TRUE(part) << part.error().describe();
  EXPECT_FALSE(part->completed);
  EXPECT_EQ(part->frames_done, 3);
  EXPECT_FALSE(fs::exists(dir_ / "part/movie.mp4"));
  EXPECT_FALSE(fs::exists(dir_ / "part" / frameFileName(3, "png")));
  // The tables were built once by the first run and are now loaded from the cache.
  EXPECT_EQ(part->tables_loaded, 3);
  EXPECT_EQ(part->tables_built, 0);

  // A crash mid-write leaves a temporary: the resumed run removes it.
  std::ofstream(dir_ / "part/.frame_00003.png.tmp-deadbeef") << "torn";
  auto rest = runJob(job_, options("part"));
  ASSERT_TRUE(rest) << rest.error().describe();
  EXPECT_TRUE(rest->completed);
  EXPECT_EQ(rest->resumed_from, 3);
  EXPECT_FALSE(fs::exists(dir_ / "part/.frame_00003.png.tmp-deadbeef"));
  expectSameOutputs(dir_ / "full", dir_ / "part", *rest);

  // Run again: nothing left to do, nothing rewritten.
  const auto before = fs::last_write_time(dir_ / "part/movie.mp4");
  auto again = runJob(job_, options("part"));
  ASSERT_TRUE(again);
  EXPECT_EQ(again->resumed_from, 6);
  EXPECT_EQ(fs::last_write_time(dir_ / "part/movie.mp4"), before);
}

TEST_F(RunnerTest, CheckpointOfAnotherJobOrAMissingFrameRestartsThere) {
  ASSERT_TRUE(runJob(job_, options("a")));
  // A different job in the same directory starts over.
  std::string text = kJob;
  text.replace(text.find("width: 48"), 9, "width: 50");
  auto other = parseJob(text, "resume.yaml", Roots{}, JobLimits{});
  ASSERT_TRUE(other);
  auto r = runJob(*other, options("a"));
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->resumed_from, 0);
  // A frame deleted behind the checkpoint's back is rendered again, and so is everything after.
  fs::remove(dir_ / "a" / frameFileName(2, "exr"));
  auto r2 = runJob(*other, options("a"));
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->resumed_from, 2);
  EXPECT_TRUE(fs::exists(dir_ / "a" / frameFileName(2, "exr")));
}

TEST_F(RunnerTest, CorruptTableInTheCacheIsRebuilt) {
  ASSERT_TRUE(runJob(job_, options("a")));
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir_ / "cache")) {
    std::ofstream(e.path(), std::ios::binary | std::ios::trunc) << "garbage";
    ++n;
  }
  EXPECT_EQ(n, 6);
  auto r = runJob(job_, options("b"));
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->tables_built, 6);
  expectSameOutputs(dir_ / "a", dir_ / "b", *r);
}

}  // namespace

namespace {

/// The whole lab pipeline in process: capture on the simulated rig, stitch, render. Stopped in
/// the capture and resumed, it writes the same bytes as an uninterrupted run; run again, it
/// skips every stage.
TEST(StagedRunner, CaptureStitchRenderResumesByteIdentical) {
  const fs::path dir = fs::temp_directory_path() / ("relcam-staged-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string text = test::writeCaptureJob(dir, "staged", 3);
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  auto job = parseJob(text, (dir / "staged.yaml").string(), roots, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  ASSERT_TRUE(job->capture && job->stitch);
  EXPECT_EQ(job->capture->plan_shots, 48u);
  auto opts = [&](const std::string& out) {
    RunOptions o;
    o.out_dir = dir / out;
    o.table_cache = dir / "cache";
    o.threads = 2;
    return o;
  };
  std::vector<std::string> stages;
  RunOptions o = opts("full");
  o.progress = [&](const Progress& p) {
    if (stages.empty() || stages.back() != p.stage) stages.push_back(p.stage);
  };
  auto full = runJob(*job, o);
  ASSERT_TRUE(full) << full.error().describe();
  ASSERT_TRUE(full->completed);
  EXPECT_EQ(full->shots_captured, 48);
  EXPECT_TRUE(full->stitched_now);
  EXPECT_GT(full->stitch.value("coverage_percent", 0.0), 99.0);
  EXPECT_EQ(full->stitch.value("shots_placed_by_features", 0), 48);
  EXPECT_EQ(stages.front(), "capture");
  EXPECT_NE(std::find(stages.begin(), stages.end(), "stitch"), stages.end());
  EXPECT_EQ(stages.back(), "done");

  // Stopped after 20 shots (SIGTERM, cancel), then resumed by a new run (a new process's rig).
  RunOptions p = opts("part");
  int shots = 0;
  p.progress = [&](const Progress& pr) {
    if (pr.stage == "capture") shots = pr.frames_done;
  };
  p.should_stop = [&] { return shots >= 20; };
  auto part = runJob(*job, p);
  ASSERT_TRUE(part) << part.error().describe();
  EXPECT_FALSE(part->completed);
  EXPECT_FALSE(fs::exists(dir / "part/panorama.exr"));
  auto rest = runJob(*job, opts("part"));
  ASSERT_TRUE(rest) << rest.error().describe();
  ASSERT_TRUE(rest->completed);
  EXPECT_EQ(rest->shots_skipped, 20);
  EXPECT_EQ(rest->shots_captured, 28);
  for (const auto& name : full->outputs) {
    if (name == "stitch-report.json") continue;  // it records the stitch's timings
    EXPECT_TRUE(slurp(dir / "full" / name) == slurp(dir / "part" / name)) << name << " differs";
  }
  // The images too (capture.json records wall-clock times and differs).
  for (const auto& e : fs::directory_iterator(dir / "full/capture")) {
    if (e.path().extension() != ".png") continue;
    EXPECT_TRUE(slurp(e.path()) == slurp(dir / "part/capture" / e.path().filename()))
        << e.path().filename();
  }
  // Again: every stage is found done.
  auto again = runJob(*job, opts("part"));
  ASSERT_TRUE(again);
  EXPECT_EQ(again->shots_captured, 0);
  EXPECT_FALSE(again->stitched_now);
  EXPECT_EQ(again->resumed_from, 3);
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

/// An existing capture set is untrusted: a shot that is a symlink is refused.
TEST(StagedRunner, CaptureSetWithASymlinkedShotIsRefused) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-staged-ln-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "sets");
  std::string text = test::writeCaptureJob(dir, "set", 2);
  // Capture a tiny region with the rig first (a real set), then point a shot at another file.
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  const std::string region = "plan: region:-20:20:-10:10";
  text.replace(text.find("plan: full"), 10, region);
  auto job = parseJob(text, "set.yaml", roots, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  RunOptions o;
  o.out_dir = dir / "sets/a";
  o.threads = 2;
  auto r = runJob(*job, o);
  ASSERT_TRUE(r) << r.error().describe();
  const fs::path set = dir / "sets/a/capture";
  const std::string set_job = fmt::format(R"(version: 1
name: from-set
capture_set: sets/a/capture
stitch: {{calibration: calibration.yaml, width: 256}}
render:
  metric: {{kind: minkowski, beta: 0.5}}
  camera: {{width: 16, height: 9}}
)");
  auto ok = parseJob(set_job, "from-set.yaml", roots, JobLimits{});
  ASSERT_TRUE(ok) << ok.error().describe();
  RunOptions o2;
  o2.out_dir = dir / "out2";
  o2.threads = 2;
  ASSERT_TRUE(runJob(*ok, o2)) << "a plain capture set stitches";
  // Now a shot that is a symlink to a file outside the set.
  fs::path shot;
  for (const auto& e : fs::directory_iterator(set)) {
    if (e.path().extension() == ".png") shot = e.path();
  }
  ASSERT_FALSE(shot.empty());
  fs::copy_file(shot, dir / "elsewhere.png");
  fs::remove(shot);
  fs::create_symlink(dir / "elsewhere.png", shot);
  RunOptions o3;
  o3.out_dir = dir / "out3";
  auto bad = runJob(*ok, o3);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("symlinks are refused"), std::string::npos)
      << bad.error().message;
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

}  // namespace
