// relcam cluster: the Slurm seam with a fake that answers like Slurm's clients (submission,
// dependencies, undo on failure, states from scontrol), the stages in process (tasks skip
// frames on disk, finish checks every frame), and a real one-node Slurm cluster started by
// scripts/slurm-local.sh: a 120-frame job in 6 array tasks, one task SIGKILLed mid-range, the
// movie completes and every frame is byte-identical to a local run.
#include "relcam/daemon/cluster.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "relcam/common/process.h"
#include "test_util.h"

namespace fs = std::filesystem;
namespace cl = relcam::daemon::cluster;
using Clock = std::chrono::steady_clock;
using nlohmann::json;
using relcam::ProgramOutput;
using relcam::test::slurp;

namespace {

fs::path freshDir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / fmt::format("relcam-cluster-{}-{}", name, getpid());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string smallJob(const std::string& name, int frames, int width, const std::string& filter) {
  return fmt::format(
      "version: 1\nname: {}\npanorama: grid:512\nrender:\n"
      "  metric: {{kind: schwarzschild, r_obs: 20}}\n  axis: {{yaw: 180, pitch: 0}}\n"
      "  camera: {{width: {}, height: {}, fov_deg: 90}}\n  filter: {}\n"
      "sequence:\n  frames: {}\n  keyframes:\n    r_obs: [[0, 20], [1, 4]]\n"
      "    yaw: [[0, 0], [1, 30]]\noutputs: {{png: true, exr: true, movie: true}}\n",
      name, width, width * 9 / 16, filter, frames);
}

/// Answers sbatch, scontrol, sacct and scancel as Slurm 22.05 does, without a cluster.
struct FakeSlurm {
  std::vector<std::vector<std::string>> calls;
  int next_id = 100;
  int fail_sbatch_at = -1;  ///< the n-th sbatch call (0-based) fails
  int sbatch_calls = 0;
  std::map<std::string, std::string> scontrol;  ///< job id -> `scontrol -o show job` lines

  cl::Runner runner() {
    return [this](const std::vector<std::string>& argv) -> relcam::Expected<ProgramOutput> {
      calls.push_back(argv);
      ProgramOutput o;
      if (argv[0] == "sbatch") {
        if (sbatch_calls++ == fail_sbatch_at) {
          o.status = 1;
          o.err = "sbatch: error: Batch job submission failed: Invalid partition name specified\n";
          return o;
        }
        o.out = fmt::format("{}\n", next_id++);
      } else if (argv[0] == "sacct") {
        o.status = 1;
        o.err = "Slurm accounting storage is disabled\n";
      } else if (argv[0] == "scontrol") {
        auto it = scontrol.find(argv.back());
        if (it == scontrol.end()) {
          o.status = 1;
          o.err = "slurm_load_jobs error: Invalid job id specified\n";
        } else {
          o.out = it->second;
        }
      }
      return o;
    };
  }
  [[nodiscard]] std::vector<std::vector<std::string>> callsOf(const std::string& prog) const {
    std::vector<std::vector<std::string>> r;
    for (const auto& c : calls) {
      if (c[0] == prog) r.push_back(c);
    }
    return r;
  }
};

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

class ClusterSeam : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = freshDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::ofstream(dir_ / "job.yaml") << smallJob("seam", 50, 64, "bilinear");
    opts_.job_file = dir_ / "job.yaml";
    opts_.roots = {dir_};
    opts_.out_dir = dir_ / "out";
    opts_.frames_per_task = 20;
    opts_.relcam = fs::path(RELCAM_BINARY_DIR) / "relcam";
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  cl::SubmitOptions opts_;
};

