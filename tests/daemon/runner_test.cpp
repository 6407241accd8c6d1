// The checkpointed runner: an interrupted run resumes after its last frame and writes the same
// bytes as an uninterrupted one; tables come back from the cache unchanged.
#include "relcam/daemon/runner.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "relcam/daemon/job.h"
#include "relcam/render/image.h"
#include "relcam/render/visibility.h"
#include "relcam/rig/sim_scene.h"
#include "support/temp_dir.h"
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
  // The tables were built once by the first run and are now loaded from the cache: the plan's
  // (made over all six frames, so that the resumed run renders the same bytes) and any of the
  // three frames' own.
  EXPECT_EQ(part->tables_built, 0);
  EXPECT_EQ(part->tables["loaded"].get<int>(), part->tables["built"].get<int>());
  EXPECT_GE(part->tables_loaded, 3);
  EXPECT_LE(part->tables_loaded, 6);
  EXPECT_EQ(part->tables["choice"], "per-frame") << part->tables.dump();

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

// The validity check (docs/jobs.md "Validity"): with a stated scene depth, a near scene seen
// from an offset optical centre warns in the result with its numbers; strict refuses the job
// before any frame; a far scene passes. A bad section gets its file:line:column.
TEST_F(RunnerTest, ValidityWarnsOrRefusesANearScene) {
  auto withValidity = [&](const std::string& v) {
    return parseJob(std::string(kJob) + "validity: " + v + "\n", "validity.yaml", Roots{},
                    JobLimits{});
  };
  struct Bad {
    std::string section, expect;
  };
  for (const Bad& b : std::vector<Bad>{
           {"{scene_depth_m: 0}", "validity.yaml:14:27: validity.scene_depth_m: 0 is outside"},
           {"{scene_depth_m: -1}", "validity.scene_depth_m: -1 is outside"},
           {"{scene_depth_m: .nan}", "validity.scene_depth_m: expected a finite number"},
           {"{scene_depth_m: 2, strict: maybe}", "validity.strict: expected true or false"},
           {"{scene_depth_m: 2, depth: 3}", "unknown key 'depth' in validity"},
           {"{centre_offset_mm: 3}", "only a stitched panorama estimates the scene's depth"},
       }) {
    auto j = withValidity(b.section);
    ASSERT_FALSE(j) << b.section;
    EXPECT_NE(j.error().describe().find(b.expect), std::string::npos)
        << b.section << ": " << j.error().describe();
  }
  // 8 mm at 0.5 m: 16 mrad, many output pixels; the unit of length makes the hole's own part.
  auto near = withValidity("{scene_depth_m: 0.5, centre_offset_mm: 8, unit_m: 0.01}");
  ASSERT_TRUE(near) << near.error().describe();
  EXPECT_NE(jobHash(*near), jobHash(job_)) << "the check is part of the job";
  std::vector<std::string> log;
  RunOptions o = options("near");
  o.log = [&](std::string_view l) { log.emplace_back(l); };
  auto r = runJob(*near, o);
  ASSERT_TRUE(r) << r.error().describe();
  ASSERT_TRUE(r->completed);
  const nlohmann::json v = r->toJson()["validity"];
  ASSERT_TRUE(v.is_object()) << r->toJson().dump();
  EXPECT_TRUE(v["exceeds"].get<bool>());
  EXPECT_NEAR(v["rig_deg"].get<double>(), radToDeg(std::atan(0.016)), 1e-9);
  EXPECT_GT(v["curved_px"].get<double>(), 0.0);
  EXPECT_GT(v["asymptote_offset"].get<double>(), 0.0);
  EXPECT_EQ(v["frames_checked"].get<int>(), 6);
  ASSERT_EQ(v["warnings"].size(), 3u);
  EXPECT_TRUE(std::any_of(log.begin(), log.end(), [](const std::string& l) {
    return l.starts_with("validity: the image-based approximation is off by up to");
  }));
  // Strict: refused before the first frame, with the numbers.
  auto strict = withValidity("{scene_depth_m: 0.5, centre_offset_mm: 8, strict: true}");
  ASSERT_TRUE(strict);
  auto refused = runJob(*strict, options("strict"));
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("validity.strict: the job is refused"), std::string::npos)
      << refused.error().message;
  EXPECT_NE(refused.error().message.find("8 mm optical-centre offset at 0.5 m"), std::string::npos)
      << refused.error().message;
  EXPECT_FALSE(fs::exists(dir_ / "strict" / frameFileName(0, "png")));
  // Far: 8 mm at 10 km is nothing.
  auto far = withValidity("{scene_depth_m: 10000, centre_offset_mm: 8, strict: true}");
  ASSERT_TRUE(far);
  auto passed = runJob(*far, options("far"));
  ASSERT_TRUE(passed) << passed.error().describe();
  EXPECT_FALSE(passed->toJson()["validity"]["exceeds"].get<bool>());
  EXPECT_FALSE(passed->toJson()["validity"].contains("warnings"));
}

