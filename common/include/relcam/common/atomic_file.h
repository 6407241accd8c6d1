#pragma once
// Crash-safe file output: data goes to a temporary file in the target's directory, is
// flushed to disk, and is renamed over the target. A crash leaves the old file or the new
// one, never a torn mixture.

#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include "relcam/common/error.h"

namespace relcam {

/// Writes `bytes` to `path` atomically (temp file + fsync + rename + directory fsync).
Expected<void> writeFileAtomic(const std::filesystem::path& path, std::span<const std::byte> bytes);

/// Text convenience overload.
Expected<void> writeFileAtomic(const std::filesystem::path& path, std::string_view text);

/// Reads a whole file, refusing files larger than `max_bytes`.
Expected<std::string> readFile(const std::filesystem::path& path, std::size_t max_bytes);

}  // namespace relcam