TEST_F(ClusterSeam, SubmitsThreeJobsWithDependencies) {
  FakeSlurm slurm;
  opts_.partition = "render";
  auto st = cl::submit(opts_, slurm.runner());
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_EQ(st->tasks, 3);  // 50 frames in tasks of 20
  EXPECT_EQ(st->taskRange(0), std::make_pair(0, 20));
  EXPECT_EQ(st->taskRange(2), std::make_pair(40, 50));
  const auto sb = slurm.callsOf("sbatch");
  ASSERT_EQ(sb.size(), 3u);
  EXPECT_EQ(st->prepare_id, "100");
  EXPECT_EQ(st->render_id, "101");
  EXPECT_EQ(st->finish_id, "102");
  EXPECT_TRUE(contains(sb[1], "--array=0-2"));
  EXPECT_TRUE(contains(sb[1], "--dependency=afterok:100"));
  EXPECT_TRUE(contains(sb[1], "--kill-on-invalid-dep=yes"));
  EXPECT_TRUE(contains(sb[2], "--dependency=afterok:101"));
  const fs::path cdir = cl::clusterDir(opts_.out_dir);
  const std::string render = slurp(cdir / "render.sbatch");
  EXPECT_NE(render.find("#SBATCH --partition=render"), std::string::npos);
  EXPECT_NE(render.find("#SBATCH --requeue"), std::string::npos);
  EXPECT_NE(render.find("cluster task"), std::string::npos);
  EXPECT_NE(render.find("-ge 3 ]"), std::string::npos);  // three attempts by default
  EXPECT_NE(slurp(cdir / "prepare.sbatch").find("cluster prepare"), std::string::npos);
  EXPECT_NE(slurp(cdir / "finish.sbatch").find("cluster finish"), std::string::npos);
  auto back = cl::loadState(opts_.out_dir);
  ASSERT_TRUE(back) << back.error().describe();
  EXPECT_EQ(back->render_id, "101");
  EXPECT_EQ(back->frames, 50);
}

TEST_F(ClusterSeam, FailedSubmissionCancelsWhatWasSubmitted) {
  FakeSlurm slurm;
  slurm.fail_sbatch_at = 1;
  auto st = cl::submit(opts_, slurm.runner());
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("Invalid partition name"), std::string::npos)
      << st.error().message;
  const auto sc = slurm.callsOf("scancel");
  ASSERT_EQ(sc.size(), 1u);
  EXPECT_TRUE(contains(sc[0], "100"));
  EXPECT_FALSE(fs::exists(cl::clusterDir(opts_.out_dir) / "cluster.json"));
}

TEST_F(ClusterSeam, BadArgumentsAndJobsAreRefused) {
  FakeSlurm slurm;
  opts_.frames_per_task = 0;
  EXPECT_FALSE(cl::submit(opts_, slurm.runner()));
  opts_.frames_per_task = 20;
  std::ofstream(dir_ / "job.yaml") << "version: 1\nname: x\nrender: {metric: {kind: nonsense}}\n";
  auto st = cl::submit(opts_, slurm.runner());
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("job.yaml:"), std::string::npos) << st.error().message;
  EXPECT_TRUE(slurm.callsOf("sbatch").empty());
  // A job that captures and stitches is refused with what to do instead: the rig and the
  // stitch do not split into frame tasks.
  std::ofstream(dir_ / "job.yaml", std::ios::trunc)
      << relcam::test::writeCaptureJob(dir_, "staged", 4, 256);
  opts_.roots = {dir_, fs::path(RELCAM_SOURCE_DIR) / "data"};
  auto staged = cl::submit(opts_, slurm.runner());
  ASSERT_FALSE(staged);
  EXPECT_EQ(staged.error().code, relcam::ErrorCode::kUnsupported);
  EXPECT_NE(staged.error().message.find("this job captures and stitches"), std::string::npos)
      << staged.error().message;
  EXPECT_NE(staged.error().message.find("OUT/panorama.exr"), std::string::npos);
  EXPECT_TRUE(slurm.callsOf("sbatch").empty());
  EXPECT_FALSE(fs::exists(dir_ / "out"));
}

