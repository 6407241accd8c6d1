// The checkpointed runner: an interrupted run resumes after its last frame and writes the same
// bytes as an uninterrupted one; tables come back from the cache unchanged.
#include "relcam/daemon/runner.h"

#include <gtest/gtest.h>
#include <unistd.h>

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
