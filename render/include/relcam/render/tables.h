#pragma once
// The tables frames read: one GPU table per metric, parameters and budget (built, or loaded from
// a cache directory), and for a sequence whose frames vary one metric parameter, a table sweep:
// tables at some of the sequence's values (nodes) and, between two nodes, their texel-wise mix,
// checked against a table built where the interpolation is worst (the middle value) and refined
// by bisection until it meets the budget. A sweep never builds more tables than the sequence has
// distinct values: where no mix can meet the budget, each value gets its own table, built as
// makeGpuTable builds it when its frame renders (the nodes are the only tables built ahead).

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/physics/aberration.h"
#include "relcam/physics/lut.h"
#include "relcam/physics/metric_params.h"
#include "relcam/render/view_map.h"

namespace relcam::render {

/// The GPU table for a metric within `budget_rad`: the closed form for flat space, otherwise an
/// adaptive aberration table at half the budget resampled for the GPU within the other half.
struct TableReport {
  std::string method;
  double table_ms = 0.0, resample_ms = 0.0;
  double table_error_rad = 0.0, gpu_error_rad = 0.0;
  int texels = 0;
  std::string param_hash;
  bool cached = false;        ///< the adaptive table came from the cache directory
  bool interpolated = false;  ///< a sweep's mix of two node tables (no build of its own)
  bool planned = false;       ///< from a sequence's plan: its cost is the plan's (SweepReport)
};
[[nodiscard]] Expected<GpuTable> makeGpuTable(const physics::MetricParams& params,
                                              physics::MapMethod method, double budget_rad,
                                              TableReport* report = nullptr);
/// The same, with the adaptive table kept in `cache_dir` (one LUT file per metric, parameters,
/// method and budget; docs/lut-format.md): loaded when present and valid, else built and saved
/// atomically. The resampled table is the same either way.
[[nodiscard]] Expected<GpuTable> makeGpuTable(const physics::MetricParams& params,
                                              physics::MapMethod method, double budget_rad,
                                              const std::filesystem::path& cache_dir,
                                              TableReport* report = nullptr);
/// The adaptive table makeGpuTable resamples (at budget_rad / 2), cached as it caches it; fills
/// the report's table fields.
[[nodiscard]] Expected<physics::AberrationTable> makeAberrationTable(
    const physics::MetricParams& params, physics::MapMethod method, double budget_rad,
    const std::filesystem::path& cache_dir, TableReport* report = nullptr);
/// The cache file name for a table: 16 hex digits of a hash of its parameters, ".lut".
[[nodiscard]] std::string tableCacheName(const physics::MetricParams& params,
                                         physics::MapMethod method, double budget_rad);

/// The metric parameters a sweep can run along: the names of MetricParams' fields.
[[nodiscard]] const std::vector<std::string>& sweepParameters();
/// The value of parameter `name` (one of sweepParameters()).
[[nodiscard]] double metricParameter(const physics::MetricParams& p, const std::string& name);
[[nodiscard]] physics::MetricParams withMetricParameter(physics::MetricParams p,
                                                        const std::string& name, double value);

/// What a sequence's tables cost, and how they were chosen.
struct SweepReport {
  /// "single" (one table for every frame), "closed form" (no table), "per-frame" (one table per
  /// distinct parameter set: frames vary more than one parameter, or no mix met the budget), or
  /// "interpolated" (a sweep served some values by mixing).
  std::string choice = "single";
  std::string parameter;  ///< the parameter that varies (per-frame and interpolated)
  double lo = 0.0, hi = 0.0;
  int distinct = 0;      ///< distinct tables the frames need
  int built = 0;         ///< tables built or loaded ahead (nodes); the rest build per frame
  int loaded = 0;        ///< of those, loaded from the cache directory
  int interpolated = 0;  ///< distinct values served by mixing two nodes
  int checks = 0;        ///< mixes measured against a table
  double build_ms = 0.0;
  /// The per-frame way: the nodes' mean time times the distinct values.
  double per_frame_estimate_ms = 0.0;
  double budget_rad = 0.0;
  double worst_check_rad = 0.0;  ///< largest accepted mix error, against budget_rad / 2
  std::string reason;            ///< why per-frame, when it is
  [[nodiscard]] std::string describe() const;
};

/// Tables for the values of one metric parameter across a sequence (see the file comment).
class TableSweep {
 public:
  struct Options {
    std::filesystem::path cache_dir;  ///< node tables are cached as makeGpuTable caches them
    /// Called after each node table with (nodes so far, distinct values).
    std::function<void(int, int)> progress;
  };
  /// `values`: the parameter's values in the frames (any order, repeats allowed); `base`: the
  /// other parameters. A mix is accepted when it is within budget_rad / 2 of the middle value's
  /// table (itself within budget_rad / 2), its ln ratio within kRatioBudget and its edges within
  /// budget_rad / 2.
  [[nodiscard]] static Expected<TableSweep> build(const physics::MetricParams& base,
                                                  const std::string& parameter,
                                                  std::vector<double> values,
                                                  physics::MapMethod method, double budget_rad,
                                                  const Options& options);
  /// The table of `params` (base with the parameter at one of build's values) for the sweep's
  /// method and budget, with its report; nullopt for anything else.
  [[nodiscard]] std::optional<GpuTable> at(const physics::MetricParams& params,
                                           physics::MapMethod method, double budget_rad,
                                           TableReport* report = nullptr) const;
  [[nodiscard]] const SweepReport& report() const { return report_; }

 private:
  struct Node {
    GpuTable gpu;
    TableReport report;
    std::vector<int> own_counts;  ///< its runs' texels as built alone (before a shared layout)
  };
  physics::MetricParams base_;
  physics::MapMethod method_ = physics::MapMethod::kAuto;
  double budget_rad_ = 0.0;
  std::string parameter_;
  std::vector<double> values_;  ///< sorted, distinct
  std::map<int, Node> nodes_;   ///< by index into values_
  /// Accepted spans [lo, hi] of value indices: values between two nodes inside one are mixed.
  std::vector<std::pair<int, int>> mixed_;
  [[nodiscard]] bool mixes(int lo, int hi) const;
  SweepReport report_;
};

/// The tables a sequence of frames (metric, map method and budget each) needs: a sweep when the
/// frames vary one parameter of one metric at one budget, else the plain per-set count.
struct SequenceTables {
  std::shared_ptr<const TableSweep> sweep;  ///< null: each frame builds its own
  SweepReport report;
};
struct SequenceFrameKey {
  physics::MetricParams metric;
  physics::MapMethod method = physics::MapMethod::kAuto;
  double budget_rad = 0.0;
};
[[nodiscard]] Expected<SequenceTables> planSequenceTables(
    const std::vector<SequenceFrameKey>& frames, const TableSweep::Options& options);

}  // namespace relcam::render
