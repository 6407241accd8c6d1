#include "relcam/render/view_map.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace relcam::render {

using physics::RayResult;
using physics::RayStatus;

MetricFrame MetricFrame::fromAxis(double yaw, double pitch) {
  MetricFrame f;
  f.a = directionFromYawPitch(yaw, pitch);
  Vec3 up = Vec3::UnitZ() - f.a.z() * f.a;
  if (up.norm() < 1e-9) up = Vec3::UnitX() - f.a.x() * f.a;
  f.e1 = up.normalized();
  f.e2 = f.a.cross(f.e1);
  return f;
}

BoostedDirection applyBoost(const Vec3& n_prime, const Boost& boost) {
  const double beta = boost.beta;
  if (beta == 0.0) return {n_prime, 1.0};
  const Vec3 b = boost.direction.normalized();
  const double one_minus_beta = 1.0 - beta;  // exact for the beta users type
  const double gamma = 1.0 / std::sqrt(one_minus_beta * (1.0 + beta));
  const double mu = b.dot(n_prime);
  const double one_minus_mu = 0.5 * (b - n_prime).squaredNorm();  // no cancellation near mu = 1
  const double one_minus_beta_mu = one_minus_beta + beta * one_minus_mu;
  const Vec3 perp = n_prime - mu * b;
  const double along = gamma * (one_minus_beta - one_minus_mu);  // gamma (mu - beta)
  BoostedDirection r;
  r.n = (perp + along * b).normalized();
  r.doppler = 1.0 / (gamma * one_minus_beta_mu);
  return r;
}

Vec3 sourceFromPolar(const MetricFrame& f, const Vec3& n, double theta_src, double delta_phi) {
  Vec3 t = n - n.dot(f.a) * f.a;
  const double tn = t.norm();
  t = tn > 1e-300 ? Vec3(t / tn) : f.e1;
  const Vec3 rot = std::cos(delta_phi) * t + std::sin(delta_phi) * f.a.cross(t);
  return (std::cos(theta_src) * f.a + std::sin(theta_src) * rot).normalized();
}

ExactView::ExactView(const ViewSpec& spec, PolarMap map)
    : spec_(spec),
      frame_(MetricFrame::fromAxis(spec.axis_yaw, spec.axis_pitch)),
      map_(std::move(map)) {}

SourceSample ExactView::operator()(const Vec3& view_world) const {
  BoostedDirection bd{view_world, 1.0};
  if (spec_.boost) bd = applyBoost(view_world, *spec_.boost);
  const double theta = angleBetween(bd.n, frame_.a);
  const RayResult r = map_(theta);
  SourceSample s;
  s.status = r.status;
  if (r.status != RayStatus::kEscaped) return s;
  s.direction = sourceFromPolar(frame_, bd.n, r.theta_src, r.delta_phi);
  s.freq_ratio = r.freq_ratio * bd.doppler;
  return s;
}

namespace {

struct Texel {
  double A = 1, P = 0, Q = 0, log_ratio = 0;
};

/// Texel values at theta_obs from a map value.
Texel texelFromResult(double theta_obs, const RayResult& r) {
  Texel t;
  const double so = std::sin(theta_obs);
  double B;
  if (std::abs(so) < 1e-7) {  // the poles: sin theta_src / sin theta_obs -> slope (L'Hopital)
    B = r.slope * std::cos(r.theta_src) / std::cos(theta_obs);
  } else {
    B = std::sin(r.theta_src) / so;
  }
  t.A = std::cos(r.theta_src);
  t.P = B * std::cos(r.delta_phi);
  t.Q = B * std::sin(r.delta_phi);
  t.log_ratio = std::log(r.freq_ratio);
  return t;
}

/// Error of a texel interpolant against the map at theta_obs, as a viewing angle: the source
/// direction error divided by the map's smallest local stretch (radial slope, tangential
/// sin theta_src / sin theta_obs), floored at kStretchFloor. A displacement of the source by e
/// moves the image by e / stretch; where the map is degenerate (caustics, the flat approach to
/// a horizon) the floor keeps the demand finite.
constexpr double kStretchFloor = 0.1;
double viewError(double theta_obs, const RayResult& r, const Texel& g) {
  const double so = std::sin(theta_obs);
  const Vec3 exact(std::cos(r.theta_src), std::sin(r.theta_src) * std::cos(r.delta_phi),
                   std::sin(r.theta_src) * std::sin(r.delta_phi));
  const Vec3 approx = Vec3(g.A, g.P * so, g.Q * so).normalized();
  const double tangential =
      std::abs(so) > 1e-7 ? std::abs(std::sin(r.theta_src) / so) : std::abs(r.slope);
  const double stretch = std::min(std::abs(r.slope), tangential);
  return angleBetween(exact, approx) / std::clamp(stretch, kStretchFloor, 1.0);
}

double coordToC(const GpuSegment& s, double coord) {
  switch (s.coord) {
    case GpuCoord::kNorth: return 1.0 - coord * coord;
    case GpuCoord::kSouth: return coord * coord - 1.0;
    case GpuCoord::kLogEdge: return s.c_edge + std::exp(-coord);
  }
  return coord;
}

Texel lerpTexels(const std::vector<float>& tex, int i, double f) {
  const float* a = &tex[std::size_t(i) * 4];
  const float* b = a + 4;
  auto mix = [&](int k) { return double(a[k]) + f * (double(b[k]) - double(a[k])); };
  return {mix(0), mix(1), mix(2), mix(3)};
}

}  // namespace