TEST_F(RunnerTest, ASlowWarpRampMixesTablesAndResumesToTheSameBytes) {
  // 24 frames from 0.3c to 0.4c: the plan builds some tables and mixes the rest; the frames it
  // mixes render like frames from their own tables, and a resumed run writes the same bytes.
  constexpr const char* kRamp = R"(version: 1
name: ramp
panorama: grid:512
render:
  metric: {kind: alcubierre, v: 0.3}
  camera: {width: 64, height: 36, fov_deg: 90}
sequence:
  frames: 24
  keyframes:
    v: [[0, 0.3], [1, 0.4]]
outputs: {exr: true}
)";
  auto job = parseJob(kRamp, "ramp.yaml", Roots{}, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  auto full = runJob(*job, options("ramp-full"));
  ASSERT_TRUE(full) << full.error().describe();
  const auto& t = full->tables;
  EXPECT_EQ(t["choice"], "interpolated") << t.dump();
  EXPECT_EQ(t["parameter"], "v");
  EXPECT_EQ(t["distinct"], 24);
  EXPECT_GT(full->tables_interpolated, 0);
  EXPECT_EQ(full->tables_interpolated, t["interpolated"].get<int>());
  EXPECT_EQ(full->tables_built, t["built"].get<int>()) << "nothing built beside the plan";
  EXPECT_LT(full->tables_built, 24);
  // A mixed frame against the same frame from its own table.
  render::FrameRenderer::Options ro;
  ro.rasterizer_threads = 1;
  auto pano = render::loadPanoramaSource("grid:512");
  ASSERT_TRUE(pano);
  auto renderer = render::FrameRenderer::create(std::move(*pano), ro);
  ASSERT_TRUE(renderer) << renderer.error().describe();
  auto plan = planJobTables(*job, dir_ / "cache");  // the same plan again, from the cache
  ASSERT_TRUE(plan && plan->sweep);
  int compared = 0;
  for (int k = 0; k < 24 && compared < 3; ++k) {
    auto f = job->frameAt(k);
    ASSERT_TRUE(f);
    render::TableReport tr;
    const double budget = render::cameraBudgetRad(f->settings.camera, f->budget_px);
    if (!plan->sweep->at(f->view.metric, f->method, budget, &tr) || !tr.interpolated) continue;
    auto mixed = render::loadImage(dir_ / "ramp-full" / frameFileName(k, "exr"));
    ASSERT_TRUE(mixed) << mixed.error().describe();
    render::FrameRenderer::FrameReport rep;
    auto own = (*renderer)->render(*f, &rep);
    ASSERT_TRUE(own) << own.error().describe();
    EXPECT_FALSE(rep.table.interpolated);
    const auto q = render::compareImages(*mixed, *own);
    std::cerr << fmt::format("[ramp] frame {} mixed against its own table: PSNR {:.1f} dB\n", k,
                             q.psnr_db);
    EXPECT_GT(q.psnr_db, 60.0) << "frame " << k;  // 95 dB here
    ++compared;
  }
  EXPECT_EQ(compared, 3);
  // Stopped after 9 frames and resumed: the same bytes.
  RunOptions o = options("ramp-part");
  int seen = 0;
  o.progress = [&](const Progress& p) {
    if (p.stage == "frames") seen = p.frames_done;
  };
  o.should_stop = [&] { return seen >= 9; };
  auto part = runJob(*job, o);
  ASSERT_TRUE(part && !part->completed);
  auto rest = runJob(*job, options("ramp-part"));
  ASSERT_TRUE(rest && rest->completed);
  EXPECT_EQ(rest->resumed_from, 9);
  expectSameOutputs(dir_ / "ramp-full", dir_ / "ramp-part", *rest);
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

/// Device faults mid-job, staged by the simulated rig's fault schedule (docs/rig.md): with
/// capture.device_wait_s the job waits them out (head parked, stage "waiting") and completes;
/// a device that does not come back in time fails the job with the shot and the cause, the
/// shots taken are kept, and once the device is back the same job resumes there. Every way, the
/// images and the stitched panorama are the bytes of a run without faults.
// SIGTERM during a stitch: the stitch ends between its stages or inside the bundle adjustment
// (a Ceres callback), the job stops resumable without a panorama, and the next run stitches.
TEST(StagedRunner, AStopEndsTheStitchBetweenItsStagesAndItResumes) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-staged-stop-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string text = test::writeCaptureJob(dir, "stop", 2, 256);
  text.replace(text.find("plan: full"), 10, "plan: region:-60:60:-20:20");
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  auto job = parseJob(text, (dir / "stop.yaml").string(), roots, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  struct Case {
    std::string name, expect;
    std::function<bool(int polls_in_stitch)> stop;
    int threads = 2;
  };
  // Polls in the stitch: after reading (1), between batches of the features (4 shots a thread:
  // none with 2 threads and these 6 shots, one with 1 thread), after the features, after the
  // matching, then per iteration of the bundle adjustment.
  const std::vector<Case> cases = {
      {"features", "stitch stopped after the features", [](int p) { return p >= 2; }},
      {"in-features", "stitch stopped in the features", [](int p) { return p >= 2; }, 1},
      {"adjust", "stitch stopped in the bundle adjustment", [](int p) { return p >= 5; }}};
  for (const Case& c : cases) {
    std::vector<std::string> log;
    bool in_stitch = false;
    int polls = 0;
    RunOptions o;
    o.out_dir = dir / c.name;
    o.threads = c.threads;
    o.log = [&](std::string_view line) {
      log.emplace_back(line);
      if (line.starts_with("stitch: ")) in_stitch = true;
    };
    o.should_stop = [&] { return in_stitch && c.stop(++polls); };
    auto stopped = runJob(*job, o);
    ASSERT_TRUE(stopped) << stopped.error().describe();
    EXPECT_FALSE(stopped->completed) << c.name;
    EXPECT_FALSE(fs::exists(dir / c.name / "panorama.exr")) << c.name;
    const std::string want = c.expect + "; it runs again at the next start";
    EXPECT_TRUE(
        std::any_of(log.begin(), log.end(),
                    [&](const std::string& l) { return l.find(want) != std::string::npos; }))
        << c.name << ": no '" << want << "'";
    RunOptions again;
    again.out_dir = dir / c.name;
    again.threads = 2;
    auto done = runJob(*job, again);
    ASSERT_TRUE(done) << done.error().describe();
    EXPECT_TRUE(done->completed);
    EXPECT_TRUE(fs::exists(dir / c.name / "panorama.exr")) << c.name;
  }
  EXPECT_TRUE(slurp(dir / "features/panorama.exr") == slurp(dir / "adjust/panorama.exr"));
  EXPECT_TRUE(slurp(dir / "features/panorama.exr") == slurp(dir / "in-features/panorama.exr"))
      << "the thread count changed the stitch";
  fs::remove_all(dir);
}

TEST(StagedRunner, DeviceFaultsAreWaitedOutOrFailAndResume) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-staged-fault-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string text = test::writeCaptureJob(dir, "fault", 2, 256);
  text.replace(text.find("plan: full"), 10, "plan: region:-60:60:-20:20");
  const std::string rig = slurp(dir / "rig.yaml");
  auto withFaults = [&](const std::string& mount_faults, const std::string& camera_faults) {
    std::string r = rig;
    auto insertAfter = [&](const std::string& key, const std::string& what) {
      const auto at = r.find(key);
      ASSERT_NE(at, std::string::npos) << key;
      const auto eol = r.find('\n', at);
      r.insert(eol + 1, what);
    };
    insertAfter("    seed:", mount_faults);
    insertAfter("    frame_interval_ms:", camera_faults);
    r.insert(0, "# faults staged by DeviceFaultsAreWaitedOutOrFailAndResume\n");
    return r;
  };
  std::ofstream(dir / "rig-flaky.yaml")
      << withFaults("    faults: [{at_move: 9, fault: unplug, for_s: 30, power_cycled: true}]\n",
                    "    faults: [{at_capture: 2, fault: unplug, for_s: 120}]\n");
  std::ofstream(dir / "rig-gone.yaml")
      << withFaults("", "    faults: [{at_capture: 3, fault: unplug}]\n");
  std::ofstream(dir / "rig-absent.yaml")
      << withFaults("    faults: [{at_move: 0, fault: unplug, for_s: 20}]\n",
                    "    faults: [{at_capture: 0, fault: unplug, for_s: 45}]\n");
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  auto jobWith = [&](const std::string& rig_file, double wait_s) {
    std::string t = text;
    t.replace(t.find("rig: rig.yaml"), 13,
              fmt::format("rig: {}\n  device_wait_s: {}", rig_file, wait_s));
    auto job = parseJob(t, (dir / "fault.yaml").string(), roots, JobLimits{});
    EXPECT_TRUE(job) << job.error().describe();
    return job;
  };
  struct Seen {
    std::vector<std::string> stages, log;
    double max_waiting_fraction = 0.0;  ///< of the whole job, while parked for a device
  };
  auto run = [&](const Job& job, const std::string& out, Seen& seen) {
    RunOptions o;
    o.out_dir = dir / out;
    o.table_cache = dir / "cache";
    o.threads = 2;
    o.progress = [&](const Progress& p) {
      if (seen.stages.empty() || seen.stages.back() != p.stage) seen.stages.push_back(p.stage);
      if (p.stage == "waiting")
        seen.max_waiting_fraction = std::max(seen.max_waiting_fraction, p.fraction);
    };
    o.log = [&](std::string_view line) { seen.log.emplace_back(line); };
    return runJob(job, o);
  };
  auto logHas = [](const Seen& seen, std::string_view what) {
    return std::any_of(seen.log.begin(), seen.log.end(),
                       [&](const std::string& l) { return l.find(what) != std::string::npos; });
  };
  auto sameBytes = [&](const std::string& a, const std::string& b) {
    EXPECT_TRUE(slurp(dir / a / "panorama.exr") == slurp(dir / b / "panorama.exr"))
        << b << "/panorama.exr differs from " << a;
    int images = 0;
    for (const auto& e : fs::directory_iterator(dir / a / "capture")) {
      if (e.path().extension() != ".png") continue;
      ++images;
      EXPECT_TRUE(slurp(e.path()) == slurp(dir / b / "capture" / e.path().filename()))
          << b << ": " << e.path().filename();
    }
    EXPECT_GE(images, 5);
  };

  auto plain = jobWith("rig.yaml", 0);
  ASSERT_TRUE(plain);
  Seen ref_seen;
  auto ref = run(*plain, "ref", ref_seen);
  ASSERT_TRUE(ref && ref->completed) << (ref ? "" : ref.error().describe());

  // Camera cable out for 120 s at its 2nd frame, controller unplugged and power cycled for 30 s
  // at its 9th move: both waited out within 600 s.
  auto flaky = jobWith("rig-flaky.yaml", 600);
  ASSERT_TRUE(flaky);
  Seen flaky_seen;
  auto waited = run(*flaky, "flaky", flaky_seen);
  ASSERT_TRUE(waited) << waited.error().describe();
  ASSERT_TRUE(waited->completed);
  EXPECT_EQ(std::count(flaky_seen.stages.begin(), flaky_seen.stages.end(), "waiting"), 2);
  EXPECT_GT(flaky_seen.max_waiting_fraction, 0.0);
  EXPECT_LT(flaky_seen.max_waiting_fraction, 0.35) << "a wait is progress within the capture";
  EXPECT_TRUE(logHas(flaky_seen, "waiting up to 600 s for the device to come back (head parked)"));
  EXPECT_TRUE(logHas(flaky_seen, "the device is back"));
  EXPECT_TRUE(logHas(flaky_seen, "2 device faults waited out"));
  EXPECT_EQ(waited->shots_captured, ref->shots_captured);
  sameBytes("ref", "flaky");

  // Neither device is plugged in when the job starts (the controller comes 20 s later, the
  // camera 45 s): one wait, from the first shot, and the same bytes.
  auto absent = jobWith("rig-absent.yaml", 600);
  ASSERT_TRUE(absent);
  Seen absent_seen;
  auto late = run(*absent, "absent", absent_seen);
  ASSERT_TRUE(late) << late.error().describe();
  ASSERT_TRUE(late->completed);
  EXPECT_EQ(std::count(absent_seen.stages.begin(), absent_seen.stages.end(), "waiting"), 1);
  EXPECT_TRUE(logHas(absent_seen, "1 device fault waited out"));
  sameBytes("ref", "absent");
  // Without a wait, the same start fails at shot 0, naming the missing device; nothing is
  // written but the empty capture set, and the job runs once the devices are there.
  auto no_wait = jobWith("rig-absent.yaml", 0);
  ASSERT_TRUE(no_wait);
  Seen no_wait_seen;
  auto no_devices = run(*no_wait, "absent-no-wait", no_wait_seen);
  ASSERT_FALSE(no_devices);
  const std::string absent_why = no_devices.error().describe();
  EXPECT_NE(absent_why.find("shot 0 (yaw"), std::string::npos) << absent_why;
  EXPECT_NE(absent_why.find("is it plugged in?"), std::string::npos) << absent_why;
  EXPECT_NE(absent_why.find("the head could not be parked"), std::string::npos) << absent_why;
  EXPECT_EQ(std::count_if(fs::directory_iterator(dir / "absent-no-wait/capture"),
                          fs::directory_iterator(),
                          [](const auto& e) { return e.path().extension() == ".png"; }),
            0);

  // The camera never comes back within 30 s: the job fails clearly, the two shots stay.
  auto gone = jobWith("rig-gone.yaml", 30);
  ASSERT_TRUE(gone);
  Seen gone_seen;
  auto failed = run(*gone, "gone", gone_seen);
  ASSERT_FALSE(failed);
  const std::string why = failed.error().describe();
  EXPECT_NE(why.find("shot 2 (yaw"), std::string::npos) << why;
  EXPECT_NE(why.find("unplugged"), std::string::npos) << why;
  EXPECT_NE(why.find("30 s waiting for the device to come back"), std::string::npos) << why;
  EXPECT_NE(why.find("keeps every shot taken; the rig is parked"), std::string::npos) << why;
  EXPECT_FALSE(logHas(gone_seen, "parking failed")) << "the mount was there to park";
  EXPECT_FALSE(fs::exists(dir / "gone/panorama.exr"));
  EXPECT_EQ(std::count_if(fs::directory_iterator(dir / "gone/capture"), fs::directory_iterator(),
                          [](const auto& e) { return e.path().extension() == ".png"; }),
            2);

  // A stop (SIGTERM, cancel) while the capture waits ends the wait: the job stops, resumable.
  auto gone_long = jobWith("rig-gone.yaml", 86400);
  ASSERT_TRUE(gone_long);
  Seen stop_seen;
  RunOptions so;
  so.out_dir = dir / "stopped";
  so.threads = 2;
  bool waiting = false;
  so.progress = [&](const Progress& p) { waiting = waiting || p.stage == "waiting"; };
  so.should_stop = [&] { return waiting; };
  auto stopped = runJob(*gone_long, so);
  ASSERT_TRUE(stopped) << stopped.error().describe();
  EXPECT_TRUE(waiting);
  EXPECT_FALSE(stopped->completed);
  EXPECT_FALSE(fs::exists(dir / "stopped/panorama.exr"));

  // The cable is back (the fault taken out of the rig config): the same job resumes at shot 2.
  std::ofstream(dir / "rig-gone.yaml", std::ios::trunc) << rig;
  Seen back_seen;
  auto resumed = run(*gone, "gone", back_seen);
  ASSERT_TRUE(resumed) << resumed.error().describe();
  ASSERT_TRUE(resumed->completed);
  EXPECT_EQ(resumed->shots_skipped, 2);
  EXPECT_EQ(resumed->shots_captured, ref->shots_captured - 2);
  sameBytes("ref", "gone");

  // The wait is bounded like every other number in a job.
  std::string huge = text;
  huge.replace(huge.find("rig: rig.yaml"), 13, "rig: rig.yaml\n  device_wait_s: 1e9");
  auto refused = parseJob(huge, "fault.yaml", roots, JobLimits{});
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().describe().find("device_wait_s"), std::string::npos)
      << refused.error().describe();
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

