#pragma once
// A test's scratch directory under the system's temporary directory, named after the test and
// the process: removed when the test passes, kept for inspection when it fails (the path is
// printed then). Any test target built with relcam_add_test can include "support/temp_dir.h".
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace relcam::testing_support {

/// Removes the directories handed out during a test when it ends, unless it failed.
class TempDirCleaner : public ::testing::EmptyTestEventListener {
 public:
  static TempDirCleaner& instance() {
    // Owned by gtest's listener list once appended (it deletes it at exit).
    static TempDirCleaner* cleaner = [] {
      auto* c = new TempDirCleaner;
      ::testing::UnitTest::GetInstance()->listeners().Append(c);
      return c;
    }();
    return *cleaner;
  }
  void add(const std::filesystem::path& p) { dirs_.push_back(p); }
  void OnTestEnd(const ::testing::TestInfo& info) override {
    for (const auto& d : dirs_) {
      if (info.result()->Failed()) {
        std::fprintf(stderr, "kept for inspection: %s\n", d.c_str());
      } else {
        std::error_code ec;
        std::filesystem::remove_all(d, ec);
      }
    }
    dirs_.clear();
  }

 private:
  std::vector<std::filesystem::path> dirs_;
};

/// A fresh, empty directory `prefix-PID-TEST` (created), removed when the test passes.
inline std::filesystem::path testTempDir(const std::string& prefix) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "";
  const auto d = std::filesystem::temp_directory_path() /
                 (prefix + "-" + std::to_string(::getpid()) + "-" + name);
  std::error_code ec;
  std::filesystem::remove_all(d, ec);
  std::filesystem::create_directories(d, ec);
  if (info) TempDirCleaner::instance().add(d);
  return d;
}

/// Registers a directory made some other way for the same clean-up.
inline void removeWhenPassed(const std::filesystem::path& d) {
  if (::testing::UnitTest::GetInstance()->current_test_info()) TempDirCleaner::instance().add(d);
}

}  // namespace relcam::testing_support
