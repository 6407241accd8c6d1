#include "relcam/render/keyframes.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>

namespace relcam::render {

namespace {
constexpr std::string_view kNames[] = {"v",     "beta", "r-obs", "a",    "sigma",
                                       "boost", "yaw",  "pitch", "roll", "fov"};

Expected<double> number(std::string_view s, std::string_view item) {
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("keyframe '{}': '{}' is not a number", item, s));
  }
  return v;
}
}  // namespace

Expected<Keyframes> parseKeyframes(std::string_view text) {
  Keyframes out;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    const std::string_view item = text.substr(pos, comma - pos);
    pos = comma + 1;
    if (item.empty()) {
      return fail(ErrorCode::kInvalidArgument, fmt::format("keyframes '{}': empty item", text));
    }
    const std::size_t eq = item.find('='), at = item.find('@');
    if (eq == std::string_view::npos || at == std::string_view::npos || at < eq) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("keyframe '{}': expected NAME=VALUE@T", item));
    }
    const std::string name(item.substr(0, eq));
    if (std::find(std::begin(kNames), std::end(kNames), name) == std::end(kNames)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("keyframe '{}': unknown parameter '{}' (v, beta, r-obs, a, sigma, "
                              "boost, yaw, pitch, roll, fov)",
                              item, name));
    }
    auto value = number(item.substr(eq + 1, at - eq - 1), item);
    if (!value) return std::unexpected(value.error());
    auto t = number(item.substr(at + 1), item);
    if (!t) return std::unexpected(t.error());
    if (*t < 0.0 || *t > 1.0) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("keyframe '{}': time {} outside [0, 1]", item, *t));
    }
    auto& track = out[name];
    for (const Key& k : track) {
      if (k.t == *t) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("keyframe '{}': {} already has a key at {}", item, name, *t));
      }
    }
    track.push_back({*t, *value});
    if (comma == text.size()) break;
  }
  for (auto& [name, track] : out) {
    std::sort(track.begin(), track.end(), [](const Key& a, const Key& b) { return a.t < b.t; });
  }
  return out;
}

double keyValue(const std::vector<Key>& keys, double t) {
  if (keys.empty()) return 0.0;
  if (t <= keys.front().t) return keys.front().value;
  if (t >= keys.back().t) return keys.back().value;
  for (std::size_t i = 1; i < keys.size(); ++i) {
    if (t <= keys[i].t) {
      const double f = (t - keys[i - 1].t) / (keys[i].t - keys[i - 1].t);
      return keys[i - 1].value + f * (keys[i].value - keys[i - 1].value);
    }
  }
  return keys.back().value;
}

Expected<void> applyKeyframes(const Keyframes& k, double t, FrameRenderer::Frame& f) {
  for (const auto& [name, keys] : k) {
    const double v = keyValue(keys, t);
    auto& m = f.view.metric;
    auto& c = f.settings.camera;
    if (name == "v") m.v = v;
    if (name == "beta") m.beta = v;
    if (name == "r-obs") m.r_obs = v;
    if (name == "a") m.a = v;
    if (name == "sigma") m.sigma = v;
    if (name == "yaw") c.yaw = degToRad(v);
    if (name == "pitch") c.pitch = degToRad(v);
    if (name == "roll") c.roll = degToRad(v);
    if (name == "fov") c.fov_deg = v;
    if (name == "boost") {
      if (!(v > -1.0 && v < 1.0)) {
        return fail(ErrorCode::kInvalidArgument, fmt::format("boost {} outside (-1, 1)", v));
      }
      const Vec3 dir = f.view.boost ? f.view.boost->direction
                                    : directionFromYawPitch(f.view.axis_yaw, f.view.axis_pitch);
      f.view.boost = Boost{v, dir};
    }
  }
  if (auto ok = f.view.metric.validate(); !ok) return ok;
  return f.settings.camera.validate();
}

}  // namespace relcam::render