/// A capture planned from the render (the default plan) shoots fewer shots than the full
/// sphere, and the frames rendered from its panorama match those from a full-sphere capture of
/// the same simulated scene: every pixel finds a source (no uncaptured direction is sampled).
TEST(StagedRunner, ARenderPlannedCaptureRendersLikeAFullSphere) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-staged-plan-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string full_text = test::writeCaptureJob(dir, "full", 1, 512);
  // A forward view at 0.6c: its sources are a cone about the direction of motion.
  const auto render_at = full_text.find("render:");
  full_text = full_text.substr(0, render_at) + R"(render:
  metric: {kind: minkowski, beta: 0.6}
  camera: {width: 96, height: 54, fov_deg: 60}
outputs: {png: false, exr: true}
)";
  std::string planned_text = full_text;
  planned_text.replace(planned_text.find("  plan: full\n"), 13, "");
  planned_text.replace(planned_text.find("name: full"), 10, "name: planned");
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  auto full = parseJob(full_text, "full.yaml", roots, JobLimits{});
  ASSERT_TRUE(full) << full.error().describe();
  auto planned = parseJob(planned_text, "planned.yaml", roots, JobLimits{});
  ASSERT_TRUE(planned) << planned.error().describe();
  EXPECT_EQ(planned->capture->plan, "render") << "the default plan is the render's";
  auto run = [&](const Job& job, const std::string& out) {
    RunOptions o;
    o.out_dir = dir / out;
    o.threads = 2;
    auto r = runJob(job, o);
    EXPECT_TRUE(r) << r.error().describe();
    return r ? *r : RunResult{};
  };
  const RunResult rf = run(*full, "full");
  const RunResult rp = run(*planned, "planned");
  ASSERT_TRUE(rf.completed && rp.completed);
  EXPECT_EQ(rf.shots_captured, 48);
  EXPECT_GT(rp.shots_captured, 0);
  EXPECT_LT(rp.shots_captured, rf.shots_captured * 2 / 3) << "the plan saves a third or more";
  auto a = render::loadImage(dir / "full/frame_00000.exr");
  auto b = render::loadImage(dir / "planned/frame_00000.exr");
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->width, b->width);
  float min_alpha = 1.0f;
  for (std::size_t i = 3; i < b->rgba.size(); i += 4) min_alpha = std::min(min_alpha, b->rgba[i]);
  EXPECT_GT(min_alpha, 0.99f) << "a pixel sampled a direction the planned capture left out";
  const auto q = render::compareImages(*b, *a);
  std::cerr << fmt::format("[plan] shots {} of {}; frame PSNR {:.1f} dB, SSIM {:.4f}\n",
                           rp.shots_captured, rf.shots_captured, q.psnr_db, q.ssim);
  EXPECT_GT(q.psnr_db, 35.0);
  EXPECT_GT(q.ssim, 0.97);
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

