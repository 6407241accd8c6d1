#pragma once
// The `relcam` command line. runCli() is the whole program minus process plumbing, so tests
// drive it in-process with string streams.

#include <iosfwd>

namespace relcam::cli {

/// Exit codes: 0 success, 1 computation or I/O failure, 2 bad usage or bad input.
int runCli(int argc, const char* const* argv, std::istream& in, std::ostream& out,
           std::ostream& err);

}  // namespace relcam::cli
