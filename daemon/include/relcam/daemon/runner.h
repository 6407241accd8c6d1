#pragma once
// Runs one job's pipeline, checkpointed: the same code serves relcamd and `relcam run`.
//
// Stages: load (the panorama), frames (each frame's table, from the table cache when
// present, then the frame), movie, done. After every frame the checkpoint file
// (OUT/.checkpoint.json, written atomically) records how many frames are on disk; a run that
// finds a checkpoint of the same job and panorama content resumes after its last frame. Every
// output is written to a temporary sibling and renamed, so a crash at any point leaves only
// whole files under output names, and a resumed run writes the same bytes as an uninterrupted
// one (rendering is deterministic; the movie is encoded from the frame files at the end).

#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "relcam/common/error.h"
#include "relcam/daemon/job.h"

namespace relcam::daemon {

struct Progress {
  std::string stage;  ///< load, frames, movie, done
  int frames_done = 0;
  int frames_total = 0;
  double fraction = 0.0;  ///< of the whole job, [0, 1]
};

/// Keeps the last job's renderer (its panorama, OpenGL context and compiled shaders) for the
/// next job that uses the same panorama content and backend: a queue of small jobs then pays
/// the panorama load and the context set-up once. Not thread-safe; one per worker.
class RendererCache {
 public:
  [[nodiscard]] Expected<render::FrameRenderer*> get(const Job& job, const std::string& key,
                                                     const render::FrameRenderer::Options& o);
  [[nodiscard]] int hits() const { return hits_; }

 private:
  std::string key_;
  std::unique_ptr<render::FrameRenderer> renderer_;
  int hits_ = 0;
};

struct RunOptions {
  std::filesystem::path out_dir;
  std::filesystem::path table_cache;  ///< empty: no table cache on disk
  /// Stitched panoramas shared by jobs, keyed by the SHA-256 of the images, the calibration and
  /// the stitch options (KEY.exr and KEY.json); empty: none.
  std::filesystem::path panorama_cache;
  int threads = 0;
  /// Called after each stage step (from the running thread).
  std::function<void(const Progress&)> progress;
  /// Polled between frames: true stops the run at the next checkpoint.
  std::function<bool()> should_stop;
  std::function<void(std::string_view)> log;
  /// Reuses renderers across jobs (the worker's); nullptr: a fresh one per run.
  RendererCache* renderers = nullptr;
};

struct RunResult {
  bool completed = false;  ///< false: stopped by should_stop (resumable)
  int frames_done = 0;
  int resumed_from = 0;  ///< first frame this run rendered
  int tables_built = 0, tables_loaded = 0;
  int tables_interpolated = 0;  ///< frames whose table a sweep mixed from two others
  double render_ms = 0.0, table_ms = 0.0, movie_ms = 0.0, total_ms = 0.0;
  /// How the frames' tables were chosen (render::SweepReport: single, closed form, per-frame or
  /// interpolated); null when no frame was left to render.
  nlohmann::json tables;
  std::vector<std::string> outputs;  ///< file names relative to out_dir
  // Capture and stitch (a job whose panorama comes from the rig; stitch is null otherwise).
  int shots_total = 0, shots_captured = 0, shots_skipped = 0, shot_retries = 0;
  double capture_ms = 0.0, stitch_ms = 0.0;
  bool stitched_now = false;
  bool panorama_from_cache = false;  ///< the stitch was found in RunOptions::panorama_cache
  nlohmann::json stitch;
  /// The image-based approximation's parallax estimate (docs/jobs.md "Validity"), null when the
  /// job has no scene depth (none stated, no stitch estimate).
  nlohmann::json validity;
  [[nodiscard]] nlohmann::json toJson() const;
};

/// Stages: capture (into OUT/capture/, resumed shot by shot) and stitch (OUT/panorama.exr)
/// when the job's panorama comes from the rig, then frames and movie.
[[nodiscard]] Expected<RunResult> runJob(const Job& job, const RunOptions& options);

/// Frames [begin, end) of a job, for one task of a job split across machines (relcam
/// cluster): a frame whose every output is already in `out_dir` is skipped (outputs are
/// renamed into place, so a file under its name is whole); `on_frame(k, rendered)` is called
/// after each frame. `should_stop` is polled between frames, as in runJob.
struct RangeResult {
  bool completed = false;
  int rendered = 0, skipped = 0;
  int tables_built = 0, tables_loaded = 0;
  int tables_interpolated = 0;
  double render_ms = 0.0, table_ms = 0.0, total_ms = 0.0;
  nlohmann::json tables;  ///< as RunResult::tables
  [[nodiscard]] nlohmann::json toJson() const;
};
/// The tables of a job's frames, planned over all of them (render::planSequenceTables, node
/// tables kept in `table_cache` when given): the same plan however the frames are split
/// (resumed, dolly stops, cluster tasks), so that every frame writes the same bytes. The CPU
/// reference plans nothing.
[[nodiscard]] Expected<render::SequenceTables> planJobTables(
    const Job& job, const std::filesystem::path& table_cache);
/// A plan's report as the job result shows it.
[[nodiscard]] nlohmann::json tablePlanJson(const render::SweepReport& r);

[[nodiscard]] Expected<RangeResult> renderFrameRange(
    const Job& job, int begin, int end, const RunOptions& options,
    const std::function<void(int frame, bool rendered)>& on_frame = {});

/// Whether every output of frame k is in `dir`.
[[nodiscard]] bool frameOnDisk(const Job& job, const std::filesystem::path& dir, int k);

/// xxh3-64 of a file's content (16 hex digits), streamed.
[[nodiscard]] Expected<std::string> fileHash(const std::filesystem::path& path);

/// What a job's frames depend on in its panorama: the file's content hash, or the procedural
/// panorama's name.
[[nodiscard]] Expected<std::string> panoramaHash(const Job& job);

/// Removes temporaries left in `dir` by a run that was killed mid-write (.NAME.tmp-*). Only
/// while nothing else writes there.
void removeStaleTemporaries(const std::filesystem::path& dir);

/// Writes OUT/.checkpoint.json as runJob does: `frames_done` frames on disk, the movie done or
/// not. A later runJob of the same job on the same panorama resumes from it.
[[nodiscard]] Expected<void> writeRunCheckpoint(const Job& job, const std::filesystem::path& dir,
                                                int frames_done, bool movie_done);

/// Frame k's file name (frame_00042.png).
[[nodiscard]] std::string frameFileName(int k, std::string_view ext);

}  // namespace relcam::daemon
