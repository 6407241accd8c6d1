// relcamd's caches on disk (CACHE/tables/HASH.lut, CACHE/panoramas/KEY.exr with KEY.json) kept
// within a size: least recently used entries go first. A cache hit touches its files (their
// modification time is the entry's last use), so an entry that jobs keep using stays.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace relcam::daemon {

struct CachePruneResult {
  std::size_t entries_removed = 0;
  std::uintmax_t bytes_removed = 0;
  std::uintmax_t bytes_kept = 0;    ///< what the cache holds afterwards
  std::vector<std::string> errors;  ///< files that could not be removed (then kept and counted)
};

/// Removes whole entries from `cache_dir`'s tables/ and panoramas/, oldest use first, until what
/// is left is at most `max_bytes`. Only files named as the caches name them are counted or
/// removed (a table: 16 hex digits and .lut; a panorama: 64 hex digits and .exr or .json, the
/// pair being one entry); anything else there, atomic writes' temporaries (".NAME.tmp-…")
/// included, is left alone. Never throws; a missing directory is an empty cache.
[[nodiscard]] CachePruneResult pruneCache(const std::filesystem::path& cache_dir,
                                          std::uintmax_t max_bytes);

/// Marks a cache file used now (its modification time); errors are ignored (a read-only cache
/// still serves, it only ages).
void touchCacheFile(const std::filesystem::path& file);

}  // namespace relcam::daemon
