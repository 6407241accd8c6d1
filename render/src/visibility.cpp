#include "relcam/render/visibility.h"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>

namespace relcam::render {

namespace {
constexpr double kPi = std::numbers::pi;
/// Marking radii are rounded up to buckets of this ratio, one dilation per bucket.
constexpr double kBucketRatio = 1.25;
}  // namespace

FrameMap::FrameMap(const FrameRenderer::Frame& frame, GpuTable table)
    : frame_(frame),
      table_(std::move(table)),
      metric_frame_(MetricFrame::fromAxis(frame.view.axis_yaw, frame.view.axis_pitch)),
      to_world_(frame.settings.camera.toWorld()) {}

Expected<FrameMap> FrameMap::make(const FrameRenderer::Frame& frame) {
  if (auto ok = frame.settings.camera.validate(); !ok) return std::unexpected(ok.error());
  if (auto ok = frame.view.metric.validate(); !ok) return std::unexpected(ok.error());
  const double budget = cameraBudgetRad(frame.settings.camera, frame.budget_px);
  auto table = makeGpuTable(frame.view.metric, frame.method, budget);
  if (!table) return std::unexpected(table.error());
  return FrameMap(frame, std::move(*table));
}

SourceSample FrameMap::at(double x, double y) const {
  const auto d = frame_.settings.camera.cameraDirection(x, y);
  if (!d) return {};
  return evalGpuTable(table_, frame_.view, metric_frame_, to_world_ * *d);
}

std::optional<double> FrameMap::cosine(double x, double y) const {
  const auto d = frame_.settings.camera.cameraDirection(x, y);
  if (!d) return std::nullopt;
  Vec3 n = to_world_ * *d;
  if (frame_.view.boost) n = applyBoost(n, *frame_.view.boost).n;
  return std::clamp(n.dot(metric_frame_.a), -1.0, 1.0);
}

Expected<std::vector<FrameRenderer::Frame>> sequenceFrames(const FrameRenderer::Frame& base,
                                                           const Keyframes* keys, int frames) {
  if (frames < 0) return fail(ErrorCode::kInvalidArgument, "negative frame count");
  if (frames == 0) {
    if (keys && !keys->empty()) {
      return fail(ErrorCode::kInvalidArgument, "keyframes need a frame count (--frames N)");
    }
    return std::vector<FrameRenderer::Frame>{base};
  }
  std::vector<FrameRenderer::Frame> out;
  out.reserve(std::size_t(frames));
  for (int k = 0; k < frames; ++k) {
    const double t = frames > 1 ? double(k) / (frames - 1) : 0.0;
    FrameRenderer::Frame f = base;
    if (keys) {
      if (auto ok = applyKeyframes(*keys, t, f); !ok) {
        return fail(ok.error().code, fmt::format("frame {}: {}", k, ok.error().message));
      }
    }
    out.push_back(std::move(f));
  }
  return out;
}

int panoramaWidthFor(double magnification, int max_width, bool* clamped) {
  const double w = 2.0 * kPi * std::max(0.0, magnification);
  const double rounded = std::ceil(w / 64.0) * 64.0;
  const bool over = !(rounded <= double(max_width));  // NaN and infinity are over
  if (clamped) *clamped = over;
  if (over) return max_width;
  return std::max(256, static_cast<int>(rounded));
}

double texelsPerFootprint(const FilterSpec& filter) {
  return filter.filter == Filter::kSupersample && filter.supersample >= 3 ? 3.0 : 1.5;
}

nlohmann::json Visibility::summaryJson() const {
  const YawPitch yp = yawPitchFromDirection(max_magnification_source);
  return {{"frames", frames},
          {"samples", samples},
          {"escaped", escaped},
          {"coverage", coverage},
          {"full_sphere", full_sphere},
          {"mask_width", mask.width()},
          {"max_magnification_px_per_rad", max_magnification},
          {"max_magnification_at_deg", {radToDeg(yp.yaw), radToDeg(yp.pitch)}},
          {"max_magnification_frame", max_magnification_frame},
          {"sizing_magnification_px_per_rad", sizing_magnification},
          {"recommended_width", recommended_width},
          {"texels_per_footprint", texels_per_footprint},
          {"width_clamped", width_clamped},
          {"width_from_partial_scan", width_from_partial_scan},
          {"largest_radius_deg", radToDeg(largest_radius_rad)},
          {"ms", ms}};
}

namespace {

struct Point {
  double x = 0, y = 0;
  SourceSample s;
};

/// The value below which `q` of the total weight lies (q = 1: the largest); 0 when empty.
double areaPercentile(std::vector<std::pair<double, double>> samples, double q) {
  if (samples.empty()) return 0.0;
  std::sort(samples.begin(), samples.end());
  if (q >= 1.0) return samples.back().first;
  double total = 0.0;
  for (const auto& [value, weight] : samples) total += weight;
  double below = 0.0;
  for (const auto& [value, weight] : samples) {
    below += weight;
    if (below >= q * total) return value;
  }
  return samples.back().first;
}

/// State of one computeVisibility call.
struct Marker {
  const VisibilityOptions& o;
  double tau = 0.0;     ///< target spacing, rad
  double margin = 0.0;  ///< calibration margin, rad
  double r0 = 0.0;      ///< smallest bucket radius
  std::vector<SphereMask> buckets;
  SphereMask empty;
  Visibility& v;
  int frame = 0;
  const FrameMap* map = nullptr;
  /// The current frame's resolved leaves: magnification and area (output pixels squared).
  std::vector<std::pair<double, double>> frame_magnifications;

