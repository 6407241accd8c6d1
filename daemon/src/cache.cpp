#include "relcam/daemon/cache.h"

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <system_error>

namespace relcam::daemon {
namespace fs = std::filesystem;

namespace {

bool isHex(const std::string& s, std::size_t n) {
  return s.size() == n && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

struct Entry {
  std::vector<std::pair<fs::path, std::uintmax_t>> files;
  std::uintmax_t bytes = 0;
  fs::file_time_type used = fs::file_time_type::min();
};

/// The cache's own files in `dir`, grouped into entries by stem.
void collect(const fs::path& dir, std::string_view kind, std::map<fs::path, Entry>& out) {
  std::error_code ec;
  fs::directory_iterator it(dir, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const fs::path& p = it->path();
    const std::string stem = p.stem().string(), ext = p.extension().string();
    const bool ours = kind == "tables" ? isHex(stem, 16) && ext == ".lut"
                                       : isHex(stem, 64) && (ext == ".exr" || ext == ".json");
    std::error_code fec;
    if (!ours || !it->is_regular_file(fec) || it->is_symlink(fec)) continue;
    const std::uintmax_t size = it->file_size(fec);
    if (fec) continue;
    const auto t = it->last_write_time(fec);
    if (fec) continue;
    Entry& e = out[dir / stem];
    e.files.emplace_back(p, size);
    e.bytes += size;
    e.used = std::max(e.used, t);
  }
}

}  // namespace

CachePruneResult pruneCache(const fs::path& cache_dir, std::uintmax_t max_bytes) {
  return pruneCache(cache_dir / "tables", cache_dir / "panoramas", max_bytes);
}

CachePruneResult pruneCache(const fs::path& table_dir, const fs::path& panorama_dir,
                            std::uintmax_t max_bytes) {
  CachePruneResult r;
  std::map<fs::path, Entry> entries;
  if (!table_dir.empty()) collect(table_dir, "tables", entries);
  if (!panorama_dir.empty()) collect(panorama_dir, "panoramas", entries);
  std::vector<const Entry*> order;
  for (const auto& [stem, e] : entries) {
    order.push_back(&e);
    r.bytes_kept += e.bytes;
  }
  // Oldest use first; ties by name, so that a prune is reproducible.
  std::stable_sort(order.begin(), order.end(),
                   [](const Entry* a, const Entry* b) { return a->used < b->used; });
  for (const Entry* e : order) {
    if (r.bytes_kept <= max_bytes) break;
    bool all = true;
    for (const auto& [f, size] : e->files) {
      std::error_code ec;
      if (!fs::remove(f, ec) && ec) {
        r.errors.push_back(f.string() + ": " + ec.message());
        all = false;
        continue;
      }
      r.bytes_removed += size;
      r.bytes_kept -= size;
    }
    if (all) ++r.entries_removed;
  }
  return r;
}

std::string describePrune(const CachePruneResult& r, std::uintmax_t max_bytes) {
  if (r.entries_removed == 0) return {};
  return fmt::format(
      "cache: removed {} least recently used entr{} ({:.1f} MB); {:.1f} MB of {:.0f} MB in use",
      r.entries_removed, r.entries_removed == 1 ? "y" : "ies", double(r.bytes_removed) / (1 << 20),
      double(r.bytes_kept) / (1 << 20), double(max_bytes) / (1 << 20));
}

void touchCacheFile(const fs::path& file) {
  std::error_code ec;
  fs::last_write_time(file, fs::file_time_type::clock::now(), ec);
}

}  // namespace relcam::daemon