GpuTable specialRelativityGpuTable(double beta) {
  GpuTable t;
  t.sr_beta = beta;
  return t;
}

Expected<GpuTable> buildGpuTable(const physics::AberrationTable& table, double budget_rad) {
  return buildGpuTable(table, budget_rad, {});
}

Expected<GpuTable> buildGpuTable(const physics::AberrationTable& table, double budget_rad,
                                 std::span<const int> min_counts) {
  if (!(budget_rad > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "GPU table budget must be positive");
  }
  const auto& segs = table.segments();
  if (segs.size() > std::size_t(kMaxGpuSegments)) {
    return fail(ErrorCode::kUnsupported, fmt::format("the table has {} segments; the shader takes "
                                                     "at most {}",
                                                     segs.size(), kMaxGpuSegments));
  }
  GpuTable out;
  out.budget_rad = budget_rad;
  std::size_t run_index = 0;  // escaped runs so far (min_counts' index)
  for (const physics::LutSegment& ls : segs) {
    GpuSegment g;
    g.c_lo = std::cos(ls.end);
    g.c_hi = std::cos(ls.begin);
    g.status = ls.status;
    g.c_edge = g.c_lo;
    if (ls.status != RayStatus::kEscaped) {
      out.segments.push_back(g);
      continue;
    }
    std::vector<GpuSegment> runs;
    if (ls.log_coord != 0) {
      g.coord = GpuCoord::kLogEdge;
      runs.push_back(g);
    } else if (g.c_lo < 0.0 && g.c_hi > 0.0) {
      GpuSegment north = g, south = g;
      north.c_lo = 0.0;
      north.coord = GpuCoord::kNorth;
      south.c_hi = 0.0;
      south.coord = GpuCoord::kSouth;
      runs = {north, south};
    } else {
      g.coord = g.c_lo >= 0.0 ? GpuCoord::kNorth : GpuCoord::kSouth;
      runs.push_back(g);
    }
    const double width = ls.end - ls.begin;
    const double inset = std::max(1e-12, 1e-12 * width);
    for (GpuSegment& run : runs) {
      // Coordinate range; theta stays a hair inside the segment so that the table answers.
      double lo = 0, hi = 0;
      switch (run.coord) {
        case GpuCoord::kNorth:
          lo = std::sqrt(1.0 - run.c_hi);
          hi = std::sqrt(1.0 - run.c_lo);
          break;
        case GpuCoord::kSouth:
          lo = std::sqrt(1.0 + run.c_lo);
          hi = std::sqrt(1.0 + run.c_hi);
          break;
        case GpuCoord::kLogEdge: {
          run.edge_pole_distance = run.c_edge < 0.0 ? 1.0 + run.c_edge : 1.0 - run.c_edge;
          lo = -std::log(run.c_hi - run.c_edge);
          // Beyond float32 resolution of c (the shader's) nothing can be distinguished.
          const double guard = std::max(std::sin(ls.end) * physics::kEdgeGuard * 10.0, 1e-12);
          hi = -std::log(guard);
          break;
        }
      }
      auto theta_at = [&](double coord) {
        const double c = std::clamp(coordToC(run, coord), -1.0, 1.0);
        return std::clamp(std::acos(c), ls.begin + inset, ls.end - inset);
      };
      std::vector<float> tex;
      double err = 0, lerr = 0, prev_err = HUGE_VAL;
      const int n0 = run_index < min_counts.size() ? std::max(min_counts[run_index], 33) : 33;
      ++run_index;
      for (int n = n0;; n = 2 * n - 1) {
        const double step = (hi - lo) / (n - 1);
        tex.assign(std::size_t(n) * 4, 0.0f);
        for (int i = 0; i < n; ++i) {
          const double th = theta_at(lo + i * step);
          const RayResult r = table.eval(th);
          if (r.status != RayStatus::kEscaped) {
            return fail(ErrorCode::kNumerical,
                        fmt::format("table gives no escaped value at theta_obs = {} inside an "
                                    "escaped segment",
                                    th));
          }
          const Texel t = texelFromResult(th, r);
          tex[std::size_t(i) * 4 + 0] = float(t.A);
          tex[std::size_t(i) * 4 + 1] = float(t.P);
          tex[std::size_t(i) * 4 + 2] = float(t.Q);
          tex[std::size_t(i) * 4 + 3] = float(t.log_ratio);
        }
        err = 0;
        lerr = 0;
        for (int i = 0; i + 1 < n; ++i) {
          for (double f : {0.25, 0.5, 0.75}) {
            const double th = theta_at(lo + (i + f) * step);
            const RayResult r = table.eval(th);
            const Texel gt = lerpTexels(tex, i, f);
            err = std::max(err, viewError(th, r, gt));
            lerr = std::max(lerr, std::abs(gt.log_ratio - std::log(r.freq_ratio)));
          }
        }
        const bool ok = err <= budget_rad && lerr <= physics::kRatioBudget;
        // Linear interpolation converges as h^2: an error that no longer falls (by 1.5x per
        // doubling) marks a jump the table cannot resolve (the warp at v = 1 near pi); stop and
        // report it rather than grow without end.
        const bool stalled = n > std::max(1025, n0) && err > budget_rad && err > prev_err / 1.5;
        prev_err = err;
        if (ok || stalled || 2 * n - 1 > kMaxGpuTexels / 4 ||
            out.texels.size() / 4 + std::size_t(2 * n) > std::size_t(kMaxGpuTexels)) {
          run.coord0 = lo;
          run.inv_step = 1.0 / step;
          run.first = int(out.texels.size() / 4);
          run.count = n;
          out.texels.insert(out.texels.end(), tex.begin(), tex.end());
          out.max_error_rad = std::max(out.max_error_rad, err);
          out.max_log_ratio_error = std::max(out.max_log_ratio_error, lerr);
          break;
        }
      }
      out.segments.push_back(run);
    }
  }
  if (out.segments.size() > std::size_t(kMaxGpuSegments)) {
    return fail(ErrorCode::kUnsupported,
                fmt::format("the table needs {} texel runs; the shader takes at most {}",
                            out.segments.size(), kMaxGpuSegments));
  }
  if (out.texels.size() / 4 > std::size_t(kMaxGpuTexels)) {  // min_counts beyond the buffer
    return fail(ErrorCode::kUnsupported,
                fmt::format("the table needs {} texels; the shader takes at most {}",
                            out.texels.size() / 4, kMaxGpuTexels));
  }
  return out;
}