TEST_F(ClusterSeam, PhasesFromScontrol) {
  FakeSlurm slurm;
  auto st = cl::submit(opts_, slurm.runner());
  ASSERT_TRUE(st);
  auto phase = [&] {
    auto s = cl::status(opts_.out_dir, slurm.runner());
    EXPECT_TRUE(s) << s.error().describe();
    return s ? s->phase : std::string("error");
  };
  slurm.scontrol["100"] = "JobId=100 JobName=relcam-prepare-seam JobState=RUNNING Reason=None\n";
  slurm.scontrol["101"] =
      "JobId=101 ArrayJobId=101 ArrayTaskId=0-2 JobState=PENDING Reason=Dependency\n";
  slurm.scontrol["102"] = "JobId=102 JobState=PENDING Reason=Dependency\n";
  EXPECT_EQ(phase(), "preparing");
  // The same submission cannot be submitted twice while it runs.
  auto again = cl::submit(opts_, slurm.runner());
  ASSERT_FALSE(again);
  EXPECT_NE(again.error().message.find("cluster cancel"), std::string::npos);

  slurm.scontrol["100"] = "JobId=100 JobState=COMPLETED Reason=None\n";
  slurm.scontrol["101"] =
      "JobId=102 ArrayJobId=101 ArrayTaskId=0 JobState=RUNNING Reason=None\n"
      "JobId=101 ArrayJobId=101 ArrayTaskId=1-2 JobState=PENDING Reason=Resources\n";
  EXPECT_EQ(phase(), "rendering");
  auto s = cl::status(opts_.out_dir, slurm.runner());
  ASSERT_TRUE(s);
  EXPECT_EQ(s->accounting, "scontrol");
  ASSERT_EQ(s->tasks.size(), 3u);
  EXPECT_EQ(s->tasks[0].slurm, "RUNNING");
  EXPECT_EQ(s->tasks[2].slurm, "PENDING");

  // A task that failed all its attempts: the finish job's dependency can never be met, and
  // Slurm cancels it; the phase says failed, not cancelled.
  slurm.scontrol["101"] =
      "JobId=102 ArrayJobId=101 ArrayTaskId=0 JobState=COMPLETED Reason=None\n"
      "JobId=103 ArrayJobId=101 ArrayTaskId=1 JobState=FAILED Reason=NonZeroExitCode\n"
      "JobId=104 ArrayJobId=101 ArrayTaskId=2 JobState=COMPLETED Reason=None\n";
  slurm.scontrol["102"] = "JobId=102 JobState=CANCELLED Reason=DependencyNeverSatisfied\n";
  EXPECT_EQ(phase(), "failed");
  // Once it ended, the directory may be submitted again (only missing frames get rendered).
  EXPECT_TRUE(cl::submit(opts_, slurm.runner()));
}

TEST_F(ClusterSeam, StagesInProcess) {
  std::ofstream(dir_ / "job.yaml") << smallJob("stages", 10, 64, "bilinear");
  opts_.frames_per_task = 4;
  FakeSlurm slurm;
  auto st = cl::submit(opts_, slurm.runner());
  ASSERT_TRUE(st) << st.error().describe();
  ASSERT_EQ(st->tasks, 3);
  auto prep = cl::prepare(opts_.out_dir, {});
  ASSERT_TRUE(prep) << prep.error().describe();
  EXPECT_EQ(prep->tables, 10);  // r_obs changes every frame
  EXPECT_EQ(prep->built, 10);
  for (int i = 0; i < 3; ++i) {
    auto r = cl::runTask(opts_.out_dir, i, 1, {});
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_EQ(r->rendered, st->taskRange(i).second - st->taskRange(i).first);
    EXPECT_EQ(r->tables_built, 0) << "tables come from the preparation";
  }
  EXPECT_FALSE(cl::runTask(opts_.out_dir, 3, 1, {}));  // no such task
  // A missing frame: finish names it; the task run again renders only that frame.
  fs::remove(opts_.out_dir / "frame_00005.exr");
  auto bad = cl::finish(opts_.out_dir, {});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("frame_00005.exr"), std::string::npos) << bad.error().message;
  // A frame file that is not an image of the job's size is named too.
  const std::string good = slurp(opts_.out_dir / "frame_00002.png");
  std::ofstream(opts_.out_dir / "frame_00002.png") << "not a PNG";
  auto garbled = cl::finish(opts_.out_dir, {});
  ASSERT_FALSE(garbled);
  EXPECT_NE(garbled.error().message.find("frame_00002.png"), std::string::npos)
      << garbled.error().message;
  std::ofstream(opts_.out_dir / "frame_00002.png", std::ios::binary) << good;
  auto again = cl::runTask(opts_.out_dir, 1, 2, {});
  ASSERT_TRUE(again) << again.error().describe();
  EXPECT_EQ(again->rendered, 1);
  EXPECT_EQ(again->skipped, 3);
  auto tj = json::parse(slurp(cl::clusterDir(opts_.out_dir) / "tasks/1.json"));
  EXPECT_EQ(tj["attempt"], 2);
  EXPECT_EQ(tj["state"], "done");
  auto done = cl::finish(opts_.out_dir, {});
  ASSERT_TRUE(done) << done.error().describe();
  EXPECT_TRUE(fs::file_size(opts_.out_dir / "movie.mp4") > 0);
  EXPECT_EQ(json::parse(slurp(opts_.out_dir / "result.json"))["status"], "done");
  // The job file changed after submission: the stages refuse it.
  std::ofstream(dir_ / "job.yaml") << smallJob("stages", 11, 64, "bilinear");
  auto changed = cl::runTask(opts_.out_dir, 0, 1, {});
  ASSERT_FALSE(changed);
  EXPECT_EQ(changed.error().code, relcam::ErrorCode::kCorrupt);
  EXPECT_NE(changed.error().message.find("has changed"), std::string::npos);
}

