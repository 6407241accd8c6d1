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

/// The same over a cache laid out otherwise: its tables in `table_dir`, its panoramas in
/// `panorama_dir` (`relcam run --cache DIR`: DIR and DIR/panoramas). Either may be empty (none).
[[nodiscard]] CachePruneResult pruneCache(const std::filesystem::path& table_dir,
                                          const std::filesystem::path& panorama_dir,
                                          std::uintmax_t max_bytes);

/// The line a prune that removed something logs, e.g. "cache: removed 159 least recently used
/// entries (0.4 MB); 1.0 MB of 1 MB in use"; empty when it removed nothing.
[[nodiscard]] std::string describePrune(const CachePruneResult& r, std::uintmax_t max_bytes);

/// Marks a cache file used now (its modification time); errors are ignored (a read-only cache
/// still serves, it only ages).
void touchCacheFile(const std::filesystem::path& file);

}  // namespace relcam::daemon
