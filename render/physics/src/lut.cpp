#include "relcam/physics/lut.h"

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <numbers>

#include "relcam/common/atomic_file.h"

namespace relcam::physics {

static_assert(std::endian::native == std::endian::little, "the LUT format is little-endian");

namespace {

constexpr double kPi = std::numbers::pi;
constexpr char kMagic[8] = {'R', 'E', 'L', 'C', 'A', 'M', 'L', 'T'};
constexpr std::size_t kPrefixBytes = 48;
constexpr std::size_t kSegmentBytes = 32;
constexpr std::size_t kSampleBytes = 8 * sizeof(double);
constexpr std::uint64_t kMaxSegments = 64;
constexpr std::uint64_t kMaxSamples = std::uint64_t{1} << 24;
constexpr std::uint32_t kMaxHeaderBytes = 1u << 20;
constexpr int kInitialSamples = 17;  // per escaped segment, uniform in x
constexpr double kDerivStep = 2e-4;  // central-difference step in x for Hermite derivatives
constexpr double kMinWidth = 1e-13;  // intervals narrower than this (rad) are not split

double thetaOf(const LutSegment& s, double x) { return s.log_coord ? s.end - std::exp(-x) : x; }
double coordOf(const LutSegment& s, double theta) {
  return s.log_coord ? -std::log(s.end - theta) : theta;
}
double dThetaDx(const LutSegment& s, double x) { return s.log_coord ? std::exp(-x) : 1.0; }

struct Value {
  double src, phi, lr;
};

/// Fritsch-Carlson: scale the end slopes so the cubic stays monotone on monotone data.
void limitMonotone(double delta, double& m0, double& m1) {
  if (delta == 0.0) {
    m0 = m1 = 0.0;
    return;
  }
  const double a = m0 / delta, b = m1 / delta;
  if (a < 0.0) m0 = 0.0;
  if (b < 0.0) m1 = 0.0;
  const double s = a * a + b * b;
  if (s > 9.0) {
    const double tau = 3.0 / std::sqrt(s);
    m0 = tau * a * delta;
    m1 = tau * b * delta;
  }
}

/// Interpolated value and d(src)/dx at x between samples a and b.
Value interpolate(const LutSample& a, const LutSample& b, double x, Interpolation mode,
                  double* dsrc_dx) {
  const double h = b.x - a.x;
  const double t = (x - a.x) / h;
  if (mode == Interpolation::kLinear) {
    if (dsrc_dx != nullptr) *dsrc_dx = (b.theta_src - a.theta_src) / h;
    return {a.theta_src + t * (b.theta_src - a.theta_src),
            a.delta_phi + t * (b.delta_phi - a.delta_phi),
            a.log_ratio + t * (b.log_ratio - a.log_ratio)};
  }
  const double t2 = t * t, t3 = t2 * t;
  const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + t, h01 = -2 * t3 + 3 * t2,
               h11 = t3 - t2;
  auto herm = [&](double y0, double m0, double y1, double m1) {
    return h00 * y0 + h10 * h * m0 + h01 * y1 + h11 * h * m1;
  };
  double m0 = a.d_src, m1 = b.d_src;
  limitMonotone((b.theta_src - a.theta_src) / h, m0, m1);
  if (dsrc_dx != nullptr) {
    const double d00 = (6 * t2 - 6 * t) / h, d10 = 3 * t2 - 4 * t + 1, d01 = (-6 * t2 + 6 * t) / h,
                 d11 = 3 * t2 - 2 * t;
    *dsrc_dx = d00 * a.theta_src + d10 * m0 + d01 * b.theta_src + d11 * m1;
  }
  return {herm(a.theta_src, m0, b.theta_src, m1), herm(a.delta_phi, a.d_phi, b.delta_phi, b.d_phi),
          herm(a.log_ratio, a.d_log_ratio, b.log_ratio, b.d_log_ratio)};
}

class Builder {
 public:
  Builder(const AberrationMap& map, const LutBuildOptions& o) : map_(map), o_(o) {}

