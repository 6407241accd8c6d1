#include "relcam/render/movie.h"

#include <fmt/format.h>

#include "relcam/common/process.h"

namespace relcam::render {

Expected<void> encodeMovie(const std::filesystem::path& pattern, double fps,
                           const std::filesystem::path& mp4) {
  if (!(fps > 0.0 && fps <= 240.0)) {
    return fail(ErrorCode::kInvalidArgument, "movie frame rate must be in (0, 240]");
  }
  const std::filesystem::path tmp = temporarySibling(mp4, ".mp4");
  // Even dimensions are required by yuv420p: pad by one pixel where needed.
  auto rc = runProgram({"ffmpeg",
                        "-nostdin",
                        "-loglevel",
                        "error",
                        "-y",
                        "-framerate",
                        fmt::format("{}", fps),
                        "-i",
                        pattern.string(),
                        "-vf",
                        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                        "-c:v",
                        "libx264",
                        "-preset",
                        "veryfast",
                        "-crf",
                        "18",
                        "-pix_fmt",
                        "yuv420p",
                        "-movflags",
                        "+faststart",
                        "-f",
                        "mp4",
                        tmp.string()});
  std::error_code ec;
  if (!rc) return fail(ErrorCode::kUnsupported, "cannot run ffmpeg (install Debian's ffmpeg)");
  if (*rc != 0) {
    std::filesystem::remove(tmp, ec);
    return fail(ErrorCode::kIo, fmt::format("ffmpeg failed ({}) encoding {}", *rc, mp4.string()));
  }
  std::filesystem::rename(tmp, mp4, ec);
  if (ec) return fail(ErrorCode::kIo, fmt::format("cannot rename movie to {}", mp4.string()));
  return {};
}

}  // namespace relcam::render
