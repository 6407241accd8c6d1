#pragma once
// H.264 MP4 from numbered frames through Debian's ffmpeg program (libx264, yuv420p, CRF 18,
// +faststart), written to a temporary file and renamed into place.
#include <filesystem>

#include "relcam/common/error.h"

namespace relcam::render {

/// `pattern` is a printf-style frame path (e.g. DIR/frame_%05d.png) numbered from 0.
[[nodiscard]] Expected<void> encodeMovie(const std::filesystem::path& pattern, double fps,
                                         const std::filesystem::path& mp4);

}  // namespace relcam::render