  RayResult eval(double theta) {
    ++evals_;
    return map_.eval(theta);
  }
  /// Many independent rays at once (the map may integrate them in lanes).
  std::vector<RayResult> evalMany(const std::vector<double>& theta) {
    evals_ += theta.size();
    std::vector<RayResult> out(theta.size());
    map_.evalMany(theta, out);
    return out;
  }
  [[nodiscard]] std::uint64_t evaluations() const { return evals_; }

  /// Sample at x; derivatives by central (or one-sided at segment ends) differences. The ray at
  /// x (unless known) and the two derivative probes go in one batch.
  Expected<LutSample> sample(const LutSegment& seg, double x, bool derivs, double x_lo, double x_hi,
                             const RayResult* known = nullptr) {
    const double th = thetaOf(seg, x);
    const double h = kDerivStep * std::max(1.0, std::abs(x) * 0.1);
    const bool central = x - h >= x_lo && x + h <= x_hi;
    const double sg = (x - h < x_lo) ? 1.0 : -1.0;  // one-sided into the segment
    const double xp1 = central ? x + h : x + sg * h, xp2 = central ? x - h : x + sg * 2 * h;
    std::vector<double> rays;
    if (known == nullptr) rays.push_back(th);
    if (derivs) {
      rays.push_back(thetaOf(seg, xp1));
      rays.push_back(thetaOf(seg, xp2));
    }
    const std::vector<RayResult> got = evalMany(rays);
    const RayResult r = known != nullptr ? *known : got[0];
    if (!r.escaped()) {
      return fail(ErrorCode::kNumerical,
                  fmt::format("ray at theta_obs={:.17g} inside an escaped segment [{:.17g}, "
                              "{:.17g}] did not escape ({})",
                              th, seg.begin, seg.end, rayStatusName(r.status)));
    }
    LutSample s;
    s.x = x;
    s.theta_obs = th;
    s.theta_src = r.theta_src;
    s.delta_phi = r.delta_phi;
    s.log_ratio = std::log(r.freq_ratio);
    if (!derivs) return s;
    auto at = [&](std::size_t k, double xx) -> Expected<Value> {
      const RayResult& q = got[(known == nullptr ? 1 : 0) + k];
      if (!q.escaped()) {
        return fail(
            ErrorCode::kNumerical,
            fmt::format("derivative probe at theta_obs={:.17g} did not escape", thetaOf(seg, xx)));
      }
      return Value{q.theta_src, q.delta_phi, std::log(q.freq_ratio)};
    };
    const Value v0{s.theta_src, s.delta_phi, s.log_ratio};
    auto p1 = at(0, xp1), p2 = at(1, xp2);
    if (!p1) return std::unexpected(p1.error());
    if (!p2) return std::unexpected(p2.error());
    if (central) {
      s.d_src = (p1->src - p2->src) / (2 * h);
      s.d_phi = (p1->phi - p2->phi) / (2 * h);
      s.d_log_ratio = (p1->lr - p2->lr) / (2 * h);
    } else {
      s.d_src = sg * (-3 * v0.src + 4 * p1->src - p2->src) / (2 * h);
      s.d_phi = sg * (-3 * v0.phi + 4 * p1->phi - p2->phi) / (2 * h);
      s.d_log_ratio = sg * (-3 * v0.lr + 4 * p1->lr - p2->lr) / (2 * h);
    }
    return s;
  }

  /// Error of the interpolant at x relative to the budgets (<= 1 passes); also returns the ray.
  double relError(const LutSample& a, const LutSample& b, double x, const RayResult& r,
                  double* abs_err, double* ratio_err) const {
    if (!r.escaped()) return std::numeric_limits<double>::infinity();
    const Value p = interpolate(a, b, x, o_.interpolation, nullptr);
    const double e = std::max(std::abs(p.src - r.theta_src), std::abs(p.phi - r.delta_phi));
    const double er = std::abs(p.lr - std::log(r.freq_ratio));
    if (abs_err != nullptr) *abs_err = e;
    if (ratio_err != nullptr) *ratio_err = er;
    return std::max(e / o_.budget_rad, er / kRatioBudget);
  }

