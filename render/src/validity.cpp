#include "relcam/render/validity.h"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "relcam/physics/aberration.h"

namespace relcam::render {

namespace {

/// Viewing angles sampled per frame: a grid over the image, its border included.
constexpr int kSamplesX = 48, kSamplesY = 27;

/// Output pixels per source radian at pixel (x, y): 1 / the smaller singular value of the map's
/// Jacobian, by differences one pixel across; nullopt unless all three rays escaped.
std::optional<double> pixelMagnification(const FrameMap& fm, double x, double y,
                                         const SourceSample& s0) {
  const SourceSample sx = fm.at(x + 1.0, y), sy = fm.at(x, y + 1.0);
  if (!sx.escaped() || !sy.escaped()) return std::nullopt;
  const Vec3 t1 = anyPerpendicular(s0.direction), t2 = s0.direction.cross(t1);
  const Vec3 ex = sx.direction - s0.direction, ey = sy.direction - s0.direction;
  Eigen::Matrix2d j;
  j << ex.dot(t1), ey.dot(t1), ex.dot(t2), ey.dot(t2);
  const Eigen::Vector2d sv = Eigen::JacobiSVD<Eigen::Matrix2d>(j).singularValues();
  return sv(1) > 1e-300 ? 1.0 / sv(1) : std::numeric_limits<double>::infinity();
}

}  // namespace

double asymptoteOffset(const physics::MetricParams& p, double theta_obs, double theta_src) {
  using physics::MetricKind;
  switch (p.kind) {
    case MetricKind::kMinkowski: return 0.0;
    case MetricKind::kSchwarzschild: {
      const double r = p.r_obs;
      const double b = r * std::sin(theta_obs) / std::sqrt(1.0 - 2.0 / r);
      return std::abs(b - r * std::sin(theta_src));
    }
    case MetricKind::kKerr: {
      const double r = p.r_obs, a2 = p.a * p.a;
      const double delta = r * r - 2.0 * r + a2;
      const double b = (r * r + a2) * std::sin(theta_obs) / std::sqrt(delta);
      return std::abs(b - std::sqrt(r * r + a2) * std::sin(theta_src));
    }
    case MetricKind::kAlcubierre:
      return (p.radius + 2.0 / p.sigma) * std::abs(std::sin(theta_src - theta_obs));
  }
  return 0.0;
}

Expected<ParallaxEstimate> estimateParallax(const std::vector<FrameRenderer::Frame>& frames,
                                            const ParallaxInputs& in) {
  if (!(in.scene_depth_m > 0.0) || !std::isfinite(in.scene_depth_m)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("scene depth {} m: must be a positive distance", in.scene_depth_m));
  }
  if (!(in.centre_offset_mm >= 0.0) || !std::isfinite(in.centre_offset_mm) || !(in.unit_m >= 0.0) ||
      !std::isfinite(in.unit_m)) {
    return fail(ErrorCode::kInvalidArgument,
                "the optical-centre offset and the metric's unit must be >= 0");
  }
  ParallaxEstimate e;
  e.inputs = in;
  e.flat = true;
  std::vector<double> mags;
  for (const auto& frame : frames) {
    auto fm = FrameMap::make(frame);
    if (!fm) return std::unexpected(fm.error());
    const OutputCamera& cam = frame.settings.camera;
    const bool flat = frame.view.metric.kind == physics::MetricKind::kMinkowski;  // s = 0
    e.flat = e.flat && flat;
    std::vector<double> theta;
    for (int j = 0; j <= kSamplesY; ++j) {
      for (int i = 0; i <= kSamplesX; ++i) {
        // Pixel centres from the first to the last, so the differences stay inside the image.
        const double x = 0.5 + (cam.width - 2.0) * double(i) / kSamplesX;
        const double y = 0.5 + (cam.height - 2.0) * double(j) / kSamplesY;
        const SourceSample s0 = fm->at(x, y);
        if (!s0.escaped()) continue;
        if (auto m = pixelMagnification(*fm, x, y, s0)) mags.push_back(*m);
        if (!flat) {
          if (auto c = fm->cosine(x, y)) theta.push_back(std::acos(*c));
        }
      }
    }
    if (flat) continue;
    auto map = physics::makeAberrationMap(frame.view.metric, frame.method);
    if (!map) return std::unexpected(map.error());
    std::vector<physics::RayResult> rays(theta.size());
    (*map)->evalMany(theta, rays);
    for (std::size_t k = 0; k < theta.size(); ++k) {
      if (!rays[k].escaped()) continue;
      const double s = asymptoteOffset(frame.view.metric, theta[k], rays[k].theta_src);
      if (s > e.asymptote_offset) {
        e.asymptote_offset = s;
        e.asymptote_theta_obs = theta[k];
      }
    }
  }
  e.pixels = mags.size();
  if (!mags.empty()) {
    std::sort(mags.begin(), mags.end());
    e.magnification = mags[std::min(mags.size() - 1, std::size_t(0.95 * double(mags.size())))];
    e.magnification_max = mags.back();
  }
  e.rig_rad = std::atan(in.centre_offset_mm * 1e-3 / in.scene_depth_m);
  e.rig_px = e.rig_rad * e.magnification;
  e.curved_known = in.unit_m > 0.0 || e.flat;
  if (e.curved_known) {
    e.curved_rad = std::atan(e.asymptote_offset * in.unit_m / in.scene_depth_m);
    e.curved_px = e.curved_rad * e.magnification;
  }
  return e;
}

