#include "relcam/common/plot.h"

#include <fmt/format.h>

#include "relcam/common/atomic_file.h"
#include "relcam/common/process.h"

namespace relcam {

std::string gnuplotQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "''";
    else
      out += c;
  }
  return out + "'";
}

Expected<void> plotPng(const std::filesystem::path& png, const std::string& script, int width,
                       int height) {
  const std::filesystem::path tmp_png = temporarySibling(png, ".png");
  const std::filesystem::path gp = temporarySibling(png, ".gp");
  const std::string full = fmt::format(
      "set terminal pngcairo size {},{} enhanced font 'Sans,11'\nset output {}\n{}\nunset output\n",
      width, height, gnuplotQuote(tmp_png.string()), script);
  if (auto w = writeFileAtomic(gp, full); !w) return w;
  auto rc = runProgram({"gnuplot", gp.string()});
  std::error_code ec;
  std::filesystem::remove(gp, ec);
  if (!rc) return fail(ErrorCode::kUnsupported, "cannot run gnuplot (install gnuplot-nox)");
  if (*rc != 0) {
    std::filesystem::remove(tmp_png, ec);
    return fail(ErrorCode::kIo, fmt::format("gnuplot failed while drawing {}", png.string()));
  }
  std::filesystem::rename(tmp_png, png, ec);
  if (ec) return fail(ErrorCode::kIo, fmt::format("cannot rename plot to {}", png.string()));
  return {};
}

}  // namespace relcam