  Expected<void> refine(const LutSegment& seg, const LutSample& a, const LutSample& b, int depth,
                        double x_lo, double x_hi, std::vector<LutSample>& out) {
    if (depth > 48 || std::abs(b.theta_obs - a.theta_obs) < kMinWidth) return {};
    const double xm = 0.5 * (a.x + b.x);
    const RayResult r = eval(thetaOf(seg, xm));
    if (relError(a, b, xm, r, nullptr, nullptr) <= 0.5) return {};
    auto m = sample(seg, xm, o_.interpolation == Interpolation::kCubic, x_lo, x_hi, &r);
    if (!m) return std::unexpected(m.error());
    if (auto e = refine(seg, a, *m, depth + 1, x_lo, x_hi, out); !e) return e;
    out.push_back(*m);
    if (out.size() > o_.max_samples) {
      return fail(ErrorCode::kNumerical,
                  fmt::format("table needs more than {} samples for budget {:.3g} rad",
                              o_.max_samples, o_.budget_rad));
    }
    return refine(seg, *m, b, depth + 1, x_lo, x_hi, out);
  }

  /// Samples uniform in x.
  Expected<std::vector<LutSample>> uniform(const LutSegment& seg, double x0, double x1, int n) {
    std::vector<LutSample> v;
    v.reserve(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      const double x = i == n - 1 ? x1 : x0 + (x1 - x0) * i / (n - 1);
      auto s = sample(seg, x, o_.interpolation == Interpolation::kCubic, x0, x1);
      if (!s) return std::unexpected(s.error());
      v.push_back(*s);
    }
    return v;
  }

  /// Checks every interval at t = 1/3 and 2/3. With `fix`, failing intervals get both check
  /// points as new samples. Returns the number of failures.
  Expected<int> check(const LutSegment& seg, std::vector<LutSample>& v, double x0, double x1,
                      bool fix) {
    int failures = 0;
    std::vector<LutSample> added;
    // Every check point of the pass in one batch: they are independent rays.
    std::vector<std::size_t> at;  // the intervals checked
    std::vector<double> xs_all, th_all;
    for (std::size_t i = 0; i + 1 < v.size(); ++i) {
      if (std::abs(v[i + 1].theta_obs - v[i].theta_obs) < kMinWidth) continue;
      at.push_back(i);
      for (int j = 0; j < 2; ++j) {
        xs_all.push_back(v[i].x + (v[i + 1].x - v[i].x) * (j + 1) / 3.0);
        th_all.push_back(thetaOf(seg, xs_all.back()));
      }
    }
    const std::vector<RayResult> rs_all = evalMany(th_all);
    for (std::size_t n = 0; n < at.size(); ++n) {
      const std::size_t i = at[n];
      bool bad = false;
      double xs[2];
      RayResult rs[2];
      for (int j = 0; j < 2; ++j) {
        xs[j] = xs_all[2 * n + j];
        rs[j] = rs_all[2 * n + j];
        ++check_points_;
        double e = 0, er = 0;
        const double rel = relError(v[i], v[i + 1], xs[j], rs[j], &e, &er);
        if (rel > 1.0) bad = true;
        if (std::isfinite(rel)) {
          max_err_ = std::max(max_err_, e);
          max_ratio_err_ = std::max(max_ratio_err_, er);
        } else {
          max_err_ = std::numeric_limits<double>::infinity();
        }
      }
      if (bad) {
        ++failures;
        if (fix) {
          for (int j = 0; j < 2; ++j) {
            auto s = sample(seg, xs[j], o_.interpolation == Interpolation::kCubic, x0, x1, &rs[j]);
            if (!s) return std::unexpected(s.error());
            added.push_back(*s);
          }
        }
      }
    }
    if (!added.empty()) {
      v.insert(v.end(), added.begin(), added.end());
      std::sort(v.begin(), v.end(), [](const auto& p, const auto& q) { return p.x < q.x; });
    }
    return failures;
  }