double gpuEdgeDistance(const GpuSegment& s, double omc, double opc) {
  return std::max(s.c_edge < 0.0 ? opc - s.edge_pole_distance : s.edge_pole_distance - omc, 1e-30);
}

double gpuCoordinate(const GpuSegment& s, double omc, double opc) {
  switch (s.coord) {
    case GpuCoord::kNorth: return std::sqrt(std::max(omc, 0.0));
    case GpuCoord::kSouth: return std::sqrt(std::max(opc, 0.0));
    case GpuCoord::kLogEdge: return -std::log(gpuEdgeDistance(s, omc, opc));
  }
  return 0.0;
}

GpuLookup lookupGpuTable(const GpuTable& t, double c, double omc, double opc) {
  GpuLookup r;
  if (t.sr_beta) {
    const double beta = *t.sr_beta;
    const double gamma = 1.0 / std::sqrt((1.0 - beta) * (1.0 + beta));
    const double den = (1.0 - beta) + beta * omc;
    r.escaped = true;
    r.A = ((1.0 - beta) - omc) / den;
    r.P = 1.0 / (gamma * den);
    r.Q = 0.0;
    r.log_ratio = std::log(r.P);
    r.dA = (1.0 - beta * beta) / (den * den);
    r.dP = beta / (gamma * den * den);
    return r;
  }
  for (const GpuSegment& s : t.segments) {
    if (c < s.c_lo || c > s.c_hi) continue;
    if (s.status != RayStatus::kEscaped) return r;
    const double coord = gpuCoordinate(s, omc, opc);
    const double tt = std::clamp((coord - s.coord0) * s.inv_step, 0.0, double(s.count - 1));
    const int i0 = std::min(int(tt), s.count - 2);
    const double f = tt - i0;
    const Texel v = lerpTexels(t.texels, s.first + i0, f);
    const float* a = &t.texels[std::size_t(s.first + i0) * 4];
    // d coord / dc; at the poles u = sqrt(1 -+ c) is held at half a texel (finite slopes).
    double dcoord = 0.0;
    switch (s.coord) {
      case GpuCoord::kNorth: dcoord = -0.5 / std::max(coord, 0.5 / s.inv_step); break;
      case GpuCoord::kSouth: dcoord = 0.5 / std::max(coord, 0.5 / s.inv_step); break;
      case GpuCoord::kLogEdge: dcoord = -1.0 / gpuEdgeDistance(s, omc, opc); break;
    }
    dcoord *= s.inv_step;
    r.escaped = true;
    r.A = v.A;
    r.P = v.P;
    r.Q = v.Q;
    r.log_ratio = v.log_ratio;
    r.dA = (double(a[4]) - a[0]) * dcoord;
    r.dP = (double(a[5]) - a[1]) * dcoord;
    r.dQ = (double(a[6]) - a[2]) * dcoord;
    return r;
  }
  return r;
}

