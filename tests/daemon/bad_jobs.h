#pragma once
// The corpus of malformed and hostile job files: each case is a file's text and what its error
// must name (a field, a key or a phrase). Shared by the parser test and the daemon test.
#include <string>
#include <vector>

namespace relcam::test {

struct BadJob {
  std::string name;    ///< file name stem
  std::string text;    ///< the job file
  std::string expect;  ///< a substring of the error message
};

/// A valid job (reads pano.exr from the input root); the corpus is built from it.
std::string goodJobText();

/// At least 200 cases. `root` is the input root (for absolute-path and symlink cases, which
/// the caller sets up: ROOT/escape.exr -> /etc/passwd).
std::vector<BadJob> badJobs(const std::string& root);

}  // namespace relcam::test