  void resetCheckStats() {
    max_err_ = 0;
    max_ratio_err_ = 0;
    check_points_ = 0;
  }
  [[nodiscard]] double maxError() const { return max_err_; }
  [[nodiscard]] double maxRatioError() const { return max_ratio_err_; }
  [[nodiscard]] std::uint32_t checkPoints() const { return check_points_; }

 private:
  const AberrationMap& map_;
  const LutBuildOptions& o_;
  std::uint64_t evals_ = 0;
  double max_err_ = 0, max_ratio_err_ = 0;
  std::uint32_t check_points_ = 0;
};

/// Segment coordinate range for an escaped segment.
void coordRange(const LutSegment& seg, double& x0, double& x1) {
  x0 = coordOf(seg, seg.begin);
  x1 = seg.log_coord ? coordOf(seg, seg.end - std::max(kEdgeGuard, 4e-16 * seg.end))
                     : coordOf(seg, seg.end);
}

std::string utcNow() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  return fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", fmt::gmtime(t));
}

}  // namespace

std::string_view interpolationName(Interpolation i) {
  return i == Interpolation::kLinear ? "linear" : "cubic";
}
std::string_view samplingName(Sampling s) {
  return s == Sampling::kAdaptive ? "adaptive" : "uniform";
}

double toleranceForBudget(double budget_rad) { return std::clamp(1e-4 * budget_rad, 1e-13, 1e-9); }

double pixelBudgetToRadians(double px, double fov_deg, int width) {
  return px * (fov_deg * kPi / 180.0) / width;
}

std::string lutParamHash(const MetricParams& p, std::string_view method, double tolerance,
                         const LutBuildOptions& o) {
  const std::string key =
      fmt::format("relcam-lut v{}|{}|{}|tol={:.17g}|budget={:.17g}|{}|{}",
                  AberrationTable::kFormatVersion, p.describe(), method, tolerance, o.budget_rad,
                  interpolationName(o.interpolation), samplingName(o.sampling));
  return fmt::format("{:016x}", XXH3_64bits(key.data(), key.size()));
}

