#include "relcam/rig/capture_plan.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <numbers>

#include "relcam/common/sphere.h"

namespace relcam::rig {
namespace {

/// Tolerance on "covers": a yaw step may be this much wider than the exact half-width bound.
constexpr double kCoverSlackDeg = 1e-9;
/// Floor on a row's half-width: bounds the shot count if a band edge is missed numerically
/// (the coverage tests would then fail, not the allocator).
constexpr double kMinHalfWidthDeg = 0.05;

/// Largest yaw offset y in [0, 180] such that the frame at (0, pitch) contains latitude `lat`
/// at yaw y (the covered interval around yaw 0 at that latitude).
double halfWidthAt(double pitch, double lat, double h, double v) {
  auto inside = [&](double y) {
    return frameContains(0.0, pitch, h, v, directionFromYawPitch(degToRad(y), degToRad(lat)));
  };
  if (!inside(0.0)) return 0.0;
  if (inside(180.0)) return 180.0;
  double lo = 0.0, hi = 180.0;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (inside(mid) ? lo : hi) = mid;
  }
  return lo;
}

/// Narrowest half-width over the row's band of latitudes [lat0, lat1].
double rowHalfWidth(double pitch, double lat0, double lat1, double h, double v) {
  constexpr int kSamples = 64;
  // The band's edges may lie exactly on the frame's top/bottom edge (row spacing = field):
  // pull them in by a hair so rounding cannot exclude them.
  constexpr double kEdgeDeg = 1e-7;
  lat0 += kEdgeDeg;
  lat1 -= kEdgeDeg;
  double w = 180.0;
  for (int i = 0; i <= kSamples; ++i) {
    const double lat = lat0 + (lat1 - lat0) * i / kSamples;
    w = std::min(w, halfWidthAt(pitch, lat, h, v));
  }
  return w;
}

struct Row {
  double pitch;
  std::vector<double> yaws;
};

Expected<void> validate(const PlanRequest& r) {
  auto bad = [](std::string m) { return fail(ErrorCode::kInvalidArgument, std::move(m)); };
  if (!(r.hfov_deg > 0 && r.hfov_deg < 180) || !(r.vfov_deg > 0 && r.vfov_deg < 180)) {
    return bad(
        fmt::format("field of view {} x {} deg: each must be in (0, 180)", r.hfov_deg, r.vfov_deg));
  }
  if (!(r.overlap >= 0 && r.overlap <= 0.9)) {
    return bad(fmt::format("overlap {} must be in [0, 0.9]", r.overlap));
  }
  if (r.region) {
    const Region& g = *r.region;
    if (!(g.yaw_min_deg < g.yaw_max_deg) || g.yaw_max_deg - g.yaw_min_deg > 360.0) {
      return bad(fmt::format("region yaw {}..{}: need min < max and a span of at most 360",
                             g.yaw_min_deg, g.yaw_max_deg));
    }
    if (!(g.pitch_min_deg < g.pitch_max_deg) || g.pitch_min_deg < -90 || g.pitch_max_deg > 90) {
      return bad(fmt::format("region pitch {}..{}: need -90 <= min < max <= 90", g.pitch_min_deg,
                             g.pitch_max_deg));
    }
  }
  for (double d : r.dolly_stops_mm) {
    if (!std::isfinite(d)) return bad("dolly stop is not a number");
  }
  if (r.mask && r.region) return bad("a plan covers a region or a mask, not both");
  if (r.mask && r.mask->width() == 0) return bad("the plan's mask is empty (0 x 0)");
  return {};
}

std::size_t shotCount(const std::vector<Row>& rows) {
  std::size_t n = 0;
  for (const auto& r : rows) n += r.yaws.size();
  return n;
}

/// Full sphere with `n` rows (poles included), spacing 180 / (n - 1).
std::vector<Row> fullSphereRows(int n, double h, double v) {
  const double s = 180.0 / (n - 1);
  std::vector<Row> rows;
  for (int r = 0; r < n; ++r) {
    const double p = -90.0 + r * s;
    if (r == 0 || r == n - 1) {
      rows.push_back({p, {0.0}});  // yaw fixed later by the ordering
      continue;
    }
    const double w = std::max(kMinHalfWidthDeg, rowHalfWidth(p, std::max(-90.0, p - s / 2),
                                                             std::min(90.0, p + s / 2), h, v));
    const int k = std::max(1, static_cast<int>(std::ceil(360.0 / (2.0 * w) - kCoverSlackDeg)));
    Row row{p, {}};
    for (int i = 0; i < k; ++i) {
      row.yaws.push_back(k == 1 ? 0.0 : -180.0 + (i + 0.5) * 360.0 / k);
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

/// `n` rows over the region's pitch span, spacing span / n.
std::vector<Row> regionRows(const Region& g, int n, double h, double v) {
  const double span_p = g.pitch_max_deg - g.pitch_min_deg;
  const double s = span_p / n;
  const double span_y = g.yaw_max_deg - g.yaw_min_deg;
  std::vector<Row> rows;
  for (int r = 0; r < n; ++r) {
    const double p = g.pitch_min_deg + (r + 0.5) * s;
    const double w = std::max(kMinHalfWidthDeg, rowHalfWidth(p, p - s / 2, p + s / 2, h, v));
    const int k = std::max(1, static_cast<int>(std::ceil(span_y / (2.0 * w) - kCoverSlackDeg)));
    Row row{p, {}};
    for (int i = 0; i < k; ++i) row.yaws.push_back(g.yaw_min_deg + (i + 0.5) * span_y / k);
    rows.push_back(std::move(row));
  }
  return rows;
}

/// A pinhole frame covers its full yaw width only strictly inside its vertical field (its top
/// and bottom edges sag toward the centre line away from yaw 0), so rows must be spaced closer
/// than the field. The fewest rows that keep the spacing below it, and a few more, are tried;
/// the layout with the fewest shots wins (ties: fewer rows).
std::vector<Row> bestRows(const std::optional<Region>& region, double h, double v) {
  constexpr int kExtraRowsTried = 4;
  std::vector<Row> best;
  auto consider = [&](std::vector<Row> rows) {
    if (best.empty() || shotCount(rows) < shotCount(best)) best = std::move(rows);
  };
  if (region) {
    const double span = region->pitch_max_deg - region->pitch_min_deg;
    const int n0 = static_cast<int>(std::floor(span / v)) + 1;  // span / n0 < v
    for (int n = n0; n <= n0 + kExtraRowsTried; ++n) consider(regionRows(*region, n, h, v));
    return best;
  }
  // Poles: the cap around a pole shot must fit inside the frame, so spacing < min(h, v).
  const double step = std::min(h, v);
  const int n0 = static_cast<int>(std::floor(180.0 / step)) + 2;  // 180 / (n0 - 1) < step
  for (int n = n0; n <= n0 + kExtraRowsTried; ++n) consider(fullSphereRows(n, h, v));
  return best;
}

/// Serpentine order of one stop's rows; pole rows (one shot at |pitch| = 90) take the yaw of
/// the shot next to them.
std::vector<std::pair<double, int>> serpentine(const std::vector<Row>& rows,
                                               std::vector<double>& pitches) {
  std::vector<std::pair<double, int>> order;  // (yaw, row)
  pitches.clear();
  for (std::size_t r = 0; r < rows.size(); ++r) {
    std::vector<double> y = rows[r].yaws;
    if (r % 2 == 1) std::reverse(y.begin(), y.end());
    for (double yaw : y) {
      order.emplace_back(yaw, static_cast<int>(r));
      pitches.push_back(rows[r].pitch);
    }
  }
  for (std::size_t i = 0; i < order.size(); ++i) {
    const bool pole = std::abs(std::abs(pitches[i]) - 90.0) < 1e-12 &&
                      rows[static_cast<std::size_t>(order[i].second)].yaws.size() == 1;
    if (!pole || order.size() == 1) continue;
    order[i].first = i == 0 ? order[1].first : order[i - 1].first;
  }
  return order;
}

/// Whether the effective frame (half-fields h2, v2 in radians) looking at (yaw, pitch) comes
/// within reach of a set cell of `mask`. A point within rho of a point of the frame has its
/// azimuth (atan2(y, x) in the camera frame) within rho / cos(v2 + rho) of the frame's and its
/// elevation (atan2(z, x)) within rho / cos(h2 + rho): so a cell (circumradius rho) that meets
/// the frame has its centre inside the frame widened by those amounts.
bool frameReachesMask(double yaw_deg, double pitch_deg, double h2, double v2,
                      const SphereMask& mask) {
  const Eigen::Matrix3d to_cam =
      cameraToWorld(degToRad(yaw_deg), degToRad(pitch_deg), 0.0).transpose();
  constexpr double kNearRight = std::numbers::pi / 2 - 1e-6;
  for (int j = 0; j < mask.height(); ++j) {
    const double rho = mask.cellRadius(j);
    const double hw = h2 + rho / std::cos(std::min(v2 + rho, kNearRight));
    const double vw = v2 + rho / std::cos(std::min(h2 + rho, kNearRight));
    const bool wide = hw >= kNearRight || vw >= kNearRight;
    const double th = std::tan(std::min(hw, kNearRight)), tv = std::tan(std::min(vw, kNearRight));
    for (int i = 0; i < mask.width(); ++i) {
      if (!mask.cell(i, j)) continue;
      if (wide) return true;  // a frame this wide is not worth the bound: keep the shot
      const Eigen::Vector3d d = to_cam * mask.cellCentre(i, j);
      if (d.x() > 0.0 && std::abs(d.y()) <= th * d.x() && std::abs(d.z()) <= tv * d.x()) {
        return true;
      }
    }
  }
  return false;
}

/// The mask reduced to at most kMaskPlanWidth cells around (OR of blocks: it still contains
/// every masked direction).
SphereMask planningMask(const SphereMask& m) {
  constexpr int kMaskPlanWidth = 720;
  for (int f = 1; f <= m.height(); ++f) {
    if (m.height() % f != 0 || m.width() / f > kMaskPlanWidth) continue;
    if (auto c = m.coarsened(f)) return std::move(*c);
    break;
  }
  return m;
}

}  // namespace

bool frameContains(double yaw_deg, double pitch_deg, double hfov_deg, double vfov_deg,
                   const Eigen::Vector3d& dir) {
  const Eigen::Vector3d d =
      cameraToWorld(degToRad(yaw_deg), degToRad(pitch_deg), 0.0).transpose() * dir;
  if (d.x() <= 0.0) return false;
  return std::abs(d.y() / d.x()) <= std::tan(degToRad(hfov_deg / 2)) &&
         std::abs(d.z() / d.x()) <= std::tan(degToRad(vfov_deg / 2));
}

double verticalFov(double hfov_deg, int width, int height) {
  return radToDeg(2.0 * std::atan(std::tan(degToRad(hfov_deg / 2)) * height / width));
}

int lensPanoramaWidth(double hfov_deg, int width_px) {
  const double f = width_px / 2.0 / std::tan(degToRad(hfov_deg) / 2.0);
  return static_cast<int>(std::ceil(2.0 * std::numbers::pi * f));
}

double hfovForPanoramaWidth(int panorama_width, int width_px) {
  const double f = panorama_width / (2.0 * std::numbers::pi);
  return radToDeg(2.0 * std::atan(width_px / 2.0 / f));
}

Expected<CapturePlan> CapturePlan::make(const PlanRequest& request) {
  if (auto r = validate(request); !r) return std::unexpected(r.error());
  const double h = request.hfov_deg * (1.0 - request.overlap);
  const double v = request.vfov_deg * (1.0 - request.overlap);
  const std::vector<Row> rows = bestRows(request.region, h, v);
  std::vector<double> pitches;
  auto order = serpentine(rows, pitches);
  const std::size_t grid_shots = order.size();
  if (request.mask && !request.mask->all()) {
    // The full-sphere grid covers every direction with its effective frames, so the shots that
    // reach a masked cell cover every masked direction; the serpentine order is kept.
    const SphereMask coarse = planningMask(*request.mask);
    std::vector<std::pair<double, int>> kept;
    std::vector<double> kept_pitches;
    for (std::size_t i = 0; i < order.size(); ++i) {
      if (frameReachesMask(order[i].first, pitches[i], degToRad(h / 2), degToRad(v / 2), coarse)) {
        kept.push_back(order[i]);
        kept_pitches.push_back(pitches[i]);
      }
    }
    order = std::move(kept);
    pitches = std::move(kept_pitches);
  }

  CapturePlan plan;
  plan.request_ = request;
  const std::size_t stops = std::max<std::size_t>(1, request.dolly_stops_mm.size());
  plan.full_sphere_shots_ =
      (request.region ? shotCount(bestRows(std::nullopt, h, v)) : grid_shots) * stops;
  for (std::size_t s = 0; s < stops; ++s) {
    for (std::size_t k = 0; k < order.size(); ++k) {
      const std::size_t i = (s % 2 == 0) ? k : order.size() - 1 - k;
      PlannedShot shot;
      shot.index = plan.shots_.size();
      shot.stop = s;
      if (!request.dolly_stops_mm.empty()) shot.dolly_mm = request.dolly_stops_mm[s];
      shot.yaw_deg = order[i].first;
      shot.pitch_deg = pitches[i];
      shot.row = order[i].second;
      plan.shots_.push_back(shot);
    }
  }
  return plan;
}

std::size_t CapturePlan::stopCount() const {
  return std::max<std::size_t>(1, request_.dolly_stops_mm.size());
}

double CapturePlan::travelDeg() const {
  double t = 0.0;
  for (std::size_t i = 1; i < shots_.size(); ++i) {
    t += std::max(std::abs(shots_[i].yaw_deg - shots_[i - 1].yaw_deg),
                  std::abs(shots_[i].pitch_deg - shots_[i - 1].pitch_deg));
  }
  return t;
}

Expected<void> CapturePlan::checkLimits(const MountLimits& limits) const {
  for (const auto& s : shots_) {
    if (!limits.pan.contains(s.yaw_deg) || !limits.tilt.contains(s.pitch_deg)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("shot {} at yaw {:.3f}, pitch {:.3f} deg is outside the mount's "
                              "reach (pan {}..{}, tilt {}..{})",
                              s.index, s.yaw_deg, s.pitch_deg, limits.pan.min, limits.pan.max,
                              limits.tilt.min, limits.tilt.max));
    }
    if (s.dolly_mm && (!limits.dolly || !limits.dolly->contains(*s.dolly_mm))) {
      return fail(ErrorCode::kInvalidArgument,
                  limits.dolly
                      ? fmt::format("stop {} at {} mm is outside the dolly's range "
                                    "{}..{} mm",
                                    s.stop, *s.dolly_mm, limits.dolly->min, limits.dolly->max)
                      : std::string("the plan has dolly stops but the mount has no "
                                    "dolly axis"));
    }
  }
  return {};
}

nlohmann::json CapturePlan::toJson() const {
  nlohmann::json j;
  j["hfov_deg"] = request_.hfov_deg;
  j["vfov_deg"] = request_.vfov_deg;
  j["overlap"] = request_.overlap;
  if (request_.region) {
    const Region& g = *request_.region;
    j["kind"] = "region";
    j["region"] = {{"yaw_min_deg", g.yaw_min_deg},
                   {"yaw_max_deg", g.yaw_max_deg},
                   {"pitch_min_deg", g.pitch_min_deg},
                   {"pitch_max_deg", g.pitch_max_deg}};
  } else if (request_.mask) {
    j["kind"] = "mask";
    j["mask"] = request_.mask->toJson();
  } else {
    j["kind"] = "full";
  }
  j["dolly_stops_mm"] = request_.dolly_stops_mm;
  nlohmann::json shots = nlohmann::json::array();
  for (const auto& s : shots_) {
    nlohmann::json e{{"index", s.index},
                     {"stop", s.stop},
                     {"row", s.row},
                     {"yaw_deg", s.yaw_deg},
                     {"pitch_deg", s.pitch_deg}};
    if (s.dolly_mm) e["dolly_mm"] = *s.dolly_mm;
    shots.push_back(std::move(e));
  }
  j["shots"] = std::move(shots);
  return j;
}

Expected<CapturePlan> CapturePlan::fromJson(const nlohmann::json& j) {
  try {
    PlanRequest r;
    r.hfov_deg = j.at("hfov_deg").get<double>();
    r.vfov_deg = j.at("vfov_deg").get<double>();
    r.overlap = j.at("overlap").get<double>();
    const std::string kind = j.at("kind").get<std::string>();
    if (kind == "region") {
      const auto& g = j.at("region");
      r.region = Region{g.at("yaw_min_deg").get<double>(), g.at("yaw_max_deg").get<double>(),
                        g.at("pitch_min_deg").get<double>(), g.at("pitch_max_deg").get<double>()};
    } else if (kind == "mask") {
      auto m = SphereMask::fromJson(j.at("mask"));
      if (!m) return std::unexpected(m.error());
      r.mask = std::move(*m);
    } else if (kind != "full") {
      return fail(ErrorCode::kCorrupt,
                  fmt::format("plan kind '{}' is not full, region or mask", kind));
    }
    r.dolly_stops_mm = j.at("dolly_stops_mm").get<std::vector<double>>();
    auto plan = make(r);
    if (!plan) return plan;
    if (plan->toJson().at("shots") != j.at("shots")) {
      return fail(ErrorCode::kCorrupt,
                  "the stored plan's shots differ from the plan its parameters give");
    }
    return plan;
  } catch (const nlohmann::json::exception& e) {
    return fail(ErrorCode::kCorrupt, fmt::format("plan: {}", e.what()));
  }
}

double estimateCaptureSeconds(const CapturePlan& plan, const CaptureTimeModel& m) {
  double t = 0.0;
  const auto& shots = plan.shots();
  for (std::size_t i = 0; i < shots.size(); ++i) {
    if (i > 0) {
      const PlannedShot &a = shots[i - 1], &b = shots[i];
      double move = std::max(std::abs(b.yaw_deg - a.yaw_deg) / m.pan_deg_per_s,
                             std::abs(b.pitch_deg - a.pitch_deg) / m.tilt_deg_per_s);
      if (a.dolly_mm && b.dolly_mm) {
        move = std::max(move, std::abs(*b.dolly_mm - *a.dolly_mm) / m.dolly_mm_per_s);
      }
      t += move;
    }
    t += m.settle_s + m.shot_s;
  }
  return t;
}

Expected<std::vector<double>> dollyStops(int n, double a_mm, double b_mm) {
  if (n < 1 || n > 10000) {
    return fail(ErrorCode::kInvalidArgument, fmt::format("{} dolly stops: need 1..10000", n));
  }
  if (!std::isfinite(a_mm) || !std::isfinite(b_mm)) {
    return fail(ErrorCode::kInvalidArgument, "dolly range is not a number");
  }
  std::vector<double> s;
  for (int i = 0; i < n; ++i) s.push_back(n == 1 ? a_mm : a_mm + (b_mm - a_mm) * i / (n - 1));
  return s;
}

Expected<Region> parseRegion(std::string_view text) {
  double v[4];
  std::size_t pos = 0;
  for (int i = 0; i < 4; ++i) {
    const std::size_t end = i < 3 ? text.find(':', pos) : text.size();
    if (end == std::string_view::npos) break;
    const std::string_view part = text.substr(pos, end - pos);
    const auto [p, ec] = std::from_chars(part.data(), part.data() + part.size(), v[i]);
    if (ec != std::errc() || p != part.data() + part.size() || part.empty()) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("region '{}': '{}' is not a number of degrees", text, part));
    }
    pos = end + 1;
    if (i == 3) {
      Region g{v[0], v[1], v[2], v[3]};
      PlanRequest probe;
      probe.region = g;
      if (auto ok = validate(probe); !ok) return std::unexpected(ok.error());
      return g;
    }
  }
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("region '{}': expected YAW_MIN:YAW_MAX:PITCH_MIN:PITCH_MAX", text));
}

}  // namespace relcam::rig
