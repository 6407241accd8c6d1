#include "relcam/render/tables.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <xxhash.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

namespace relcam::render {

using Clock = std::chrono::steady_clock;
namespace {
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
std::string hash16(const std::string& key) {
  return fmt::format("{:016x}", XXH3_64bits(key.data(), key.size()));
}
}  // namespace

std::string tableCacheName(const physics::MetricParams& params, physics::MapMethod method,
                           double budget_rad) {
  const std::string key = fmt::format("{}|{}|{:.17g}|lut-v1", params.describe(),
                                      physics::mapMethodName(method), budget_rad);
  return hash16(key) + ".lut";
}

Expected<physics::AberrationTable> makeAberrationTable(const physics::MetricParams& params,
                                                       physics::MapMethod method, double budget_rad,
                                                       const std::filesystem::path& cache_dir,
                                                       TableReport* report) {
  TableReport rep;
  const auto t0 = Clock::now();
  physics::LutBuildOptions bo;
  bo.budget_rad = budget_rad / 2.0;
  std::optional<physics::AberrationTable> table;
  const std::filesystem::path cache_file =
      cache_dir.empty() ? std::filesystem::path()
                        : cache_dir / tableCacheName(params, method, budget_rad);
  if (!cache_file.empty()) {
    std::error_code ec;
    if (std::filesystem::exists(cache_file, ec)) {
      auto loaded = physics::AberrationTable::load(cache_file);
      // A file that fails its own checks (torn, corrupt, another version) is rebuilt.
      if (loaded && loaded->info().params.describe() == params.describe() &&
          loaded->info().options.budget_rad == bo.budget_rad) {
        table.emplace(std::move(*loaded));
        rep.cached = true;
        // Its last use, for relcamd's least-recently-used pruning (daemon/cache.h).
        std::filesystem::last_write_time(cache_file, std::filesystem::file_time_type::clock::now(),
                                         ec);
      }
    }
  }
  if (!table) {
    const double tol = physics::toleranceForBudget(bo.budget_rad);
    auto map = physics::makeAberrationMap(params, method, tol);
    if (!map) return std::unexpected(map.error());
    auto built = physics::AberrationTable::build(**map, bo);
    if (!built) return std::unexpected(built.error());
    table.emplace(std::move(*built));
    if (!cache_file.empty()) {
      std::error_code ec;
      std::filesystem::create_directories(cache_dir, ec);
      if (auto ok = table->save(cache_file); !ok) return std::unexpected(ok.error());
    }
  }
  rep.table_ms = msSince(t0);
  rep.method = table->info().method;
  rep.table_error_rad = table->info().max_error_rad;
  rep.param_hash = table->info().param_hash;
  if (report) *report = rep;
  return std::move(*table);
}

Expected<GpuTable> makeGpuTable(const physics::MetricParams& params, physics::MapMethod method,
                                double budget_rad, TableReport* report) {
  return makeGpuTable(params, method, budget_rad, std::filesystem::path(), report);
}

Expected<GpuTable> makeGpuTable(const physics::MetricParams& params, physics::MapMethod method,
                                double budget_rad, const std::filesystem::path& cache_dir,
                                TableReport* report) {
  TableReport rep;
  if (params.kind == physics::MetricKind::kMinkowski) {
    rep.method = "closed-form (shader)";
    if (report) *report = rep;
    return specialRelativityGpuTable(params.beta);
  }
  auto table = makeAberrationTable(params, method, budget_rad, cache_dir, &rep);
  if (!table) return std::unexpected(table.error());
  const auto t0 = Clock::now();
  auto gpu = buildGpuTable(*table, budget_rad / 2.0);
  if (!gpu) return std::unexpected(gpu.error());
  rep.resample_ms = msSince(t0);
  rep.gpu_error_rad = gpu->max_error_rad;
  rep.texels = gpu->texelCount();
  if (report) *report = rep;
  return gpu;
}

// --- Sweeps ---------------------------------------------------------------------------------

const std::vector<std::string>& sweepParameters() {
  static const std::vector<std::string> names = {"beta", "r_obs", "a", "v", "sigma", "radius"};
  return names;
}

namespace {
double* parameterField(physics::MetricParams& p, const std::string& name) {
  if (name == "beta") return &p.beta;
  if (name == "r_obs") return &p.r_obs;
  if (name == "a") return &p.a;
  if (name == "v") return &p.v;
  if (name == "sigma") return &p.sigma;
  if (name == "radius") return &p.radius;
  return nullptr;
}
}  // namespace

double metricParameter(const physics::MetricParams& p, const std::string& name) {
  physics::MetricParams q = p;
  const double* f = parameterField(q, name);
  return f ? *f : 0.0;
}

physics::MetricParams withMetricParameter(physics::MetricParams p, const std::string& name,
                                          double value) {
  if (double* f = parameterField(p, name)) *f = value;
  return p;
}

std::string SweepReport::describe() const {
  if (choice == "single" || choice == "closed form") {
    return fmt::format("{}: {} table{} for every frame", choice, distinct,
                       distinct == 1 ? "" : "s");
  }
  if (parameter.empty() || choice == "per-frame") {
    std::string s =
        fmt::format("per-frame: {} distinct table{}", distinct, distinct == 1 ? "" : "s");
    if (!parameter.empty()) {
      s += fmt::format(
          " along {} in [{}, {}], one each; the sweep measured {} mix{} ({} table{} "
          "ahead, {:.0f} ms)",
          parameter, lo, hi, checks, checks == 1 ? "" : "es", built, built == 1 ? "" : "s",
          build_ms);
    }
    if (!reason.empty()) s += " (" + reason + ")";
    return s;
  }
  return fmt::format(
      "interpolated: {} distinct {} in [{}, {}]: {} table{} built, {} mixed from two (worst of {} "
      "checks {:.2g} rad, allowed {:.2g}), {:.0f} ms (one table each: about {:.0f} ms)",
      distinct, parameter, lo, hi, built, built == 1 ? "" : "s", interpolated, checks,
      worst_check_rad, budget_rad / 2.0, build_ms, per_frame_estimate_ms);
}

Expected<TableSweep> TableSweep::build(const physics::MetricParams& base,
                                       const std::string& parameter, std::vector<double> values,
                                       physics::MapMethod method, double budget_rad,
                                       const Options& options) {
  physics::MetricParams probe = base;
  if (parameterField(probe, parameter) == nullptr) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("no metric parameter '{}'", parameter));
  }
  if (base.kind == physics::MetricKind::kMinkowski) {
    return fail(ErrorCode::kInvalidArgument, "flat space has a closed form: nothing to sweep");
  }
  std::sort(values.begin(), values.end());
  values.erase(std::unique(values.begin(), values.end()), values.end());
  if (values.empty()) return fail(ErrorCode::kInvalidArgument, "a sweep needs values");
  TableSweep s;
  s.base_ = base;
  s.method_ = method;
  s.budget_rad_ = budget_rad;
  s.parameter_ = parameter;
  s.values_ = values;
  SweepReport& rep = s.report_;
  rep.parameter = parameter;
  rep.lo = values.front();
  rep.hi = values.back();
  rep.distinct = int(values.size());
  rep.budget_rad = budget_rad;
  const auto t0 = Clock::now();
  std::map<int, physics::AberrationTable> tables;  // nodes' adaptive tables (re-resampling)
  double node_ms = 0.0;

  // Node tables for value indices `ids`, on every core (each builds its own map).
  std::mutex progress_mutex;
  auto buildNodes = [&](std::vector<int> ids) -> Expected<void> {
    std::erase_if(ids, [&](int i) { return s.nodes_.count(i) != 0; });
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    if (ids.empty()) return {};
    struct Built {
      std::optional<physics::AberrationTable> table;
      Node node;
      double ms = 0.0;
      std::optional<Error> error;
    };
    std::vector<Built> out(ids.size());
    std::atomic<std::size_t> next{0};
    int done_before = int(s.nodes_.size());
    std::atomic<int> done{0};
    auto work = [&] {
      for (std::size_t j; (j = next.fetch_add(1)) < ids.size();) {
        Built& b = out[j];
        const auto tn = Clock::now();
        const physics::MetricParams p =
            withMetricParameter(base, parameter, values[std::size_t(ids[j])]);
        if (auto ok = p.validate(); !ok) {
          b.error = ok.error();
          continue;
        }
        auto table = makeAberrationTable(p, method, budget_rad, options.cache_dir, &b.node.report);
        if (!table) {
          b.error = table.error();
          continue;
        }
        const auto tr = Clock::now();
        auto gpu = buildGpuTable(*table, budget_rad / 2.0);
        if (!gpu) {
          b.error = gpu.error();
          continue;
        }
        b.node.report.resample_ms = msSince(tr);
        b.node.report.gpu_error_rad = gpu->max_error_rad;
        b.node.report.texels = gpu->texelCount();
        b.node.own_counts = gpuRunCounts(*gpu);
        b.node.gpu = std::move(*gpu);
        b.table.emplace(std::move(*table));
        b.ms = msSince(tn);
        if (options.progress) {
          std::lock_guard lock(progress_mutex);
          options.progress(done_before + ++done, rep.distinct);
        }
      }
    };
    const std::size_t threads =
        std::min<std::size_t>(ids.size(), std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (std::size_t t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
    for (std::thread& t : pool) t.join();
    for (std::size_t j = 0; j < ids.size(); ++j) {
      if (out[j].error) return std::unexpected(*out[j].error);
      node_ms += out[j].ms;
      if (out[j].node.report.cached) ++rep.loaded;
      tables.emplace(ids[j], std::move(*out[j].table));
      s.nodes_.emplace(ids[j], std::move(out[j].node));
    }
    return {};
  };
  // Resamples node i with at least `counts` texels a run (a layout shared with its neighbours).
  auto raiseTo = [&](int i, const std::vector<int>& counts) -> Expected<void> {
    Node& n = s.nodes_.at(i);
    if (gpuRunCounts(n.gpu) == counts) return {};
    auto gpu = buildGpuTable(tables.at(i), budget_rad / 2.0, counts);
    if (!gpu) return std::unexpected(gpu.error());
    n.gpu = std::move(*gpu);
    n.report.gpu_error_rad = n.gpu.max_error_rad;
    n.report.texels = n.gpu.texelCount();
    return {};
  };
  // One layout for nodes `ids` (their structures already match): the largest count of each run.
  auto unify = [&](const std::vector<int>& ids) -> Expected<bool> {
    for (int pass = 0; pass < 4; ++pass) {
      std::vector<int> counts = gpuRunCounts(s.nodes_.at(ids[0]).gpu);
      for (int i : ids) {
        const std::vector<int> c = gpuRunCounts(s.nodes_.at(i).gpu);
        for (std::size_t k = 0; k < counts.size() && k < c.size(); ++k) {
          counts[k] = std::max(counts[k], c[k]);
        }
      }
      bool same = true;
      for (int i : ids) {
        if (!raiseTo(i, counts)) return false;  // beyond the shader's texels: no mixing
        same = same && gpuRunCounts(s.nodes_.at(i).gpu) == counts;
      }
      if (same) return true;
    }
    return false;  // a run would not settle (a resample that stalls): no mixing
  };
  auto weight = [&](int lo, int hi, int i) {
    const double a = values[std::size_t(lo)], b = values[std::size_t(hi)];
    return (values[std::size_t(i)] - a) / (b - a);
  };
  // The value nearest the span's middle (not its middle index: keyframes ease, and a span of
  // unevenly spaced values checked at its middle index could leave a wide half unchecked).
  auto middle = [&](int lo, int hi) {
    const double half = 0.5 * (values[std::size_t(lo)] + values[std::size_t(hi)]);
    const auto it = std::lower_bound(values.begin() + lo + 1, values.begin() + hi, half);
    int m = int(it - values.begin());
    if (m > lo + 1 && half - values[std::size_t(m - 1)] < values[std::size_t(m)] - half) --m;
    return std::clamp(m, lo + 1, hi - 1);
  };
  // The narrowest span of three neighbouring values in [lo, hi] (the least a mix can serve).
  auto narrowestMix = [&](int lo, int hi) {
    double w = HUGE_VAL;
    for (int i = lo; i + 2 <= hi; ++i) {
      w = std::min(w, values[std::size_t(i + 2)] - values[std::size_t(i)]);
    }
    return w;
  };
  // Bisection over the value indices, a level at a time (each level's tables on every core): a
  // span whose middle value the ends' mix serves within the budget is accepted (every value
  // inside is then mixed from its nearest nodes); else each half is tried. Adjacent indices need
  // nothing more: both are nodes.
  const int last = int(values.size()) - 1;
  if (auto ok = buildNodes({0, last}); !ok) return std::unexpected(ok.error());
  std::vector<std::pair<int, int>> level;
  if (last > 1) level.emplace_back(0, last);
  while (!level.empty()) {
    std::vector<int> mids;
    for (const auto& [lo, hi] : level) mids.push_back(middle(lo, hi));
    if (auto ok = buildNodes(mids); !ok) return std::unexpected(ok.error());
    std::vector<std::pair<int, int>> next;
    for (const auto& [lo, hi] : level) {
      const int m = middle(lo, hi);
      bool good = false;
      double worse = -1.0;  // the failed mix's error over its allowance (< 0: not measured)
      const GpuTable &a = s.nodes_.at(lo).gpu, &b = s.nodes_.at(hi).gpu, &c = s.nodes_.at(m).gpu;
      if (sameGpuLayout(a, b, false) && sameGpuLayout(a, c, false)) {
        auto settled = unify({lo, m, hi});
        if (!settled) return std::unexpected(settled.error());
        if (*settled) {
          const GpuTable mix =
              mixGpuTables(s.nodes_.at(lo).gpu, s.nodes_.at(hi).gpu, weight(lo, hi, m));
          const GpuTableError e = measureGpuTable(mix, tables.at(m));
          ++rep.checks;
          worse = std::max({e.direction_rad / (budget_rad / 2.0),
                            e.log_ratio / physics::kRatioBudget, e.edge_rad / (budget_rad / 2.0)});
          good = worse <= 1.0;
          if (good) rep.worst_check_rad = std::max(rep.worst_check_rad, e.direction_rad);
        }
      }
      if (good) {
        s.mixed_.emplace_back(lo, hi);
        continue;
      }
      // A mix's error falls as the square of its span: when one within the budget would be
      // narrower than any three neighbouring values here, no mix can serve a value. Every value
      // inside then renders from its own table, built when its frame renders (a run of a few
      // frames builds only theirs).
      const double span = values[std::size_t(hi)] - values[std::size_t(lo)];
      if (worse >= 0.0 && span / std::sqrt(worse) < narrowestMix(lo, hi)) continue;
      if (m - lo > 1) next.emplace_back(lo, m);
      if (hi - m > 1) next.emplace_back(m, hi);
    }
    level = std::move(next);
  }
  // Later spans may have raised a shared node's layout: each chain of mixed neighbours takes
  // the largest count of each run (finer runs only lower a mix's error). A chain that cannot
  // share one layout (a run beyond the shader's texels) mixes nothing: its values get their own
  // tables.
  {
    std::vector<std::vector<int>> chains;
    for (auto it = s.nodes_.begin(); it != s.nodes_.end(); ++it) {
      const auto nx = std::next(it);
      if (nx == s.nodes_.end() || !s.mixes(it->first, nx->first)) continue;
      if (chains.empty() || chains.back().back() != it->first) chains.push_back({it->first});
      chains.back().push_back(nx->first);
    }
    for (const std::vector<int>& chain : chains) {
      bool shared = unify(chain).value_or(false);
      for (std::size_t k = 0; shared && k + 1 < chain.size(); ++k) {
        shared = sameGpuLayout(s.nodes_.at(chain[k]).gpu, s.nodes_.at(chain[k + 1]).gpu);
      }
      if (shared) continue;
      std::erase_if(s.mixed_, [&](const std::pair<int, int>& span) {
        return span.first >= chain.front() && span.second <= chain.back();
      });
    }
  }
  // A node resampled finer than its own build renders other bytes: its hash says so.
  for (auto& [i, n] : s.nodes_) {
    if (n.gpu.texelCount() != n.report.texels) {
      n.report.texels = n.gpu.texelCount();
    }
    const std::vector<int> counts = gpuRunCounts(n.gpu);
    if (n.own_counts != counts) {
      n.report.param_hash =
          hash16(fmt::format("{}|texels {}", n.report.param_hash, fmt::join(counts, ",")));
    }
  }
  rep.built = int(s.nodes_.size());
  for (auto it = s.nodes_.begin(); std::next(it) != s.nodes_.end(); ++it) {
    const int lo = it->first, hi = std::next(it)->first;
    if (s.mixes(lo, hi)) rep.interpolated += hi - lo - 1;
  }
  rep.build_ms = msSince(t0);
  rep.per_frame_estimate_ms = node_ms / rep.built * rep.distinct;
  rep.choice = rep.interpolated > 0 ? "interpolated" : "per-frame";
  if (rep.interpolated == 0 && rep.distinct > 2) rep.reason = "no mix of two met the budget";
  return s;
}

bool TableSweep::mixes(int lo, int hi) const {
  if (hi - lo <= 1) return false;
  for (const auto& [a, b] : mixed_) {
    if (a <= lo && hi <= b) return true;
  }
  return false;
}

std::optional<GpuTable> TableSweep::at(const physics::MetricParams& params,
                                       physics::MapMethod method, double budget_rad,
                                       TableReport* report) const {
  if (method != method_ || budget_rad != budget_rad_) return std::nullopt;
  const double p = metricParameter(params, parameter_);
  if (withMetricParameter(base_, parameter_, p).describe() != params.describe()) {
    return std::nullopt;
  }
  const auto it = std::lower_bound(values_.begin(), values_.end(), p);
  if (it == values_.end() || *it != p) return std::nullopt;
  const int i = int(it - values_.begin());
  if (const auto n = nodes_.find(i); n != nodes_.end()) {
    if (report) {
      *report = n->second.report;
      report->planned = true;
    }
    return n->second.gpu;
  }
  const auto hi = nodes_.upper_bound(i);
  if (hi == nodes_.begin() || hi == nodes_.end()) return std::nullopt;
  const auto lo = std::prev(hi);
  if (!mixes(lo->first, hi->first) || !sameGpuLayout(lo->second.gpu, hi->second.gpu)) {
    return std::nullopt;  // its own table (makeGpuTable)
  }
  const double a = values_[std::size_t(lo->first)], b = values_[std::size_t(hi->first)];
  const double w = (p - a) / (b - a);
  GpuTable t = mixGpuTables(lo->second.gpu, hi->second.gpu, w);
  if (report) {
    TableReport r;
    r.method = lo->second.report.method + " (sweep mix)";
    r.interpolated = true;
    r.planned = true;
    r.table_error_rad =
        std::max(lo->second.report.table_error_rad, hi->second.report.table_error_rad);
    r.gpu_error_rad = t.max_error_rad;
    r.texels = t.texelCount();
    r.param_hash = hash16(fmt::format("{}|{}|{:.17g}", lo->second.report.param_hash,
                                      hi->second.report.param_hash, w));
    *report = r;
  }
  return t;
}

Expected<SequenceTables> planSequenceTables(const std::vector<SequenceFrameKey>& frames,
                                            const TableSweep::Options& options) {
  SequenceTables out;
  SweepReport& rep = out.report;
  if (frames.empty()) return out;
  std::set<std::string> keys;
  for (const SequenceFrameKey& f : frames) {
    keys.insert(tableCacheName(f.metric, f.method, f.budget_rad));
  }
  rep.distinct = int(keys.size());
  const SequenceFrameKey& first = frames.front();
  if (std::all_of(frames.begin(), frames.end(), [](const SequenceFrameKey& f) {
        return f.metric.kind == physics::MetricKind::kMinkowski;
      })) {
    rep.choice = "closed form";
    return out;
  }
  if (keys.size() == 1) return out;  // "single"
  // Which parameters vary, with everything else (kind, method, budget) fixed?
  std::set<std::string> varying;
  bool comparable = true;
  for (const SequenceFrameKey& f : frames) {
    if (f.metric.kind != first.metric.kind || f.method != first.method ||
        f.budget_rad != first.budget_rad) {
      comparable = false;
      break;
    }
    for (const std::string& name : sweepParameters()) {
      if (metricParameter(f.metric, name) != metricParameter(first.metric, name)) {
        varying.insert(name);
      }
    }
  }
  rep.choice = "per-frame";
  if (!comparable) {
    rep.reason = "the frames differ in metric, map method or budget";
    return out;
  }
  if (varying.size() != 1) {
    rep.reason = fmt::format("the frames vary {} metric parameters", varying.size());
    return out;
  }
  const std::string name = *varying.begin();
  rep.parameter = name;
  std::vector<double> values;
  for (const SequenceFrameKey& f : frames) values.push_back(metricParameter(f.metric, name));
  auto sweep = TableSweep::build(first.metric, name, std::move(values), first.method,
                                 first.budget_rad, options);
  if (!sweep) return std::unexpected(sweep.error());
  out.report = sweep->report();
  out.sweep = std::make_shared<const TableSweep>(std::move(*sweep));
  return out;
}

}  // namespace relcam::render
