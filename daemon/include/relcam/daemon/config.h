#pragma once
// relcamd.yaml: where the daemon keeps its spool and state, which directories jobs may read
// and write, the limits on what a job may ask for, and the render threads. Strict like a job
// file: unknown keys and bad values are errors with file:line:column.

#include <cstdint>
#include <filesystem>
#include <string>

#include "relcam/common/error.h"
#include "relcam/daemon/limits.h"
#include "relcam/daemon/paths.h"

namespace relcam::daemon {

/// `cluster:` in relcamd.yaml: jobs' render stage goes to Slurm (docs/cluster.md); the
/// output root must then be on storage that every node sees.
struct ClusterConfig {
  bool enabled = false;
  std::string partition;  ///< empty: the cluster's default
  int frames_per_task = 20, cpus_per_task = 1, attempts = 3;
  double poll_s = 2.0;  ///< seconds between status polls
  std::string relcam;   ///< the relcam program on the nodes; empty: beside relcam-worker
};

struct DaemonConfig {
  std::filesystem::path state_dir;  ///< spool, job states, logs
  std::filesystem::path cache_dir;  ///< aberration tables by parameter hash
  Roots roots;                      ///< resolved at load; roots.output holds job outputs
  JobLimits limits;
  int threads = 0;  ///< rasterizer threads (0: all cores)
  /// The caches' size (tables and panoramas together) kept after every job, least recently
  /// used entries removed first (cache.h); 0: unbounded. relcamd.yaml: cache_max_mb.
  std::uintmax_t cache_max_bytes = std::uintmax_t(10240) << 20;
  ClusterConfig cluster;
  std::string source = "(defaults)";

  /// Defaults: $STATE_DIRECTORY or /var/lib/relcamd, $CACHE_DIRECTORY or STATE/cache, the
  /// output root STATE/output and no input roots. Nothing is created or resolved.
  [[nodiscard]] static DaemonConfig defaults();
  /// Creates the state, cache and output directories and resolves the roots.
  [[nodiscard]] Expected<void> prepare();
};

/// Reads relcamd.yaml (relative paths are relative to the file's directory).
[[nodiscard]] Expected<DaemonConfig> loadDaemonConfig(const std::filesystem::path& path);

}  // namespace relcam::daemon