Expected<AberrationTable> AberrationTable::build(const AberrationMap& map,
                                                 const LutBuildOptions& o) {
  if (!(o.budget_rad > 0.0 && o.budget_rad < 1.0)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("error budget {} rad must lie in (0, 1)", o.budget_rad));
  }
  const auto t_start = std::chrono::steady_clock::now();
  Builder B(map, o);
  AberrationTable table;

  // 1. Statuses on a coarse grid; edges between differing neighbours by bisection (or the
  //    closed-form critical angle where the map has one).
  constexpr int kGrid = 65;
  std::vector<double> th(kGrid);
  std::vector<RayStatus> st(kGrid);
  for (int i = 0; i < kGrid; ++i) th[i] = kPi * i / (kGrid - 1);
  {
    const std::vector<RayResult> rs = B.evalMany(th);
    for (int i = 0; i < kGrid; ++i) st[i] = rs[static_cast<std::size_t>(i)].status;
  }
  const std::optional<double> tc = map.criticalAngle();
  std::vector<LutSegment> segs;
  LutSegment cur;
  cur.begin = 0.0;
  cur.status = st[0];
  for (int i = 1; i < kGrid; ++i) {
    if (st[i] == cur.status) continue;
    double lo = th[i - 1], hi = th[i];
    if (tc && *tc > lo && *tc <= hi && cur.status == RayStatus::kEscaped) {
      lo = hi = *tc;
    } else {
      // To well inside the edge guard band: samples stop kEdgeGuard short of `hi`.
      for (int it = 0; it < 200 && hi - lo > 0.25 * kEdgeGuard; ++it) {
        const double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi) break;
        (B.eval(mid).status == cur.status ? lo : hi) = mid;
      }
    }
    cur.end = hi;
    segs.push_back(cur);
    cur = LutSegment{};
    cur.begin = hi;
    cur.status = st[i];
  }
  cur.end = kPi;
  segs.push_back(cur);
  if (segs.size() > kMaxSegments) {
    return fail(ErrorCode::kNumerical,
                fmt::format("{} status segments: map too irregular", segs.size()));
  }

  // 2. Samples in every escaped segment. The last check round of a segment runs over its final
  // samples, so its figures are the table's self-check (recorded in the header).
  double max_err = 0.0, max_ratio_err = 0.0;
  std::uint32_t check_points = 0;
  for (std::size_t k = 0; k < segs.size(); ++k) {
    LutSegment& seg = segs[k];
    if (seg.status != RayStatus::kEscaped) continue;
    // Every segment that ends at an edge is sampled in the log coordinate, which stops
    // kEdgeGuard short of it; this includes an edge at pi itself (the warp just above v = 1 is
    // trapped at theta_obs = pi only).
    seg.log_coord = (k + 1 < segs.size()) ? 1 : 0;
    double x0, x1;
    coordRange(seg, x0, x1);
    if (!(x1 > x0)) continue;
    std::vector<LutSample> v;
    if (o.sampling == Sampling::kAdaptive) {
      auto init = B.uniform(seg, x0, x1, kInitialSamples);
      if (!init) return std::unexpected(init.error());
      v.push_back(init->front());
      for (std::size_t i = 0; i + 1 < init->size(); ++i) {
        if (auto e = B.refine(seg, (*init)[i], (*init)[i + 1], 0, x0, x1, v); !e) {
          return std::unexpected(e.error());
        }
        v.push_back((*init)[i + 1]);
      }
      for (int round = 0; round < 12; ++round) {
        B.resetCheckStats();
        auto f = B.check(seg, v, x0, x1, true);
        if (!f) return std::unexpected(f.error());
        if (*f == 0) break;
        if (v.size() > o.max_samples) return fail(ErrorCode::kNumerical, "table too large");
      }
    } else {
      for (int n = 16;; n *= 2) {
        if (static_cast<std::uint32_t>(n) > o.max_samples) {
          return fail(ErrorCode::kNumerical,
                      fmt::format("uniform table needs more than {} samples", o.max_samples));
        }
        auto u = B.uniform(seg, x0, x1, n);
        if (!u) return std::unexpected(u.error());
        v = std::move(*u);
        B.resetCheckStats();
        auto f = B.check(seg, v, x0, x1, false);
        if (!f) return std::unexpected(f.error());
        if (*f == 0) break;
      }
    }
    max_err = std::max(max_err, B.maxError());
    max_ratio_err = std::max(max_ratio_err, B.maxRatioError());
    check_points += B.checkPoints();
    seg.first = static_cast<std::uint32_t>(table.samples_.size());
    seg.count = static_cast<std::uint32_t>(v.size());
    table.samples_.insert(table.samples_.end(), v.begin(), v.end());
  }
  table.segments_ = std::move(segs);
  LutInfo& info = table.info_;
  info.params = map.params();
  info.method = map.method();
  info.tolerance = map.tolerance();
  info.options = o;
  info.evaluations = B.evaluations();
  info.check_points = check_points;
  info.max_error_rad = max_err;
  info.max_ratio_error = max_ratio_err;
  info.build_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_start).count();
  info.param_hash = lutParamHash(info.params, info.method, info.tolerance, o);
  info.created_utc = utcNow();
  if (!(info.max_error_rad <= o.budget_rad) || !(info.max_ratio_error <= kRatioBudget)) {
    return fail(ErrorCode::kNumerical,
                fmt::format("table check failed: max error {:.3g} rad (budget {:.3g}), ln-ratio "
                            "error {:.3g} (budget {:.3g})",
                            info.max_error_rad, o.budget_rad, info.max_ratio_error, kRatioBudget));
  }
  return table;
}

