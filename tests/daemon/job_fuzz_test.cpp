// Seeded mutation fuzzing of the job parser (runs under ASan + UBSan in CI's second job): byte
// flips, YAML punctuation, deleted, duplicated and spliced ranges of the example jobs. Every
// mutant parses or fails with an error naming the file; none crashes, hangs or leaks.
// RELCAM_FUZZ_ITERATIONS overrides the count (default 20000).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "bad_jobs.h"
#include "relcam/daemon/job.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace relcam;
using namespace relcam::daemon;

namespace {

using relcam::test::slurp;

TEST(JobFuzz, MutatedJobsParseOrFailCleanly) {
  Roots r;
  r.inputs = {fs::path(RELCAM_SOURCE_DIR) / "data"};
  r = *r.resolved();
  std::vector<std::string> seeds = {test::goodJobText()};
  for (const auto& e : fs::directory_iterator(fs::path(RELCAM_SOURCE_DIR) / "config/jobs")) {
    seeds.push_back(slurp(e.path()));
  }
  int iterations = 20000;
  if (const char* env = std::getenv("RELCAM_FUZZ_ITERATIONS")) iterations = std::atoi(env);
  std::mt19937_64 rng(0x5eed);
  const std::string punct = ":-[]{},#&*!|>'\"%@`?\n\t .0123456789e+~";
  int accepted = 0, rejected = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < iterations; ++i) {
    std::string s = seeds[rng() % seeds.size()];
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits && !s.empty(); ++e) {
      const std::size_t at = rng() % s.size();
      switch (rng() % 6) {
        case 0: s[at] = char(rng() % 256); break;
        case 1: s.insert(s.begin() + std::ptrdiff_t(at), punct[rng() % punct.size()]); break;
        case 2: s.erase(at, 1 + rng() % 16); break;
        case 3: {
          const std::size_t len = std::min<std::size_t>(1 + rng() % 64, s.size() - at);
          s.insert(at, s.substr(at, len));
          break;
        }
        case 4: {
          const std::string& o = seeds[rng() % seeds.size()];
          const std::size_t from = rng() % o.size();
          s.insert(at, o.substr(from, 1 + rng() % 80));
          break;
        }
        default: s[at] = punct[rng() % punct.size()]; break;
      }
    }
    auto job = parseJob(s, "mutant.yaml", r, JobLimits{});
    if (job) {
      ++accepted;
      EXPECT_FALSE(jobHash(*job).empty());
      EXPECT_TRUE(job->frameAt(job->frames - 1)) << s;
    } else {
      ++rejected;
      ASSERT_NE(job.error().message.find("mutant.yaml"), std::string::npos)
          << job.error().message << "\n"
          << s;
    }
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cerr << "[fuzz] " << iterations << " mutants: " << accepted << " accepted, " << rejected
            << " rejected, " << s * 1e6 / iterations << " us each\n";
  EXPECT_GT(rejected, iterations / 2);
  EXPECT_GT(accepted, 0);
}

}  // namespace
