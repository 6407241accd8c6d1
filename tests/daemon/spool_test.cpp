// The Maildir spool: submit is atomic, claims are exclusive, results land beside the job.
#include "relcam/daemon/spool.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

namespace fs = std::filesystem;
using namespace relcam;
using namespace relcam::daemon;

namespace {

class SpoolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("relcam-spool-test-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(SpoolTest, OpenWithoutCreateExplainsAMissingSpool) {
  auto s = Spool::open(dir_, false);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("is relcamd set up"), std::string::npos);
  EXPECT_TRUE(Spool::open(dir_, true));
  EXPECT_TRUE(Spool::open(dir_, false));
}

TEST_F(SpoolTest, SubmitClaimFinish) {
  auto s = *Spool::open(dir_, true);
  auto a = s.submit("version: 1\n", "first");
  std::this_thread::sleep_for(std::chrono::milliseconds(2));
  auto b = s.submit("version: 1\n", "second");
  ASSERT_TRUE(a && b);
  EXPECT_LT(*a, *b);  // ids sort by submission time
  EXPECT_TRUE(a->ends_with("-first"));
  EXPECT_TRUE(fs::is_empty(dir_ / "spool/tmp"));
  EXPECT_EQ(s.ids(JobPlace::kNew), (std::vector<std::string>{*a, *b}));

  ASSERT_TRUE(s.claim(*a));
  auto again = s.claim(*a);  // a second claimant loses
  ASSERT_FALSE(again);
  EXPECT_EQ(again.error().sys_errno, ENOENT);
  EXPECT_EQ(s.ids(JobPlace::kCur), std::vector<std::string>{*a});

  ASSERT_TRUE(s.finish(*a, JobPlace::kCur, true, {{"status", "done"}}));
  EXPECT_TRUE(s.ids(JobPlace::kCur).empty());
  const SpoolEntry done{*a, JobPlace::kDone};
  EXPECT_TRUE(fs::exists(s.jobFile(done)));
  auto result = readState(s.resultFile(done));
  ASSERT_TRUE(result);
  EXPECT_EQ((*result)["status"], "done");

  // Lookup by id, unique prefix and name.
  EXPECT_EQ(s.find(*b)->place, JobPlace::kNew);
  EXPECT_EQ(s.find("second")->id, *b);
  EXPECT_EQ(s.find(b->substr(0, b->size() - 3))->id, *b);
  EXPECT_FALSE(s.find("2"));  // both ids start with the year: ambiguous
  EXPECT_FALSE(s.find("nothing"));
}

TEST_F(SpoolTest, CancelRequests) {
  auto s = *Spool::open(dir_, true);
  auto a = *s.submit("version: 1\n", "x");
  ASSERT_TRUE(s.requestCancel(a));
  EXPECT_EQ(s.cancelRequests(), std::vector<std::string>{a});
  s.clearCancel(a);
  EXPECT_TRUE(s.cancelRequests().empty());
}

TEST_F(SpoolTest, StaleTemporariesAreCleaned) {
  auto s = *Spool::open(dir_, true);
  std::ofstream(dir_ / "spool/tmp/dead-writer.yaml") << "ver";
  s.cleanTmp(3600);
  EXPECT_TRUE(fs::exists(dir_ / "spool/tmp/dead-writer.yaml"));
  s.cleanTmp(-1);
  EXPECT_FALSE(fs::exists(dir_ / "spool/tmp/dead-writer.yaml"));
}

}  // namespace
