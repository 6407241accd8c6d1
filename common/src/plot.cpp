#include "relcam/common/plot.h"

#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <random>

#include "relcam/common/atomic_file.h"

extern char** environ;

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
  const std::filesystem::path dir = png.has_parent_path() ? png.parent_path() : ".";
  std::random_device rd;
  const std::string tag = fmt::format("{:08x}", rd());
  const std::filesystem::path tmp_png =
      dir / fmt::format(".{}.tmp-{}", png.filename().string(), tag);
  const std::filesystem::path gp = dir / fmt::format(".{}.gp-{}", png.stem().string(), tag);
  const std::string full = fmt::format(
      "set terminal pngcairo size {},{} enhanced font 'Sans,11'\nset output {}\n{}\nunset output\n",
      width, height, gnuplotQuote(tmp_png.string()), script);
  if (auto w = writeFileAtomic(gp, full); !w) return w;
  std::string prog = "gnuplot", arg = gp.string();
  char* argv[] = {prog.data(), arg.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", nullptr, nullptr, argv, environ);
  if (rc != 0) {
    std::filesystem::remove(gp);
    return fail(ErrorCode::kUnsupported, "cannot run gnuplot (install gnuplot-nox)", rc);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  std::error_code ec;
  std::filesystem::remove(gp, ec);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::filesystem::remove(tmp_png, ec);
    return fail(ErrorCode::kIo, fmt::format("gnuplot failed while drawing {}", png.string()));
  }
  std::filesystem::rename(tmp_png, png, ec);
  if (ec) return fail(ErrorCode::kIo, fmt::format("cannot rename plot to {}", png.string()));
  return {};
}

}  // namespace relcam