SourceSample evalGpuTable(const GpuTable& t, const ViewSpec& spec, const MetricFrame& f,
                          const Vec3& view_world) {
  BoostedDirection bd{view_world, 1.0};
  if (spec.boost) bd = applyBoost(view_world, *spec.boost);
  const double c = std::clamp(bd.n.dot(f.a), -1.0, 1.0);
  SourceSample s;
  const GpuLookup g =
      lookupGpuTable(t, c, 0.5 * (bd.n - f.a).squaredNorm(), 0.5 * (bd.n + f.a).squaredNorm());
  if (!g.escaped) {
    for (const GpuSegment& seg : t.segments) {
      if (c >= seg.c_lo && c <= seg.c_hi) s.status = seg.status;
    }
    if (s.status == RayStatus::kEscaped) s.status = RayStatus::kTrapped;
    return s;
  }
  const Vec3 tv = bd.n - c * f.a;
  s.status = RayStatus::kEscaped;
  s.direction = (g.A * f.a + g.P * tv + g.Q * f.a.cross(tv)).normalized();
  s.freq_ratio = std::exp(g.log_ratio) * bd.doppler;
  return s;
}

std::vector<int> gpuRunCounts(const GpuTable& t) {
  std::vector<int> counts;
  for (const GpuSegment& s : t.segments) {
    if (s.status == RayStatus::kEscaped) counts.push_back(s.count);
  }
  return counts;
}

bool sameGpuLayout(const GpuTable& a, const GpuTable& b, bool counts_too) {
  if (a.sr_beta.has_value() != b.sr_beta.has_value() || a.segments.size() != b.segments.size()) {
    return false;
  }
  for (std::size_t k = 0; k < a.segments.size(); ++k) {
    const GpuSegment &x = a.segments[k], &y = b.segments[k];
    // The log edge's pole (the shader's branch) must be the same on both sides.
    if (x.status != y.status || x.coord != y.coord || (x.c_edge < 0.0) != (y.c_edge < 0.0) ||
        (counts_too && (x.count != y.count || x.first != y.first))) {
      return false;
    }
  }
  return !counts_too || a.texels.size() == b.texels.size();
}