RayResult AberrationTable::eval(double theta_obs) const {
  if (!(theta_obs >= 0.0 && theta_obs <= kPi)) return RayResult::notEscaped(RayStatus::kTrapped);
  const LutSegment* seg = &segments_.back();
  for (const LutSegment& s : segments_) {
    if (theta_obs < s.end) {
      seg = &s;
      break;
    }
  }
  if (seg->status != RayStatus::kEscaped || seg->count < 2) {
    return RayResult::notEscaped(seg->status == RayStatus::kEscaped ? RayStatus::kTrapped
                                                                    : seg->status);
  }
  const LutSample* first = samples_.data() + seg->first;
  const LutSample* last = first + seg->count;
  const double x = coordOf(*seg, std::min(theta_obs, std::nextafter(seg->end, 0.0)));
  const LutSample* hi =
      std::upper_bound(first, last, x, [](double v, const LutSample& s) { return v < s.x; });
  if (hi == first) ++hi;
  if (hi == last) --hi;  // beyond the last sample: extrapolate the last interval (edge guard)
  const LutSample& a = *(hi - 1);
  const LutSample& b = *hi;
  RayResult r;
  r.status = RayStatus::kEscaped;
  double dsrc_dx = 0.0;
  Interpolation mode = info_.options.interpolation;
  if (x > b.x) mode = Interpolation::kLinear;  // linear extrapolation in x toward the edge
  const Value v = interpolate(a, b, x, mode, &dsrc_dx);
  r.theta_src = v.src;
  r.delta_phi = v.phi;
  r.freq_ratio = std::exp(v.lr);
  r.slope = dsrc_dx / dThetaDx(*seg, x);
  return r;
}

std::string AberrationTable::headerJson(int indent) const {
  using nlohmann::json;
  const LutInfo& i = info_;
  json j;
  j["format"] = "relcam-lut";
  j["version"] = kFormatVersion;
  j["metric"] = std::string(metricKindName(i.params.kind));
  j["params"] = {{"beta", i.params.beta}, {"r_obs", i.params.r_obs}, {"a", i.params.a},
                 {"v", i.params.v},       {"sigma", i.params.sigma}, {"radius", i.params.radius}};
  j["description"] = i.params.describe();
  j["method"] = i.method;
  j["tolerance"] = i.tolerance;
  j["budget_rad"] = i.options.budget_rad;
  j["budget_px"] = i.options.budget_px;
  j["fov_deg"] = i.options.fov_deg;
  j["width"] = i.options.width;
  j["interpolation"] = std::string(interpolationName(i.options.interpolation));
  j["sampling"] = std::string(samplingName(i.options.sampling));
  j["ratio_budget"] = kRatioBudget;
  j["edge_guard_rad"] = kEdgeGuard;
  j["samples"] = samples_.size();
  j["evaluations"] = i.evaluations;
  j["check_points"] = i.check_points;
  j["max_error_rad"] = i.max_error_rad;
  j["max_ln_ratio_error"] = i.max_ratio_error;
  j["build_ms"] = i.build_ms;
  j["param_hash"] = i.param_hash;
  j["created_utc"] = i.created_utc;
  json segs = json::array();
  for (const LutSegment& s : segments_) {
    segs.push_back({{"begin", s.begin},
                    {"end", s.end},
                    {"status", std::string(rayStatusName(s.status))},
                    {"coordinate", s.log_coord ? "-ln(end - theta_obs)" : "theta_obs"},
                    {"samples", s.count}});
  }
  j["segments"] = segs;
  return j.dump(indent);
}

