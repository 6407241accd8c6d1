// Job files: the examples parse, and every case of the hostile corpus gets a clear error that
// names file:line:column and the field.
#include "relcam/daemon/job.h"

#include <gtest/gtest.h>

#include <cctype>
#include <filesystem>
#include <fstream>

#include "bad_jobs.h"
#include "relcam/daemon/paths.h"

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
  r.inputs = {fs::path(RELCAM_SOURCE_DIR) / "data"};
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
