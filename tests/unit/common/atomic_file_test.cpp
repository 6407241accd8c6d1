#include "relcam/common/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "support/temp_dir.h"

namespace relcam {
namespace {

std::filesystem::path tempDir() { return testing_support::testTempDir("relcam-test"); }

TEST(AtomicFile, WritesAndReplaces) {
  const auto d = tempDir();
  const auto f = d / "a.txt";
  ASSERT_TRUE(writeFileAtomic(f, std::string_view("first")));
  ASSERT_TRUE(writeFileAtomic(f, std::string_view("second")));
  auto r = readFile(f, 100);
  ASSERT_TRUE(r);
  EXPECT_EQ(*r, "second");
  // No temporary files are left behind.
  int n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(d)) ++n;
  EXPECT_EQ(n, 1);
}

TEST(AtomicFile, FailureKeepsOldContent) {
  const auto d = tempDir();
  const auto f = d / "keep.txt";
  ASSERT_TRUE(writeFileAtomic(f, std::string_view("precious")));
  // Target is a directory: the rename fails, the old file elsewhere is untouched.
  const auto sub = d / "sub";
  std::filesystem::create_directories(sub / "x");
  auto w = writeFileAtomic(sub, std::string_view("data"));
  EXPECT_FALSE(w);
  EXPECT_EQ(w.error().code, ErrorCode::kIo);
  EXPECT_EQ(*readFile(f, 100), "precious");
  // Missing directory: clear error naming the path.
  auto m = writeFileAtomic(d / "missing" / "y.txt", std::string_view("z"));
  ASSERT_FALSE(m);
  EXPECT_NE(m.error().message.find("missing"), std::string::npos);
}

TEST(AtomicFile, ReadRefusesOversizedAndMissing) {
  const auto d = tempDir();
  const auto f = d / "big.bin";
  ASSERT_TRUE(writeFileAtomic(f, std::string(1000, 'x')));
  EXPECT_FALSE(readFile(f, 999));
  EXPECT_TRUE(readFile(f, 1000));
  EXPECT_FALSE(readFile(d / "nope", 10));
}

}  // namespace
}  // namespace relcam