GpuTable mixGpuTables(const GpuTable& a, const GpuTable& b, double w) {
  GpuTable out = a;
  auto mix = [w](double x, double y) { return x + w * (y - x); };
  if (a.sr_beta && b.sr_beta) out.sr_beta = mix(*a.sr_beta, *b.sr_beta);
  for (std::size_t k = 0; k < out.segments.size() && k < b.segments.size(); ++k) {
    GpuSegment& s = out.segments[k];
    const GpuSegment& t = b.segments[k];
    s.c_lo = mix(s.c_lo, t.c_lo);
    s.c_hi = mix(s.c_hi, t.c_hi);
    s.c_edge = mix(s.c_edge, t.c_edge);
    s.edge_pole_distance = mix(s.edge_pole_distance, t.edge_pole_distance);
    if (s.status != RayStatus::kEscaped || s.count < 2 || s.inv_step <= 0.0 || t.inv_step <= 0.0) {
      continue;
    }
    // The texel grid spans the mixed run exactly, as buildGpuTable lays it out: the coordinate
    // of the run's bounds (the coordinates are not linear in c, so a mixed coord0 would leave a
    // band that reads a held end texel), and for a log edge the mixed far end.
    const double far_a = s.coord0 + (s.count - 1) / s.inv_step;
    const double far_b = t.coord0 + (t.count - 1) / t.inv_step;
    double lo = 0.0, hi = 0.0;
    switch (s.coord) {
      case GpuCoord::kNorth:
        lo = std::sqrt(std::max(1.0 - s.c_hi, 0.0));
        hi = std::sqrt(std::max(1.0 - s.c_lo, 0.0));
        break;
      case GpuCoord::kSouth:
        lo = std::sqrt(std::max(1.0 + s.c_lo, 0.0));
        hi = std::sqrt(std::max(1.0 + s.c_hi, 0.0));
        break;
      case GpuCoord::kLogEdge:
        lo = -std::log(std::max(s.c_hi - s.c_edge, 1e-300));
        hi = mix(far_a, far_b);
        break;
    }
    if (hi > lo) {
      s.coord0 = lo;
      s.inv_step = (s.count - 1) / (hi - lo);
    }
  }
  for (std::size_t i = 0; i < out.texels.size() && i < b.texels.size(); ++i) {
    out.texels[i] = float(mix(double(a.texels[i]), double(b.texels[i])));
  }
  out.max_error_rad = std::max(a.max_error_rad, b.max_error_rad);
  out.max_log_ratio_error = std::max(a.max_log_ratio_error, b.max_log_ratio_error);
  return out;
}

GpuTableError measureGpuTable(const GpuTable& t, const physics::AberrationTable& table) {
  GpuTableError e;
  // Status edges: the GPU runs' boundaries where the status changes, against the table's.
  std::vector<double> gpu_edges, table_edges;
  for (std::size_t k = 0; k + 1 < t.segments.size(); ++k) {
    if (t.segments[k].status != t.segments[k + 1].status) {
      gpu_edges.push_back(std::acos(std::clamp(t.segments[k].c_lo, -1.0, 1.0)));
    }
  }
  const auto& segs = table.segments();
  for (std::size_t k = 0; k + 1 < segs.size(); ++k) {
    if (segs[k].status != segs[k + 1].status) table_edges.push_back(segs[k].end);
  }
  if (gpu_edges.size() != table_edges.size()) {
    e.edge_rad = HUGE_VAL;
  } else {
    for (std::size_t k = 0; k < gpu_edges.size(); ++k) {
      e.edge_rad = std::max(e.edge_rad, std::abs(gpu_edges[k] - table_edges[k]));
    }
  }
  for (const GpuSegment& s : t.segments) {
    if (s.status != RayStatus::kEscaped || s.count < 2) continue;
    for (int i = 0; i + 1 < s.count; ++i) {
      for (double f : {0.25, 0.5, 0.75}) {
        const double c = std::clamp(coordToC(s, s.coord0 + (i + f) / s.inv_step), -1.0, 1.0);
        const double th = std::acos(c);
        const RayResult r = table.eval(th);
        const GpuLookup g = lookupGpuTable(t, c);
        if (!r.escaped() || !g.escaped) continue;  // within the edges' band (edge_rad)
        const Texel gt{g.A, g.P, g.Q, g.log_ratio};
        e.direction_rad = std::max(e.direction_rad, viewError(th, r, gt));
        e.log_ratio = std::max(e.log_ratio, std::abs(gt.log_ratio - std::log(r.freq_ratio)));
      }
    }
  }
  return e;
}

}  // namespace relcam::render
