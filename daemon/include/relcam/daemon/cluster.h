#pragma once
// A job's frames on a Slurm cluster (docs/cluster.md). Frames are independent given the
// panorama and the aberration tables, so a job becomes three Slurm jobs on shared storage:
//
//   prepare        builds every table of the sequence once, into OUT/.cluster/tables
//                  (content-hashed file names: docs/lut-format.md);
//   render array   task i renders frames [i*N, min((i+1)*N, frames)); a frame whose files are
//                  on disk is skipped (they are renamed into place whole), so a task that is
//                  re-run -- by its own retry after a crash, or by Slurm's requeue after a
//                  node failure -- costs only the frames it had in flight;
//   finish         (afterok on the array) checks that every frame is there and decodes, then
//                  encodes the movie and writes result.json, as `relcam run` does.
//
// The Slurm client programs (sbatch, squeue, scontrol, sacct, scancel) are run through a
// Runner, the seam between relcam and the cluster. The batch scripts, the state file and the
// logs all live in OUT/.cluster/, so what was submitted can be read and resubmitted by hand.

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/process.h"
#include "relcam/daemon/job.h"
#include "relcam/daemon/runner.h"

namespace relcam::daemon::cluster {

/// Runs one Slurm client command and returns what it printed.
using Runner = std::function<Expected<ProgramOutput>(const std::vector<std::string>& argv)>;
/// Runs the programs found in PATH.
[[nodiscard]] Runner systemRunner();

struct SubmitOptions {
  std::filesystem::path job_file;
  /// Directories the job may read from (resolved; the job file's own directory among them).
  std::vector<std::filesystem::path> roots;
  std::filesystem::path out_dir;  ///< on storage that every node sees
  std::string partition;          ///< empty: the cluster's default partition
  int frames_per_task = 20;
  int cpus_per_task = 1;
  int attempts = 3;                      ///< per array task: the task's own retries after a crash
  std::string time_limit;                ///< sbatch --time per task; empty: the partition's default
  std::filesystem::path relcam;          ///< the relcam program on the nodes (default: this one)
  std::vector<std::string> sbatch_args;  ///< passed to every sbatch call
};

/// OUT/.cluster/cluster.json: what was submitted.
struct State {
  std::string job_name, job_hash;
  std::filesystem::path job_file;
  std::vector<std::filesystem::path> roots;
  int frames = 0, frames_per_task = 0, tasks = 0;
  std::vector<std::string> frame_files;          ///< extensions written per frame ("exr", "png")
  std::string prepare_id, render_id, finish_id;  ///< Slurm job ids
  double submitted_unix = 0.0;
  std::filesystem::path relcam;
  [[nodiscard]] nlohmann::json toJson() const;
  [[nodiscard]] static Expected<State> fromJson(const nlohmann::json& j);
  /// Task i's frames [begin, end).
  [[nodiscard]] std::pair<int, int> taskRange(int i) const;
};

[[nodiscard]] std::filesystem::path clusterDir(const std::filesystem::path& out_dir);
[[nodiscard]] Expected<State> loadState(const std::filesystem::path& out_dir);
/// The job as submitted; kCorrupt if the job file has changed since.
[[nodiscard]] Expected<Job> loadStateJob(const State& state);

/// Writes the batch scripts and submits the three Slurm jobs. Refuses while an earlier
/// submission to the same OUT is still queued or running; after one that ended, a new
/// submission renders only the frames that are missing.
[[nodiscard]] Expected<State> submit(const SubmitOptions& options, const Runner& run,
                                     const std::function<void(std::string_view)>& log = {});

/// The stages, as the batch scripts run them (`relcam cluster prepare|task|finish OUT`).
struct PrepareResult {
  int tables = 0, built = 0, loaded = 0;
  int interpolated = 0;  ///< distinct maps the table plan mixes from two of its tables
  double ms = 0.0;
};
[[nodiscard]] Expected<PrepareResult> prepare(const std::filesystem::path& out_dir,
                                              const std::function<void(std::string_view)>& log);
/// Renders task `task`'s range; OUT/.cluster/tasks/TASK.json records its progress.
[[nodiscard]] Expected<RangeResult> runTask(const std::filesystem::path& out_dir, int task,
                                            int attempt,
                                            const std::function<void(std::string_view)>& log);
/// Checks every frame, encodes the movie, writes OUT/result.json.
[[nodiscard]] Expected<nlohmann::json> finish(const std::filesystem::path& out_dir,
                                              const std::function<void(std::string_view)>& log);

struct TaskStatus {
  int task = 0, begin = 0, end = 0;
  int frames_done = 0;        ///< frames of the range on disk
  std::string slurm = "?";    ///< Slurm's state (PENDING, RUNNING, COMPLETED, FAILED, ...)
  int attempt = 0;            ///< the task's latest attempt (from its progress file)
  double ms_per_frame = 0.0;  ///< measured by the task, 0 until it has rendered a frame
};

struct Status {
  State state;
  /// pending, preparing, rendering, finishing, done, failed, cancelled
  std::string phase;
  std::string prepare = "?", finish = "?";  ///< Slurm states of the two single jobs
  std::vector<TaskStatus> tasks;
  int frames_done = 0;
  double eta_s = -1.0;     ///< estimated seconds left; < 0 when unknown
  std::string accounting;  ///< "sacct" or "scontrol" (no accounting storage)
  [[nodiscard]] bool ended() const;
  [[nodiscard]] nlohmann::json toJson() const;
  [[nodiscard]] std::string describe() const;
};
[[nodiscard]] Expected<Status> status(const std::filesystem::path& out_dir, const Runner& run);

/// scancel of the three jobs; frames already written stay.
[[nodiscard]] Expected<void> cancel(const std::filesystem::path& out_dir, const Runner& run);

/// relcamd's render stage on Slurm: submits the job (or re-attaches to a submission of the
/// same job to the same OUT that is still queued or running, after a daemon restart), polls
/// until it ends and reports progress as runJob does. `should_stop` cancels the Slurm jobs;
/// frames on disk stay, and the next run submits only the missing ones.
struct ClusterRunOptions {
  SubmitOptions submit;
  double poll_s = 2.0;
  std::function<bool()> should_stop;
  std::function<void(const Progress&)> progress;
  std::function<void(std::string_view)> log;
};
[[nodiscard]] Expected<RunResult> runOnCluster(const ClusterRunOptions& options, const Runner& run);

}  // namespace relcam::daemon::cluster