// ---- a real one-node Slurm cluster -------------------------------------------------------

class SlurmCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = freshDir("slurm");
    auto r = relcam::runProgramCapture(
        {fs::path(RELCAM_SOURCE_DIR) / "scripts/slurm-local.sh", "start", dir_ / "slurm"});
    if (!r) {
      skip_ = r.error().describe();
    } else if (r->status == 77) {
      skip_ = r->err;  // not root, or Slurm not installed: the script says which
    } else if (r->status != 0) {
      start_error_ = r->err + r->out;
    } else {
      setenv("SLURM_CONF", (dir_ / "slurm/slurm.conf").c_str(), 1);
    }
  }
  static void TearDownTestSuite() {
    (void)relcam::runProgramCapture(
        {fs::path(RELCAM_SOURCE_DIR) / "scripts/slurm-local.sh", "stop", dir_ / "slurm"});
    if (!::testing::Test::HasFailure()) fs::remove_all(dir_);
  }
  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << "no Slurm cluster here: " << skip_;
    ASSERT_TRUE(start_error_.empty()) << "the one-node cluster did not start: " << start_error_;
  }
  static inline fs::path dir_;
  static inline std::string skip_, start_error_;
};

relcam::Expected<ProgramOutput> relcam_(std::vector<std::string> args) {
  args.insert(args.begin(), fs::path(RELCAM_BINARY_DIR) / "relcam");
  return relcam::runProgramCapture(args);
}

