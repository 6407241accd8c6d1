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

// ---- streaming ----
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <string>
#include <vector>

extern char** environ;

namespace relcam::render {

Expected<MovieStream> MovieStream::open(const std::filesystem::path& mp4, int width, int height,
                                        double fps) {
  if (width < 1 || height < 1 || !(fps > 0.0 && fps <= 240.0)) {
    return fail(ErrorCode::kInvalidArgument, "movie: bad frame size or rate");
  }
  MovieStream m;
  m.mp4_ = mp4;
  m.tmp_ = temporarySibling(mp4, ".mp4");
  m.width_ = width;
  m.height_ = height;
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return fail(ErrorCode::kIo, "movie: pipe failed", errno);
  std::vector<std::string> args = {
      "ffmpeg",       "-loglevel",
      "error",        "-y",
      "-f",           "rawvideo",
      "-pix_fmt",     "rgb24",
      "-s",           std::to_string(width) + "x" + std::to_string(height),
      "-framerate",   std::to_string(fps),
      "-i",           "pipe:0",
      "-vf",          "pad=ceil(iw/2)*2:ceil(ih/2)*2",
      "-c:v",         "libx264",
      "-preset",      "veryfast",
      "-crf",         "18",
      "-pix_fmt",     "yuv420p",
      "-movflags",    "+faststart",
      "-f",           "mp4",
      m.tmp_.string()};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[0], 0);
  const int rc = posix_spawnp(&m.pid_, "ffmpeg", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[0]);
  if (rc != 0) {
    ::close(fds[1]);
    return fail(ErrorCode::kUnsupported, "cannot run ffmpeg (install Debian's ffmpeg)", rc);
  }
  m.fd_ = fds[1];
  return m;
}

MovieStream::MovieStream(MovieStream&& o) noexcept
    : mp4_(std::move(o.mp4_)),
      tmp_(std::move(o.tmp_)),
      width_(o.width_),
      height_(o.height_),
      fd_(o.fd_),
      pid_(o.pid_) {
  o.fd_ = -1;
  o.pid_ = -1;
}

MovieStream::~MovieStream() { abandon(); }

void MovieStream::abandon() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (pid_ > 0) {
    int status = 0;
    while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    std::error_code ec;
    std::filesystem::remove(tmp_, ec);
  }
}

Expected<void> MovieStream::write(const Image& frame, const PngOptions& png) {
  if (fd_ < 0) return fail(ErrorCode::kInvalidArgument, "movie: stream is closed");
  if (frame.width != width_ || frame.height != height_) {
    return fail(ErrorCode::kInvalidArgument, "movie: every frame must have the first's size");
  }
  const std::vector<unsigned char> bytes = toSrgb8(frame, png, 3);
  std::size_t off = 0;
  // A dead encoder must give an error, not SIGPIPE.
  struct sigaction ignore {
  }, old{};
  ignore.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &ignore, &old);
  while (off < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + off, bytes.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      sigaction(SIGPIPE, &old, nullptr);
      return fail(ErrorCode::kIo, "movie: ffmpeg stopped reading frames", errno);
    }
    off += std::size_t(n);
  }
  sigaction(SIGPIPE, &old, nullptr);
  return {};
}

Expected<void> MovieStream::finish() {
  if (fd_ < 0) return fail(ErrorCode::kInvalidArgument, "movie: stream is closed");
  ::close(fd_);
  fd_ = -1;
  int status = 0;
  while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  std::error_code ec;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::filesystem::remove(tmp_, ec);
    return fail(ErrorCode::kIo, "ffmpeg failed encoding " + mp4_.string());
  }
  std::filesystem::rename(tmp_, mp4_, ec);
  if (ec) return fail(ErrorCode::kIo, "cannot rename movie to " + mp4_.string());
  return {};
}

}  // namespace relcam::render
