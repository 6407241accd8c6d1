#pragma once
// PNG plots through gnuplot (Debian's gnuplot-nox, pngcairo terminal). The script is written to
// a temporary file; gnuplot renders into a temporary PNG that is renamed over `png` on success.

#include <filesystem>
#include <string>

#include "relcam/common/error.h"

namespace relcam {

/// Runs a gnuplot script. `script` must not set the terminal or output: this function sets
/// `set terminal pngcairo size W,H` and the output file. Returns kUnsupported if gnuplot is not
/// installed.
Expected<void> plotPng(const std::filesystem::path& png, const std::string& script,
                       int width = 1200, int height = 600);

/// Quotes a string for a gnuplot single-quoted literal.
std::string gnuplotQuote(const std::string& s);

}  // namespace relcam