/// A path of panoramas: `capture.stops_mm` shoots the plan at each dolly stop (the simulated
/// rail carries the head, so the room's near objects shift between stops), each stop is
/// stitched into its own panorama, and frame k renders from the stop nearest its place on the
/// path (`sequence.keyframes.dolly_mm`), pixel for pixel what a job on that stop's panorama
/// renders. A stop during the second stop's stitch resumes there: the first stop is not
/// stitched again and the outputs are the bytes of an uninterrupted run.
TEST(StagedRunner, DollyStopsStitchAPanoramaEachAndTheFramesFollowThePath) {
  const fs::path dir = testing_support::testTempDir("relcam-staged-dolly");
  std::string text = test::writeCaptureJob(dir, "dolly", 4, 256);
  {
    std::string rig = slurp(dir / "rig.yaml");
    rig.replace(rig.find("near: none"), 10, "near: room");  // near objects: parallax
    std::ofstream(dir / "rig.yaml") << rig;
  }
  auto sub = [&](const std::string& from, const std::string& to) {
    const auto at = text.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
  };
  sub("plan: full", "plan: region:-60:60:-20:20\n  stops_mm: [0, 300]");
  // Not as close as r = 5, where the hole's shadow fills the whole view.
  sub("r_obs: [[0, 10], [1, 5]]", "r_obs: [[0, 10], [1, 8]]\n    dolly_mm: [[0, 0], [1, 300]]");
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  auto job = parseJob(text, (dir / "dolly.yaml").string(), roots, JobLimits{});
  ASSERT_TRUE(job) << job.error().describe();
  ASSERT_EQ(job->capture->stops_mm.size(), 2u);
  const int per_stop = int(job->capture->plan_shots / 2);
  ASSERT_GT(per_stop, 3);

  std::vector<std::string> log;
  RunOptions o;
  o.out_dir = dir / "full";
  o.threads = 2;
  o.log = [&](std::string_view l) { log.emplace_back(l); };
  auto full = runJob(*job, o);
  ASSERT_TRUE(full) << full.error().describe();
  ASSERT_TRUE(full->completed);
  EXPECT_EQ(full->shots_captured, 2 * per_stop);
  for (const char* name : {"panorama-stop0.exr", "panorama-stop1.exr", "stitch-report-stop0.json",
                           "stitch-report-stop1.json"}) {
    EXPECT_NE(std::find(full->outputs.begin(), full->outputs.end(), name), full->outputs.end())
        << name;
    EXPECT_TRUE(fs::exists(dir / "full" / name)) << name;
  }
  EXPECT_FALSE(fs::exists(dir / "full/panorama.exr"));
  const nlohmann::json stops = full->stitch.value("stops", nlohmann::json::array());
  ASSERT_EQ(stops.size(), 2u) << full->stitch.dump();
  EXPECT_EQ(stops[0]["dolly_mm"].get<double>(), 0.0);
  EXPECT_EQ(stops[1]["dolly_mm"].get<double>(), 300.0);
  // Frames at 0, 100, 200 and 300 mm: two from each stop.
  EXPECT_EQ(stops[0]["frames"].get<int>(), 2);
  EXPECT_EQ(stops[1]["frames"].get<int>(), 2);
  EXPECT_EQ(stops[0]["shots"].get<int>(), per_stop);

  // The rail moved the head: the true optical centres of the two stops 300 mm apart along x.
  auto truth = rig::readGroundTruth(dir / "full/capture");
  ASSERT_TRUE(truth) << truth.error().describe();
  ASSERT_EQ(truth->shots.size(), std::size_t(2 * per_stop));
  const Eigen::Vector3d shift = truth->shots[std::size_t(per_stop)].pose.centre_mm -
                                truth->shots[std::size_t(per_stop) - 1].pose.centre_mm;
  EXPECT_NEAR(shift.x(), 300.0, 1.0) << shift.transpose();
  // ...so the near room looks different from the second stop.
  auto p0 = render::loadImage(dir / "full/panorama-stop0.exr");
  auto p1 = render::loadImage(dir / "full/panorama-stop1.exr");
  ASSERT_TRUE(p0 && p1);
  const auto pq = render::compareImages(*p1, *p0);
  std::cerr << fmt::format("[dolly] {} shots a stop; the stops' panoramas {:.1f} dB apart\n",
                           per_stop, pq.psnr_db);
  EXPECT_LT(pq.psnr_db, 30.0);

  // Each frame is what a job on its stop's panorama renders.
  for (int s = 0; s < 2; ++s) {
    Job on = *job;
    on.capture.reset();
    on.stitch.reset();
    on.dolly_keys.clear();
    on.panorama_path = dir / fmt::format("full/panorama-stop{}.exr", s);
    on.panorama = on.panorama_path->string();
    RunOptions so;
    so.out_dir = dir / fmt::format("stop{}", s);
    so.threads = 2;
    auto r = runJob(on, so);
    ASSERT_TRUE(r && r->completed) << (r ? "" : r.error().describe());
    for (int k = 0; k < 4; ++k) {
      auto a = render::loadImage(dir / "full" / frameFileName(k, "exr"));
      auto b = render::loadImage(so.out_dir / frameFileName(k, "exr"));
      ASSERT_TRUE(a && b);
      const bool from_this_stop = (k >= 2) == (s == 1);
      EXPECT_EQ(a->rgba == b->rgba, from_this_stop) << "frame " << k << ", stop " << s;
    }
  }

  // Stopped in the second stop's stitch, then resumed.
  log.clear();
  RunOptions p = o;
  p.out_dir = dir / "part";
  bool in_stop1 = false;
  p.log = [&](std::string_view l) {
    log.emplace_back(l);
    if (l.starts_with("stitch (stop 1, dolly 300 mm): ")) in_stop1 = true;
  };
  p.should_stop = [&] { return in_stop1; };
  auto part = runJob(*job, p);
  ASSERT_TRUE(part) << part.error().describe();
  EXPECT_FALSE(part->completed);
  EXPECT_TRUE(fs::exists(dir / "part/panorama-stop0.exr"));
  EXPECT_FALSE(fs::exists(dir / "part/panorama-stop1.exr"));
  log.clear();
  p.should_stop = {};
  p.log = [&](std::string_view l) { log.emplace_back(l); };
  auto rest = runJob(*job, p);
  ASSERT_TRUE(rest) << rest.error().describe();
  ASSERT_TRUE(rest->completed);
  EXPECT_EQ(rest->shots_captured, 0);
  EXPECT_TRUE(rest->stitched_now);
  EXPECT_FALSE(std::any_of(log.begin(), log.end(), [](const std::string& l) {
    return l.starts_with("stitch (stop 0");
  })) << "stop 0 was stitched again";
  for (const auto& name : full->outputs) {
    if (name.starts_with("stitch-report")) continue;  // they record the stitch's timings
    EXPECT_TRUE(slurp(dir / "full" / name) == slurp(dir / "part" / name)) << name << " differs";
  }
}