std::vector<std::byte> AberrationTable::serialize() const {
  const std::string hdr = headerJson(-1);
  const std::size_t total =
      kPrefixBytes + hdr.size() + kSegmentBytes * segments_.size() + kSampleBytes * samples_.size();
  std::vector<std::byte> out(total);
  std::byte* p = out.data();
  auto put = [&p](const void* src, std::size_t n) {
    std::memcpy(p, src, n);
    p += n;
  };
  put(kMagic, 8);
  const std::uint32_t version = kFormatVersion, hbytes = static_cast<std::uint32_t>(hdr.size());
  const std::uint64_t nseg = segments_.size(), nsamp = samples_.size(), zero = 0;
  put(&version, 4);
  put(&hbytes, 4);
  put(&nseg, 8);
  put(&nsamp, 8);
  std::byte* hash_at = p;
  put(&zero, 8);  // hash, filled below
  put(&zero, 8);  // reserved
  put(hdr.data(), hdr.size());
  for (const LutSegment& s : segments_) {
    const std::uint8_t status = static_cast<std::uint8_t>(s.status), pad[6] = {};
    put(&s.begin, 8);
    put(&s.end, 8);
    put(&s.first, 4);
    put(&s.count, 4);
    put(&status, 1);
    put(&s.log_coord, 1);
    put(pad, 6);
  }
  for (const LutSample& s : samples_) {
    const double d[8] = {s.x,         s.theta_obs, s.theta_src, s.delta_phi,
                         s.log_ratio, s.d_src,     s.d_phi,     s.d_log_ratio};
    put(d, sizeof d);
  }
  const std::uint64_t h = XXH3_64bits(out.data() + kPrefixBytes, total - kPrefixBytes);
  std::memcpy(hash_at, &h, 8);
  return out;
}

