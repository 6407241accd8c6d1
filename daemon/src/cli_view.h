#pragma once
// The view options that `relcam render`, `preview` and `plan` share (metric, axis, boost,
// camera, size, look, budget), parsed into a frame the same way for all three.
#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere.h"
#include "relcam/render/pipeline.h"

namespace relcam::cli::detail {

/// "a,b,c": between min_n and max_n finite numbers.
inline Expected<std::vector<double>> parseNumberList(const std::string& text, std::size_t min_n,
                                                     std::size_t max_n, const char* what) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    double x = 0;
    auto [p, ec] = std::from_chars(item.data(), item.data() + item.size(), x);
    if (ec != std::errc() || p != item.data() + item.size() || !std::isfinite(x)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{} '{}': '{}' is not a number", what, text, item));
    }
    v.push_back(x);
  }
  if (v.size() < min_n || v.size() > max_n) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("{} '{}' needs {} to {} comma-separated numbers", what, text, min_n, max_n));
  }
  return v;
}

/// "WxH", each in 1..16384.
inline Expected<std::pair<int, int>> parseSize(const std::string& s) {
  const auto x = s.find('x');
  int w = 0, h = 0;
  if (x != std::string::npos) {
    auto r1 = std::from_chars(s.data(), s.data() + x, w);
    auto r2 = std::from_chars(s.data() + x + 1, s.data() + s.size(), h);
    if (r1.ec == std::errc() && r1.ptr == s.data() + x && r2.ec == std::errc() &&
        r2.ptr == s.data() + s.size() && w > 0 && h > 0 && w <= 16384 && h <= 16384) {
      return std::pair{w, h};
    }
  }
  return fail(ErrorCode::kInvalidArgument,
              fmt::format("--size '{}': expected WxH, each in 1..16384", s));
}

/// The frame that the shared options of `o` describe (before keyframes; filter, colour and
/// the rest are the caller's).
template <class Options>
Expected<render::FrameRenderer::Frame> viewFrame(const Options& o) {
  render::FrameRenderer::Frame f;
  auto params = o.metric.params();
  if (!params) return std::unexpected(params.error());
  f.view.metric = *params;
  auto method = physics::parseMapMethod(o.metric.integrator);
  if (!method) return std::unexpected(method.error());
  f.method = *method;
  auto axis = parseNumberList(o.axis, 2, 2, "--axis");
  if (!axis) return std::unexpected(axis.error());
  f.view.axis_yaw = degToRad((*axis)[0]);
  f.view.axis_pitch = degToRad((*axis)[1]);
  if (!o.boost.empty()) {
    auto b = parseNumberList(o.boost, 3, 3, "--boost");
    if (!b) return std::unexpected(b.error());
    if (!((*b)[0] > -1.0 && (*b)[0] < 1.0)) {
      return fail(ErrorCode::kInvalidArgument, "--boost: BETA must be in (-1, 1)");
    }
    f.view.boost =
        render::Boost{(*b)[0], directionFromYawPitch(degToRad((*b)[1]), degToRad((*b)[2]))};
  }
  auto proj = render::parseProjection(o.camera);
  if (!proj) return std::unexpected(proj.error());
  auto size = parseSize(o.size);
  if (!size) return std::unexpected(size.error());
  auto look = parseNumberList(o.look, 2, 3, "--look");
  if (!look) return std::unexpected(look.error());
  auto& cam = f.settings.camera;
  cam.projection = *proj;
  cam.width = size->first;
  cam.height = size->second;
  cam.fov_deg = *proj == render::Projection::kEquirect ? 360.0 : o.fov_deg;
  cam.yaw = degToRad((*look)[0]);
  cam.pitch = degToRad((*look)[1]);
  cam.roll = look->size() > 2 ? degToRad((*look)[2]) : 0.0;
  if (auto ok = cam.validate(); !ok) return std::unexpected(ok.error());
  if (!(o.budget_px > 0.0 && o.budget_px <= 10.0)) {
    return fail(ErrorCode::kInvalidArgument, "--budget-px must be in (0, 10]");
  }
  f.budget_px = o.budget_px;
  return f;
}

}  // namespace relcam::cli::detail
