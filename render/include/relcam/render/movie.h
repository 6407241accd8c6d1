#pragma once
// H.264 MP4 through Debian's ffmpeg program (libx264, yuv420p, CRF 18, +faststart), written to a
// temporary file and renamed into place: from numbered frames on disk, or streamed frame by
// frame while a sequence renders (raw RGB on ffmpeg's stdin: no PNG decoding, and the encoder
// runs beside the renderer).
#include <sys/types.h>

#include <filesystem>

#include "relcam/common/error.h"
#include "relcam/render/image.h"

namespace relcam::render {

/// `pattern` is a printf-style frame path (e.g. DIR/frame_%05d.png) numbered from 0.
[[nodiscard]] Expected<void> encodeMovie(const std::filesystem::path& pattern, double fps,
                                         const std::filesystem::path& mp4);

class MovieStream {
 public:
  /// Starts ffmpeg for frames of width x height (padded to even sizes).
  [[nodiscard]] static Expected<MovieStream> open(const std::filesystem::path& mp4, int width,
                                                  int height, double fps);
  MovieStream(MovieStream&& o) noexcept;
  MovieStream& operator=(MovieStream&&) = delete;
  ~MovieStream();  ///< abandons an unfinished movie (the temporary file is removed)

  /// Appends one frame (tone-mapped to 8-bit sRGB with `png`'s exposure and tone map).
  [[nodiscard]] Expected<void> write(const Image& frame, const PngOptions& png);
  /// Ends the stream, waits for ffmpeg and renames the movie into place.
  [[nodiscard]] Expected<void> finish();

 private:
  MovieStream() = default;
  void abandon();
  std::filesystem::path mp4_, tmp_;
  int width_ = 0, height_ = 0, fd_ = -1;
  pid_t pid_ = -1;
};

}  // namespace relcam::render