double rigParallaxPxAt(const Visibility& vis, const Vec3& source_direction,
                       const ParallaxInputs& in) {
  const int w = vis.magnification_width, h = w / 2;
  if (w <= 0 || !(in.scene_depth_m > 0.0)) return 0.0;
  const Eigen::Vector2d uv = equirectFromDirection(source_direction.normalized());
  const int i = std::clamp(static_cast<int>(uv.x() * w), 0, w - 1);
  const int j = std::clamp(static_cast<int>(uv.y() * h), 0, h - 1);
  const double m = vis.magnification[std::size_t(j) * std::size_t(w) + std::size_t(i)];
  return std::atan(in.centre_offset_mm * 1e-3 / in.scene_depth_m) * m;
}

std::vector<std::string> ParallaxEstimate::describe() const {
  std::vector<std::string> out;
  out.push_back(fmt::format(
      "rig: {:.3g} px ({:.3g} mm optical-centre offset at {:.3g} m: {:.3g} deg, through {:.0f} "
      "output px per source radian, 95 % of the pixels; the largest, {:.3g}, would make "
      "{:.3g} px)",
      rig_px, inputs.centre_offset_mm, inputs.scene_depth_m, radToDeg(rig_rad), magnification,
      magnification_max, rig_rad * magnification_max));
  if (flat) {
    out.push_back(
        "curved region: none (flat space: a boost bends no ray's line away from the "
        "observer)");
  } else if (curved_known) {
    out.push_back(fmt::format(
        "curved region: {:.3g} px (ray asymptotes up to {:.3g} units = {:.3g} m from the "
        "observer, at theta_obs {:.1f} deg; scene at {:.3g} m: {:.3g} deg)",
        curved_px, asymptote_offset, asymptote_offset * inputs.unit_m,
        radToDeg(asymptote_theta_obs), inputs.scene_depth_m, radToDeg(curved_rad)));
  } else {
    out.push_back(fmt::format(
        "curved region: not estimated (ray asymptotes up to {:.3g} metric units from the "
        "observer; give the metric's unit of length in metres)",
        asymptote_offset));
  }
  return out;
}

nlohmann::json ParallaxEstimate::toJson() const {
  nlohmann::json j = {{"scene_depth_m", inputs.scene_depth_m},
                      {"centre_offset_mm", inputs.centre_offset_mm},
                      {"max_parallax_px", inputs.max_parallax_px},
                      {"magnification_px_per_rad", magnification},
                      {"magnification_max_px_per_rad", magnification_max},
                      {"pixels", pixels},
                      {"rig_deg", radToDeg(rig_rad)},
                      {"rig_px", rig_px},
                      {"asymptote_offset", asymptote_offset},
                      {"asymptote_theta_obs_deg", radToDeg(asymptote_theta_obs)},
                      {"total_px", totalPx()},
                      {"exceeds", exceeds()}};
  j["flat"] = flat;
  if (curved_known) {
    j["unit_m"] = inputs.unit_m;
    j["curved_deg"] = radToDeg(curved_rad);
    j["curved_px"] = curved_px;
  }
  return j;
}

}  // namespace relcam::render
