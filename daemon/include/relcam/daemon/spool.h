#pragma once
// The job spool, in the Maildir style (maildir(5)), under the state directory:
//
//   spool/tmp/     a writer creates the job here, fsyncs it ...
//   spool/new/     ... and renames it here: the daemon sees IN_MOVED_TO
//   spool/cur/     claimed by the daemon (renamed from new/); still here after a crash = resume
//   spool/done/    finished: ID.yaml and ID.result.json
//   spool/failed/  failed or cancelled: ID.yaml and ID.result.json
//   spool/cancel/  an empty file ID asks the daemon to cancel that job
//   state/ID.json  progress of each job (what `relcam status` shows), written atomically
//   logs/ID.log    the job's log lines
//
// Every move is a rename() within one filesystem, so a job is always in exactly one place.
// Job ids are DATE-TIME-RANDOM-NAME: they sort by submission time.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"

namespace relcam::daemon {

enum class JobPlace { kNew, kCur, kDone, kFailed };
[[nodiscard]] std::string_view jobPlaceName(JobPlace p);

struct SpoolEntry {
  std::string id;
  JobPlace place = JobPlace::kNew;
};

class Spool {
 public:
  /// Opens the spool under `state_dir`, creating its directories when `create`.
  [[nodiscard]] static Expected<Spool> open(const std::filesystem::path& state_dir, bool create);

  [[nodiscard]] const std::filesystem::path& root() const { return root_; }
  [[nodiscard]] std::filesystem::path dir(std::string_view sub) const { return root_ / sub; }
  [[nodiscard]] std::filesystem::path jobFile(const SpoolEntry& e) const;
  [[nodiscard]] std::filesystem::path resultFile(const SpoolEntry& e) const;
  [[nodiscard]] std::filesystem::path stateFile(std::string_view id) const;
  [[nodiscard]] std::filesystem::path logFile(std::string_view id) const;

  /// Writes `text` to tmp/, fsyncs, and renames it into new/. Returns the new job's id.
  [[nodiscard]] Expected<std::string> submit(std::string_view text, std::string_view name) const;
  /// Every job, oldest first.
  [[nodiscard]] std::vector<SpoolEntry> list() const;
  /// Ids in one place, oldest first.
  [[nodiscard]] std::vector<std::string> ids(JobPlace place) const;
  [[nodiscard]] std::optional<SpoolEntry> find(std::string_view id_or_prefix) const;

  /// new/ -> cur/. Fails (ENOENT) when somebody else claimed or cancelled it first.
  [[nodiscard]] Expected<void> claim(std::string_view id) const;
  /// Writes the result file into done/ or failed/, then moves the job file there from `from`.
  [[nodiscard]] Expected<void> finish(std::string_view id, JobPlace from, bool ok,
                                      const nlohmann::json& result) const;
  /// Asks for a job to be cancelled (an empty file in cancel/).
  [[nodiscard]] Expected<void> requestCancel(std::string_view id) const;
  /// Ids with a pending cancel request.
  [[nodiscard]] std::vector<std::string> cancelRequests() const;
  void clearCancel(std::string_view id) const;
  /// Removes temporary files in tmp/ older than `max_age_s` (writers that died mid-write).
  void cleanTmp(double max_age_s) const;

 private:
  explicit Spool(std::filesystem::path root) : root_(std::move(root)) {}
  std::filesystem::path root_;  ///< the state directory
};

/// A job's progress file (state/ID.json), read and written atomically.
[[nodiscard]] Expected<void> writeState(const std::filesystem::path& path,
                                        const nlohmann::json& state);
[[nodiscard]] Expected<nlohmann::json> readState(const std::filesystem::path& path);

}  // namespace relcam::daemon