Expected<AberrationTable> AberrationTable::parse(std::span<const std::byte> bytes) {
  auto corrupt = [](std::string m) { return fail(ErrorCode::kCorrupt, std::move(m)); };
  if (bytes.size() < kPrefixBytes) {
    return corrupt(fmt::format("file is {} bytes, shorter than the {}-byte prefix", bytes.size(),
                               kPrefixBytes));
  }
  const std::byte* p = bytes.data();
  auto get = [&p](void* dst, std::size_t n) {
    std::memcpy(dst, p, n);
    p += n;
  };
  char magic[8];
  get(magic, 8);
  if (std::memcmp(magic, kMagic, 8) != 0) return corrupt("not a relcam LUT (bad magic)");
  std::uint32_t version = 0, hbytes = 0;
  std::uint64_t nseg = 0, nsamp = 0, hash = 0, reserved = 0;
  get(&version, 4);
  get(&hbytes, 4);
  get(&nseg, 8);
  get(&nsamp, 8);
  get(&hash, 8);
  get(&reserved, 8);
  if (reserved != 0) return corrupt("reserved prefix field is not zero");
  if (version != kFormatVersion) {
    return fail(ErrorCode::kUnsupported, fmt::format("LUT format version {} (this build reads {})",
                                                     version, kFormatVersion));
  }
  if (hbytes > kMaxHeaderBytes || nseg == 0 || nseg > kMaxSegments || nsamp > kMaxSamples) {
    return corrupt(fmt::format("implausible sizes: header {} bytes, {} segments, {} samples",
                               hbytes, nseg, nsamp));
  }
  const std::uint64_t expect = kPrefixBytes + hbytes + kSegmentBytes * nseg + kSampleBytes * nsamp;
  if (bytes.size() != expect) {
    return corrupt(
        fmt::format("file is {} bytes but its header describes {} (truncated or "
                    "padded)",
                    bytes.size(), expect));
  }
  if (XXH3_64bits(bytes.data() + kPrefixBytes, bytes.size() - kPrefixBytes) != hash) {
    return corrupt("content hash mismatch");
  }
  AberrationTable t;
  const std::string hdr(reinterpret_cast<const char*>(p), hbytes);
  p += hbytes;
  const auto j = nlohmann::json::parse(hdr, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return corrupt("header is not valid JSON");
  try {
    LutInfo& i = t.info_;
    auto kind = parseMetricKind(j.at("metric").get<std::string>());
    if (!kind) return corrupt("header: " + kind.error().message);
    i.params.kind = *kind;
    const auto& pr = j.at("params");
    i.params.beta = pr.at("beta").get<double>();
    i.params.r_obs = pr.at("r_obs").get<double>();
    i.params.a = pr.at("a").get<double>();
    i.params.v = pr.at("v").get<double>();
    i.params.sigma = pr.at("sigma").get<double>();
    i.params.radius = pr.at("radius").get<double>();
    i.method = j.at("method").get<std::string>();
    i.tolerance = j.at("tolerance").get<double>();
    i.options.budget_rad = j.at("budget_rad").get<double>();
    i.options.budget_px = j.at("budget_px").get<double>();
    i.options.fov_deg = j.at("fov_deg").get<double>();
    i.options.width = j.at("width").get<int>();
    i.options.interpolation = j.at("interpolation").get<std::string>() == "linear"
                                  ? Interpolation::kLinear
                                  : Interpolation::kCubic;
    i.options.sampling =
        j.at("sampling").get<std::string>() == "uniform" ? Sampling::kUniform : Sampling::kAdaptive;
    i.evaluations = j.at("evaluations").get<std::uint64_t>();
    i.check_points = j.at("check_points").get<std::uint32_t>();
    i.max_error_rad = j.at("max_error_rad").get<double>();
    i.max_ratio_error = j.at("max_ln_ratio_error").get<double>();
    i.build_ms = j.at("build_ms").get<double>();
    i.param_hash = j.at("param_hash").get<std::string>();
    i.created_utc = j.at("created_utc").get<std::string>();
    if (j.at("samples").get<std::uint64_t>() != nsamp) return corrupt("header sample count");
  } catch (const nlohmann::json::exception& e) {
    return corrupt(fmt::format("header field: {}", e.what()));
  }
  if (auto ok = t.info_.params.validate(); !ok) return corrupt("header: " + ok.error().message);
  double prev_end = 0.0;
  for (std::uint64_t k = 0; k < nseg; ++k) {
    LutSegment s;
    std::uint8_t status = 0, pad[6];
    get(&s.begin, 8);
    get(&s.end, 8);
    get(&s.first, 4);
    get(&s.count, 4);
    get(&status, 1);
    get(&s.log_coord, 1);
    get(pad, 6);
    if (status > 2 || s.log_coord > 1) return corrupt(fmt::format("segment {}: bad flags", k));
    s.status = static_cast<RayStatus>(status);
    // A status that holds at pi alone (the warp just above light speed is trapped only there)
    // is the one segment of no width.
    const bool point_at_pi =
        s.begin == kPi && s.end == kPi && s.status != RayStatus::kEscaped && k + 1 == nseg;
    if (!(s.begin == prev_end && (s.end > s.begin || point_at_pi) && s.end <= kPi)) {
      return corrupt(fmt::format("segment {}: range [{}, {}] does not continue at {}", k, s.begin,
                                 s.end, prev_end));
    }
    prev_end = s.end;
    if (static_cast<std::uint64_t>(s.first) + s.count > nsamp ||
        (s.status == RayStatus::kEscaped && s.count == 1)) {
      return corrupt(fmt::format("segment {}: sample range out of bounds", k));
    }
    t.segments_.push_back(s);
  }
  if (prev_end != kPi) return corrupt("segments do not cover [0, pi]");
  t.samples_.resize(nsamp);
  for (LutSample& s : t.samples_) {
    double d[8];
    get(d, sizeof d);
    for (double v : d) {
      if (!std::isfinite(v)) return corrupt("non-finite sample value");
    }
    s = {d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]};
  }
  for (const LutSegment& s : t.segments_) {
    for (std::uint32_t i = 1; i < s.count; ++i) {
      if (!(t.samples_[s.first + i].x > t.samples_[s.first + i - 1].x)) {
        return corrupt("samples are not strictly increasing");
      }
    }
  }
  return t;
}

Expected<void> AberrationTable::save(const std::filesystem::path& path) const {
  const auto bytes = serialize();
  return writeFileAtomic(path, bytes);
}

Expected<AberrationTable> AberrationTable::load(const std::filesystem::path& path) {
  auto data = readFile(path, kMaxFileBytes);
  if (!data) return std::unexpected(data.error());
  auto t = parse(
      std::span<const std::byte>(reinterpret_cast<const std::byte*>(data->data()), data->size()));
  if (!t) {
    Error e = t.error();
    e.message = fmt::format("{}: {}", path.string(), e.message);
    return std::unexpected(e);
  }
  return t;
}

}  // namespace relcam::physics