/// The panorama cache: a second job on the same capture set, calibration and stitch options
/// copies the first one's panorama (the same bytes) instead of stitching; other options stitch;
/// a damaged cache entry is stitched and stored again.
TEST(StagedRunner, APanoramaCacheSharesAStitchAcrossJobs) {
  const fs::path dir =
      fs::temp_directory_path() / ("relcam-staged-cache-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "sets");
  std::string text = test::writeCaptureJob(dir, "set", 2);
  Roots roots;
  roots.inputs = {dir, fs::path(RELCAM_SOURCE_DIR) / "data"};
  roots = *roots.resolved();
  text.replace(text.find("plan: full"), 10, "plan: region:-20:20:-10:10");
  auto capture = parseJob(text, "set.yaml", roots, JobLimits{});
  ASSERT_TRUE(capture) << capture.error().describe();
  RunOptions oc;
  oc.out_dir = dir / "sets/a";
  oc.threads = 2;
  ASSERT_TRUE(runJob(*capture, oc));
  auto setJob = [&](const std::string& name, const auto& width, double beta) {
    auto j = parseJob(fmt::format(R"(version: 1
name: {}
capture_set: sets/a/capture
stitch: {{calibration: calibration.yaml, width: {}}}
render:
  metric: {{kind: minkowski, beta: {}}}
  camera: {{width: 16, height: 9}}
)",
                                  name, width, beta),
                      name + ".yaml", roots, JobLimits{});
    EXPECT_TRUE(j) << j.error().describe();
    return *j;
  };
  std::vector<std::string> log;
  auto run = [&](const Job& job, const std::string& out) {
    RunOptions o;
    o.out_dir = dir / out;
    o.threads = 2;
    o.panorama_cache = dir / "panoramas";
    o.log = [&](std::string_view m) { log.emplace_back(m); };
    auto r = runJob(job, o);
    EXPECT_TRUE(r) << r.error().describe();
    return r ? *r : RunResult{};
  };
  auto cacheEntries = [&] {
    std::size_t n = 0;
    for (const auto& e : fs::directory_iterator(dir / "panoramas")) {
      n += e.path().extension() == ".exr" ? 1 : 0;
    }
    return n;
  };

  const RunResult first = run(setJob("first", 256, 0.5), "first");
  EXPECT_TRUE(first.stitched_now);
  EXPECT_FALSE(first.panorama_from_cache);
  EXPECT_EQ(cacheEntries(), 1u);
  // Another job (another render) on the same set and stitch: from the cache, the same bytes,
  // and the hit marks the entry used (its files' modification time, for relcamd's pruning).
  const auto long_ago = fs::file_time_type::clock::now() - std::chrono::hours(24);
  for (const auto& e : fs::directory_iterator(dir / "panoramas")) {
    fs::last_write_time(e.path(), long_ago);
  }
  const RunResult second = run(setJob("second", 256, 0.9), "second");
  EXPECT_FALSE(second.stitched_now);
  EXPECT_TRUE(second.panorama_from_cache);
  for (const auto& e : fs::directory_iterator(dir / "panoramas")) {
    EXPECT_GT(fs::last_write_time(e.path()), long_ago + std::chrono::hours(23)) << e.path();
  }
  EXPECT_TRUE(second.toJson()["stitch"]["from_cache"].get<bool>());
  EXPECT_TRUE(slurp(dir / "first/panorama.exr") == slurp(dir / "second/panorama.exr"));
  EXPECT_EQ(nlohmann::json::parse(slurp(dir / "second/stitch-report.json")),
            nlohmann::json::parse(slurp(dir / "first/stitch-report.json")));
  EXPECT_EQ(second.stitch, first.stitch);
  EXPECT_TRUE(std::any_of(log.begin(), log.end(), [](const std::string& m) {
    return m.starts_with("stitch: the panorama cache has it");
  }));
  EXPECT_EQ(first.toJson()["stitch"]["panorama_width"]["choice"], "job");
  // Another width is another panorama.
  const RunResult wider = run(setJob("wider", 320, 0.5), "wider");
  EXPECT_TRUE(wider.stitched_now);
  EXPECT_EQ(cacheEntries(), 2u);
  // The width the frames need (more than the planner's least, 256, less than the lens
  // resolves): stitched at it, settled before the keys, so the same job again is a cache hit.
  {
    const std::string frames_text = fmt::format(R"(version: 1
name: frames
capture_set: sets/a/capture
stitch: {{calibration: calibration.yaml, width: render}}
render:
  metric: {{kind: minkowski, beta: 0.5}}
  camera: {{width: 48, height: 27, fov_deg: 30}}
)");
    auto job = parseJob(frames_text, "frames.yaml", roots, JobLimits{});
    ASSERT_TRUE(job) << job.error().describe();
    render::VisibilityOptions vo;
    vo.mask_width = 360;
    auto vis = render::computeVisibility({*job->frameAt(0)}, vo);
    ASSERT_TRUE(vis);
    const int rec = vis->recommended_width;
    const RunResult frames = run(*job, "frames");
    const nlohmann::json w = frames.toJson()["stitch"]["panorama_width"];
    ASSERT_TRUE(w.is_object()) << frames.toJson().dump();
    EXPECT_EQ(w["choice"], "render") << w.dump();
    EXPECT_GT(rec, 256) << w.dump();
    EXPECT_LT(rec, w["lens_width"].get<int>()) << w.dump();
    EXPECT_EQ(w["recommended_width"], rec);
    EXPECT_EQ(w["width"], rec);
    EXPECT_EQ(frames.stitch["width"], rec) << "the panorama stitched is not the width reported";
    EXPECT_TRUE(frames.stitched_now);
    const RunResult again = run(*job, "frames-again");
    EXPECT_TRUE(again.panorama_from_cache);
    EXPECT_TRUE(slurp(dir / "frames-again/panorama.exr") == slurp(dir / "frames/panorama.exr"));
    // A narrow view needs more than the lens resolves: stitched at the lens' width, and said.
    std::string narrow = fmt::format(R"(version: 1
name: narrow
capture_set: sets/a/capture
stitch: {{calibration: calibration.yaml}}
render:
  metric: {{kind: minkowski, beta: 0.5}}
  camera: {{width: 32, height: 18, fov_deg: 4}}
)");
    auto nj = parseJob(narrow, "narrow.yaml", roots, JobLimits{});
    ASSERT_TRUE(nj) << nj.error().describe();
    log.clear();
    const RunResult nr = run(*nj, "narrow");
    const nlohmann::json n = nr.toJson()["stitch"]["panorama_width"];
    ASSERT_TRUE(n.is_object()) << nr.toJson().dump();
    EXPECT_EQ(nr.stitch["width"], n["width"]);
    EXPECT_EQ(n["choice"], "lens") << n.dump();
    EXPECT_EQ(n["width"], n["lens_width"]);
    EXPECT_EQ(n["width"].get<int>() % 64, 0) << "not the width the stitch's pyramid makes";
    EXPECT_GT(n["recommended_width"].get<int>(), n["lens_width"].get<int>());
    EXPECT_NE(n["reason"].get<std::string>().find("more than the lens resolves"),
              std::string::npos);
    EXPECT_TRUE(std::any_of(log.begin(), log.end(), [&](const std::string& m) {
      return m.starts_with(fmt::format("stitch: panorama {} x ", n["width"].get<int>()));
    }));
  }
  // A damaged entry (one byte changed) is not used: stitched again, stored again, and the
  // panorama is the first run's bytes.
  fs::path entry;
  for (const auto& e : fs::directory_iterator(dir / "panoramas")) {
    if (e.path().extension() == ".exr" && slurp(e.path()) == slurp(dir / "first/panorama.exr")) {
      entry = e.path();
    }
  }
  ASSERT_FALSE(entry.empty());
  {
    std::fstream f(entry, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(std::streamoff(fs::file_size(entry) / 2));
    f.put('\x5a');
  }
  log.clear();
  const RunResult third = run(setJob("third", 256, 0.5), "third");
  EXPECT_TRUE(third.stitched_now);
  EXPECT_FALSE(third.panorama_from_cache);
  EXPECT_TRUE(std::any_of(log.begin(), log.end(), [](const std::string& m) {
    return m.find("is missing or damaged: stitching again") != std::string::npos;
  }));
  EXPECT_TRUE(slurp(dir / "third/panorama.exr") == slurp(dir / "first/panorama.exr"));
  EXPECT_TRUE(slurp(entry) == slurp(dir / "first/panorama.exr"))
      << "the entry was not stored again";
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