  Point eval(double x, double y) {
    ++v.samples;
    Point p{x, y, map->at(x, y)};
    if (p.s.escaped()) ++v.escaped;
    return p;
  }

  void mark(const Vec3& d, double radius) {
    v.largest_radius_rad = std::max(v.largest_radius_rad, radius);
    if (radius >= kPi) {
      v.full_sphere = true;
      return;
    }
    const int k = std::max(
        0, static_cast<int>(std::ceil(std::log(radius / r0) / std::log(kBucketRatio) - 1e-12)));
    if (std::size_t(k) >= buckets.size()) buckets.resize(std::size_t(k) + 1, empty);
    buckets[std::size_t(k)].set(d);
  }

  void magnification(const std::array<Point, 4>& c, const Vec3& centre, double size) {
    // Edge vectors per output pixel (chords: angles for the small leaves this is used on).
    const Vec3 ex =
        (c[1].s.direction - c[0].s.direction + c[3].s.direction - c[2].s.direction) / (2.0 * size);
    const Vec3 ey =
        (c[2].s.direction - c[0].s.direction + c[3].s.direction - c[1].s.direction) / (2.0 * size);
    const Vec3 t1 = anyPerpendicular(centre), t2 = centre.cross(t1);
    Eigen::Matrix2d j;
    j << ex.dot(t1), ey.dot(t1), ex.dot(t2), ey.dot(t2);
    const Eigen::Vector2d sv = Eigen::JacobiSVD<Eigen::Matrix2d>(j).singularValues();
    const double mag = sv(1) > 1e-300 ? 1.0 / sv(1) : std::numeric_limits<double>::infinity();
    frame_magnifications.emplace_back(mag, size * size);
    if (mag > v.max_magnification) {
      v.max_magnification = mag;
      v.max_magnification_source = centre;
      v.max_magnification_frame = frame;
    }
    const auto [i, jj] = [&] {
      const Eigen::Vector2d uv = equirectFromDirection(centre);
      const int w = v.magnification_width, h = w / 2;
      return std::pair{std::clamp(static_cast<int>(uv.x() * w), 0, w - 1),
                       std::clamp(static_cast<int>(uv.y() * h), 0, h - 1)};
    }();
    double& cell =
        v.magnification[std::size_t(jj) * std::size_t(v.magnification_width) + std::size_t(i)];
    cell = std::max(cell, mag);
  }

