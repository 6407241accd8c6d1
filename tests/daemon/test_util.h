#pragma once
// Small helpers shared by the daemon tests.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace relcam::test {

/// A whole file's bytes ("" if it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace relcam::test
