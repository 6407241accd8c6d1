// Writes the fuzzer's hostile seeds: the parser tests' corpus of malformed and hostile job files
// (tests/daemon/bad_jobs.h) and the good job it is built from, one file per case, so the seeds
// follow that corpus as it grows. Cases over --max-bytes are left out (libFuzzer runs with
// -max_len at that size; the size limits themselves are covered by job_test).
//
//   relcam_job_seeds OUT_DIR [--max-bytes N]
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "bad_jobs.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc != 2 && !(argc == 4 && std::string(argv[2]) == "--max-bytes")) {
    std::fprintf(stderr, "usage: relcam_job_seeds OUT_DIR [--max-bytes N]\n");
    return 2;
  }
  const fs::path out = argv[1];
  const std::size_t max_bytes = argc == 4 ? std::strtoul(argv[3], nullptr, 10) : 16384;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    std::fprintf(stderr, "relcam_job_seeds: %s: %s\n", out.c_str(), ec.message().c_str());
    return 1;
  }
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream f(out / (name + ".yaml"), std::ios::binary);
    f << text;
    return bool(f);
  };
  int written = 0, skipped = 0;
  if (!write("good", relcam::test::goodJobText())) return 1;
  ++written;
  // The absolute-path cases name this root; the fuzzer's own root is another temporary
  // directory, so they stay paths outside every root.
  const std::string root = (fs::temp_directory_path() / "relcam-job-fuzz-root").string();
  for (const auto& bad : relcam::test::badJobs(root)) {
    if (bad.text.size() > max_bytes) {
      ++skipped;
      continue;
    }
    if (!write("bad-" + bad.name, bad.text)) return 1;
    ++written;
  }
  std::printf("relcam_job_seeds: %d seeds in %s (%d over %zu bytes left out)\n", written,
              out.c_str(), skipped, max_bytes);
  return 0;
}