  /// Whether a status edge at which the map diverges (a log-edge run's end) lies between the
  /// cosines of these points.
  bool divergentEdgeWithin(const std::array<Point, 5>& pts) const {
    double lo = 2.0, hi = -2.0;
    for (const Point& p : pts) {
      if (auto c = map->cosine(p.x, p.y)) {
        lo = std::min(lo, *c);
        hi = std::max(hi, *c);
      }
    }
    for (const GpuSegment& s : map->table().segments) {
      if (s.coord == GpuCoord::kLogEdge && s.c_edge >= lo && s.c_edge <= hi) return true;
    }
    return false;
  }

  /// c: corners (x0, y0), (x1, y0), (x0, y1), (x1, y1).
  void refine(const std::array<Point, 4>& c, double size, int depth) {
    if (v.full_sphere) return;
    const Point m = eval(c[0].x + size / 2, c[0].y + size / 2);
    const std::array<Point, 5> pts{c[0], c[1], c[2], c[3], m};
    int escaped = 0;
    for (const Point& p : pts) escaped += p.s.escaped() ? 1 : 0;
    if (escaped == 0) return;  // captured, trapped or outside the image circle: nothing sampled
    double diam = 0.0;
    for (std::size_t a = 0; a < pts.size(); ++a) {
      for (std::size_t b = a + 1; b < pts.size(); ++b) {
        if (pts[a].s.escaped() && pts[b].s.escaped()) {
          diam = std::max(diam, angleBetween(pts[a].s.direction, pts[b].s.direction));
        }
      }
    }
    double bend = 0.0;
    if (escaped == 5) {
      const Vec3 mean = c[0].s.direction + c[1].s.direction + c[2].s.direction + c[3].s.direction;
      bend = mean.norm() > 1e-12 ? angleBetween(mean, m.s.direction) : kPi;
    }
    const bool resolved = escaped == 5 && diam <= tau && bend <= tau / 4;
    if (!resolved && depth < o.max_depth) {
      const double h = size / 2;
      auto at = [&](double dx, double dy) -> Point {
        if (dx == 0 && dy == 0) return c[0];
        if (dx == size && dy == 0) return c[1];
        if (dx == 0 && dy == size) return c[2];
        if (dx == size && dy == size) return c[3];
        if (dx == h && dy == h) return m;
        return eval(c[0].x + dx, c[0].y + dy);
      };
      const Point top = at(h, 0), left = at(0, h), right = at(size, h), bottom = at(h, size);
      refine({c[0], top, left, m}, h, depth + 1);
      refine({top, c[1], m, right}, h, depth + 1);
      refine({left, m, c[2], bottom}, h, depth + 1);
      refine({m, right, bottom, c[3]}, h, depth + 1);
      return;
    }
    if (escaped < 5 && divergentEdgeWithin(pts)) {
      v.full_sphere = true;
      return;
    }
    // Any point between the samples lies within `diam` of each; the filter reads up to
    // filter_support_px output pixels further, each spanning at most diam / size.
    const double radius = diam + o.filter_support_px * diam / size + margin;
    for (const Point& p : pts) {
      if (p.s.escaped()) mark(p.s.direction, radius);
    }
    if (escaped == 5 && resolved) magnification(c, m.s.direction, size);
  }
};

}  // namespace

Expected<Visibility> computeVisibility(const std::vector<FrameRenderer::Frame>& frames,
                                       const VisibilityOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (frames.empty()) return fail(ErrorCode::kInvalidArgument, "no frames to plan for");
  if (!(o.calibration_margin_deg >= 0.0) || !(o.filter_support_px >= 0.0) || o.max_depth < 0 ||
      o.max_depth > 16 || o.initial_step_px < 0 || o.max_width < 256 || o.magnification_width < 4 ||
      !(o.texels_per_footprint >= 0.0) || o.magnification_width % 2 != 0 ||
      !(o.magnification_percentile > 0.5 && o.magnification_percentile <= 1.0) ||
      !(o.spacing_rad >= 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "visibility options out of range");
  }
  auto mask = SphereMask::make(o.mask_width);
  if (!mask) return std::unexpected(mask.error());
  Visibility v;
  v.mask = *mask;
  v.magnification_width = o.magnification_width;
  v.magnification.assign(
      std::size_t(o.magnification_width) * std::size_t(o.magnification_width / 2), 0.0);
  Marker mk{o, 0.0, 0.0, 0.0, {}, *mask, v, 0, nullptr, {}};
  mk.tau = o.spacing_rad > 0.0 ? o.spacing_rad : v.mask.cellAngle();
  mk.margin = degToRad(o.calibration_margin_deg);
  mk.r0 = std::max(mk.margin, mk.tau / 4);

  double needed = 0.0;  // the largest magnification times its frame's k
  // The scan stops once the whole sphere is needed (the rest would only refine leaves along the
  // shadow's rim: 4 s instead of 0.07 s for a 160 x 90 frame); the width is then sized from
  // what was scanned (Visibility::width_from_partial_scan).
  for (std::size_t k = 0; k < frames.size() && !v.full_sphere; ++k) {
    auto map = FrameMap::make(frames[k]);
    if (!map) return fail(map.error().code, fmt::format("frame {}: {}", k, map.error().message));
    mk.map = &*map;
    mk.frame = int(k);
    mk.frame_magnifications.clear();
    const OutputCamera& cam = frames[k].settings.camera;
    int step = o.initial_step_px;
    if (step == 0) {
      // Quads that span about the target spacing where the map is the identity.
      const double px_angle = cameraBudgetRad(cam, 1.0);
      step = std::clamp(static_cast<int>(std::floor(mk.tau / px_angle)), 1, 16);
    }
    // Corner rows are evaluated once and shared between vertically neighbouring quads.
    const int nx = (cam.width + step - 1) / step, ny = (cam.height + step - 1) / step;
    auto xs = [&](int i) { return std::min(double(i * step), double(cam.width)); };
    auto ys = [&](int j) { return std::min(double(j * step), double(cam.height)); };
    std::vector<Point> above(std::size_t(nx) + 1), below(std::size_t(nx) + 1);
    for (int i = 0; i <= nx; ++i) above[std::size_t(i)] = mk.eval(xs(i), ys(0));
    for (int j = 0; j < ny && !v.full_sphere; ++j) {
      for (int i = 0; i <= nx; ++i) below[std::size_t(i)] = mk.eval(xs(i), ys(j + 1));
      for (int i = 0; i < nx; ++i) {
        // Edge quads are squares too: they reach past the image by less than a step, which
        // only adds directions.
        const double size = double(step);
        std::array<Point, 4> c{above[std::size_t(i)], above[std::size_t(i) + 1],
                               below[std::size_t(i)], below[std::size_t(i) + 1]};
        if (xs(i) + size > cam.width || ys(j) + size > cam.height) {
          c[1] = mk.eval(xs(i) + size, ys(j));
          c[2] = mk.eval(xs(i), ys(j) + size);
          c[3] = mk.eval(xs(i) + size, ys(j) + size);
        }
        mk.refine(c, size, 0);
      }
      std::swap(above, below);
    }
    const double kf = o.texels_per_footprint > 0.0 ? o.texels_per_footprint
                                                   : texelsPerFootprint(frames[k].settings.filter);
    v.texels_per_footprint = std::max(v.texels_per_footprint, kf);
    const double sizing = areaPercentile(mk.frame_magnifications, o.magnification_percentile);
    v.sizing_magnification = std::max(v.sizing_magnification, sizing);
    needed = std::max(needed, sizing * kf);
    ++v.frames;
  }

  if (v.full_sphere) {
    v.mask.fill(true);
    v.width_from_partial_scan = true;
  } else {
    for (std::size_t k = 0; k < mk.buckets.size(); ++k) {
      if (mk.buckets[k].none()) continue;
      mk.buckets[k].dilate(mk.r0 * std::pow(kBucketRatio, double(k)));
      if (auto ok = v.mask.unite(mk.buckets[k]); !ok) return std::unexpected(ok.error());
    }
  }
  v.coverage = v.mask.coverage();
  v.recommended_width = panoramaWidthFor(needed, o.max_width, &v.width_clamped);
  v.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return v;
}

}  // namespace relcam::render
