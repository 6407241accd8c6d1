#pragma once
// Running helper programs (gnuplot, ffmpeg) without a shell, and temporary sibling paths for
// outputs that are renamed into place when complete.

#include <filesystem>
#include <string>
#include <vector>

#include "relcam/common/error.h"

namespace relcam {

/// Runs argv[0] (searched in PATH) with the arguments, waits, and returns its exit status.
/// kUnsupported if the program cannot be started. `quiet`: stdout and stderr go to /dev/null.
Expected<int> runProgram(const std::vector<std::string>& argv, bool quiet = false);

/// What a program printed and how it ended.
struct ProgramOutput {
  int status = 0;  ///< exit status, or 128 + signal
  std::string out, err;
};

/// Runs argv[0] (searched in PATH) with the arguments, stdin from /dev/null, capturing stdout
/// and stderr (each up to `max_bytes`). kUnsupported if the program cannot be started.
Expected<ProgramOutput> runProgramCapture(const std::vector<std::string>& argv,
                                          std::size_t max_bytes = 16u << 20);

/// A hidden temporary path beside `path` (same directory, so a rename is atomic), unique per
/// call: dir/.NAME.tmp-XXXXXXXX[suffix].
std::filesystem::path temporarySibling(const std::filesystem::path& path,
                                       const std::string& suffix = "");

}  // namespace relcam