TEST_F(SlurmCluster, KilledTaskCostsOnlyItsFramesAndTheMovieMatchesALocalRun) {
  const fs::path job = dir_ / "flight.yaml";
  std::ofstream(job) << smallJob("flight", 120, 320, "ss2");
  const fs::path local = dir_ / "local", out = dir_ / "cluster";
  auto lr = relcam_({"run", job, "--out", local, "--cache", dir_ / "cache", "--quiet"});
  ASSERT_TRUE(lr);
  ASSERT_EQ(lr->status, 0) << lr->err;

  const auto t0 = Clock::now();
  auto sub = relcam_({"cluster", "submit", job, "--out", out, "--frames-per-task", "20"});
  ASSERT_TRUE(sub);
  ASSERT_EQ(sub->status, 0) << sub->err;

  // Kill task 2's relcam process once it has written some, not all, of its 20 frames.
  const fs::path progress = cl::clusterDir(out) / "tasks/2.json";
  int killed_pid = 0, killed_at = -1;
  while (killed_pid == 0 && std::chrono::duration<double>(Clock::now() - t0).count() < 240.0) {
    auto j = json::parse(slurp(progress), nullptr, false);
    if (!j.is_discarded() && j.value("state", "") == "running" && j.value("attempt", 0) == 1 &&
        j.value("frames_done", 0) >= 2) {
      ASSERT_LT(j.value("frames_done", 0), 20) << "task 2 ended before the test could kill it";
      killed_pid = j.value("pid", 0);
      killed_at = j.value("frames_done", 0);
      ASSERT_GT(killed_pid, 1);
      ASSERT_EQ(::kill(killed_pid, SIGKILL), 0);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_GT(killed_pid, 0) << "task 2 never reported progress";

  auto wait = relcam_(
      {"cluster", "status", out, "--wait", "--json", "--interval", "0.5", "--timeout", "400"});
  ASSERT_TRUE(wait);
  ASSERT_EQ(wait->status, 0) << wait->err << wait->out
                             << slurp(cl::clusterDir(out) /
                                      ("logs/finish-" + cl::loadState(out)->finish_id + ".log"));
  const auto s = json::parse(wait->out);
  EXPECT_EQ(s["phase"], "done");
  EXPECT_EQ(s["frames_done"], 120);
  EXPECT_EQ(s["accounting"], "scontrol");
  ASSERT_EQ(s["tasks"].size(), 6u);
  for (const auto& t : s["tasks"]) {
    EXPECT_EQ(t["slurm"], "COMPLETED") << t.dump();
    EXPECT_EQ(t["frames_done"], 20);
  }
  // Task 2 was retried once and rendered only what the killed attempt had not written.
  auto t2 = json::parse(slurp(progress));
  EXPECT_EQ(t2["attempt"], 2);
  EXPECT_LE(t2["rendered"].get<int>(), 20 - killed_at);
  EXPECT_GE(t2["rendered"].get<int>(), 1);

  EXPECT_GT(fs::file_size(out / "movie.mp4"), 1000u);
  int compared = 0;
  for (int k = 0; k < 120; ++k) {
    for (const char* ext : {"png", "exr"}) {
      const std::string name = relcam::daemon::frameFileName(k, ext);
      const std::string a = slurp(local / name), b = slurp(out / name);
      ASSERT_FALSE(a.empty()) << name;
      ASSERT_EQ(a == b, true) << name << " differs from the local run";
      ++compared;
    }
  }
  EXPECT_EQ(compared, 240);
  // No temporaries left behind by the killed attempt.
  for (const auto& e : fs::directory_iterator(out)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  }
  fmt::print("cluster: 120 frames in 6 tasks, task 2 killed at frame {} of 20, {:.1f} s\n",
             killed_at, std::chrono::duration<double>(Clock::now() - t0).count());
}

TEST_F(SlurmCluster, CancelStopsTheJobAndKeepsFrames) {
  const fs::path job = dir_ / "long.yaml";
  std::ofstream(job) << smallJob("long", 200, 320, "ss2");
  const fs::path out = dir_ / "cancelled";
  auto sub = relcam_({"cluster", "submit", job, "--out", out, "--frames-per-task", "100"});
  ASSERT_TRUE(sub);
  ASSERT_EQ(sub->status, 0) << sub->err;
  const auto t0 = Clock::now();
  while (std::chrono::duration<double>(Clock::now() - t0).count() < 120.0 &&
         !fs::exists(out / "frame_00001.png")) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(fs::exists(out / "frame_00001.png"));
  auto c = relcam_({"cluster", "cancel", out});
  ASSERT_TRUE(c);
  ASSERT_EQ(c->status, 0) << c->err;
  auto wait = relcam_(
      {"cluster", "status", out, "--wait", "--json", "--interval", "0.3", "--timeout", "60"});
  ASSERT_TRUE(wait);
  EXPECT_EQ(wait->status, 1);
  EXPECT_EQ(json::parse(wait->out)["phase"], "cancelled") << wait->out;
  EXPECT_TRUE(fs::exists(out / "frame_00000.png"));
  EXPECT_FALSE(fs::exists(out / "movie.mp4"));
}

TEST_F(SlurmCluster, RelcamdHandsTheRenderStageToSlurm) {
  const fs::path d = dir_ / "relcamd";
  fs::create_directories(d / "in");
  std::ofstream(d / "relcamd.yaml") << fmt::format(
      "state_dir: {}\ninput_roots: [{}]\nthreads: 1\n"
      "cluster: {{frames_per_task: 8, poll_s: 0.3}}\n",
      (d / "state").string(), (d / "in").string());
  std::ofstream(d / "in/daemon-job.yaml") << smallJob("daemon-job", 24, 128, "bilinear");
  std::vector<std::string> argv = {fs::path(RELCAM_BINARY_DIR) / "relcamd", "--config",
                                   d / "relcamd.yaml"};
  std::vector<char*> cargv;
  for (auto& a : argv) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    execv(cargv[0], cargv.data());
    _exit(127);
  }
  ASSERT_GT(pid, 0);
  struct Reap {
    pid_t pid;
    ~Reap() {
      ::kill(pid, SIGTERM);
      int st = 0;
      waitpid(pid, &st, 0);
    }
  } reap{pid};
  const auto t0 = Clock::now();
  while (!fs::exists(d / "state/spool/new") &&
         std::chrono::duration<double>(Clock::now() - t0).count() < 30) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  auto sub = relcam_({"submit", "--config", d / "relcamd.yaml", d / "in/daemon-job.yaml"});
  ASSERT_TRUE(sub);
  ASSERT_EQ(sub->status, 0) << sub->err;
  auto wait = relcam_(
      {"status", "--config", d / "relcamd.yaml", "--wait", "--timeout", "300", "daemon-job"});
  ASSERT_TRUE(wait);
  ASSERT_EQ(wait->status, 0) << wait->out << wait->err;
  fs::path out;
  for (const auto& e : fs::directory_iterator(d / "state/output")) out = e.path();
  ASSERT_FALSE(out.empty());
  auto st = cl::status(out, cl::systemRunner());
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_EQ(st->phase, "done");
  EXPECT_EQ(st->tasks.size(), 3u);  // 24 frames in tasks of 8: it went through Slurm
  for (const auto& t : st->tasks) EXPECT_EQ(t.slurm, "COMPLETED");
  EXPECT_GT(fs::file_size(out / "movie.mp4"), 100u);
  EXPECT_TRUE(fs::exists(out / relcam::daemon::frameFileName(23, "exr")));
}

}  // namespace
