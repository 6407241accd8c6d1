#include "relcam/render/validity.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "relcam/physics/aberration.h"

namespace relcam::render {

namespace {

/// Viewing angles sampled per frame: a grid over the image, its border included.
constexpr int kSamplesX = 48, kSamplesY = 27;

double largestFiniteMagnification(const Visibility& vis, bool& caustic) {
  caustic = !std::isfinite(vis.max_magnification);
  if (!caustic) return vis.max_magnification;
  double m = 0.0;
  for (double c : vis.magnification) {
    if (std::isfinite(c)) m = std::max(m, c);
  }
  return m;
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
                                            const Visibility& vis, const ParallaxInputs& in) {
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
  e.magnification = largestFiniteMagnification(vis, e.caustic);
  e.rig_rad = std::atan(in.centre_offset_mm * 1e-3 / in.scene_depth_m);
  e.rig_px = e.rig_rad * e.magnification;

  e.flat = true;
  for (const auto& frame : frames) {
    if (frame.view.metric.kind == physics::MetricKind::kMinkowski) continue;  // s = 0
    e.flat = false;
    auto fm = FrameMap::make(frame);
    if (!fm) return std::unexpected(fm.error());
    const OutputCamera& cam = frame.settings.camera;
    std::vector<double> theta;
    theta.reserve(std::size_t(kSamplesX + 1) * std::size_t(kSamplesY + 1));
    for (int j = 0; j <= kSamplesY; ++j) {
      for (int i = 0; i <= kSamplesX; ++i) {
        const double x = cam.width * double(i) / kSamplesX, y = cam.height * double(j) / kSamplesY;
        if (auto c = fm->cosine(x, y)) theta.push_back(std::acos(*c));
      }
    }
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
      "rig: {:.3g} px ({:.3g} mm optical-centre offset at {:.3g} m: {:.3g} deg, through up to "
      "{:.0f} output px per source radian{})",
      rig_px, inputs.centre_offset_mm, inputs.scene_depth_m, radToDeg(rig_rad), magnification,
      caustic ? "; unbounded at a caustic, left out" : ""));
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
                      {"caustic", caustic},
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
