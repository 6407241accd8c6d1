#include "relcam/rig/kinematics.h"

#include <fmt/format.h>

#include <cmath>
#include <string>

#include "relcam/common/yaml.h"

namespace relcam::rig {

namespace {

nlohmann::json axisJson(const AxisCorrection<double>& a) {
  return {
      {"offset_deg", a.offset_deg}, {"scale", a.scale}, {"quadratic_per_deg", a.quadratic_per_deg}};
}

template <std::size_t N>
nlohmann::json arrayJson(const std::array<double, N>& a) {
  nlohmann::json j = nlohmann::json::array();
  for (double v : a) j.push_back(v);
  return j;
}

Expected<void> onlyKeys(const nlohmann::json& j, std::string_view what,
                        std::initializer_list<std::string_view> keys) {
  if (!j.is_object()) return fail(ErrorCode::kParse, fmt::format("{}: expected an object", what));
  for (const auto& [k, v] : j.items()) {
    bool known = false;
    for (auto key : keys) known = known || k == key;
    if (!known) return fail(ErrorCode::kParse, fmt::format("{}: unknown key '{}'", what, k));
  }
  return {};
}

Expected<double> jsonNumber(const nlohmann::json& j, std::string_view what, const char* key) {
  if (!j.contains(key)) return fail(ErrorCode::kParse, fmt::format("{}: '{}' missing", what, key));
  const auto& v = j.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    return fail(ErrorCode::kParse, fmt::format("{}.{}: expected a finite number", what, key));
  }
  return v.get<double>();
}

template <std::size_t N>
Expected<std::array<double, N>> jsonArray(const nlohmann::json& j, std::string_view what,
                                          const char* key) {
  if (!j.contains(key)) return fail(ErrorCode::kParse, fmt::format("{}: '{}' missing", what, key));
  const auto& v = j.at(key);
  if (!v.is_array() || v.size() != N) {
    return fail(ErrorCode::kParse, fmt::format("{}.{}: expected {} numbers", what, key, N));
  }
  std::array<double, N> a{};
  for (std::size_t i = 0; i < N; ++i) {
    if (!v[i].is_number() || !std::isfinite(v[i].get<double>())) {
      return fail(ErrorCode::kParse, fmt::format("{}.{}: expected {} numbers", what, key, N));
    }
    a[i] = v[i].get<double>();
  }
  return a;
}

Expected<AxisCorrection<double>> axisFromJson(const nlohmann::json& j, const char* key) {
  const std::string what = fmt::format("kinematics.{}", key);
  if (!j.contains(key))
    return fail(ErrorCode::kParse, fmt::format("kinematics: '{}' missing", key));
  const auto& a = j.at(key);
  if (auto r = onlyKeys(a, what, {"offset_deg", "scale", "quadratic_per_deg"}); !r) {
    return std::unexpected(r.error());
  }
  AxisCorrection<double> c;
  for (auto [name, dst] : {std::pair{"offset_deg", &c.offset_deg}, std::pair{"scale", &c.scale},
                           std::pair{"quadratic_per_deg", &c.quadratic_per_deg}}) {
    auto v = jsonNumber(a, what, name);
    if (!v) return std::unexpected(v.error());
    *dst = *v;
  }
  return c;
}

template <std::size_t N>
Expected<std::array<double, N>> yamlArray(const yaml::Node& n) {
  if (!n.isSequence() || n.children().size() != N) {
    return std::unexpected(n.error(fmt::format("expected a list of {} numbers", N)));
  }
  std::array<double, N> a{};
  for (std::size_t i = 0; i < N; ++i) {
    auto v = yaml::asDouble(n.children()[i]);
    if (!v) return std::unexpected(v.error());
    a[i] = *v;
  }
  return a;
}

Expected<AxisCorrection<double>> yamlAxis(const yaml::Node& n, std::string_view what) {
  auto m = yaml::MapReader::of(n, what);
  if (!m) return std::unexpected(m.error());
  AxisCorrection<double> c;
  auto o = m->optional<double>("offset_deg", 0.0);
  if (!o) return std::unexpected(o.error());
  auto s = m->optional<double>("scale", 1.0);
  if (!s) return std::unexpected(s.error());
  auto q = m->optional<double>("quadratic_per_deg", 0.0);
  if (!q) return std::unexpected(q.error());
  if (auto f = m->finish(); !f) return std::unexpected(f.error());
  if (*s < 0.5 || *s > 2.0) return std::unexpected(n.error("scale must be within [0.5, 2]"));
  c.offset_deg = *o;
  c.scale = *s;
  c.quadratic_per_deg = *q;
  return c;
}

}  // namespace

nlohmann::json toJson(const Kinematics& k) {
  return {{"pan_axis_tilt_deg", arrayJson(k.pan_axis_tilt_deg)},
          {"tilt_axis_offset_mm", k.tilt_axis_offset_mm},
          {"tilt_axis_nonorthogonality_deg", k.tilt_axis_nonorthogonality_deg},
          {"camera_offset_mm", arrayJson(k.camera_offset_mm)},
          {"camera_mount_deg", arrayJson(k.camera_mount_deg)},
          {"pan_servo", axisJson(k.pan)},
          {"tilt_servo", axisJson(k.tilt)}};
}

Expected<Kinematics> kinematicsFromJson(const nlohmann::json& j) {
  if (auto r =
          onlyKeys(j, "kinematics",
                   {"pan_axis_tilt_deg", "tilt_axis_offset_mm", "tilt_axis_nonorthogonality_deg",
                    "camera_offset_mm", "camera_mount_deg", "pan_servo", "tilt_servo"});
      !r) {
    return std::unexpected(r.error());
  }
  Kinematics k;
  auto lean = jsonArray<2>(j, "kinematics", "pan_axis_tilt_deg");
  if (!lean) return std::unexpected(lean.error());
  auto off = jsonNumber(j, "kinematics", "tilt_axis_offset_mm");
  if (!off) return std::unexpected(off.error());
  auto no = jsonNumber(j, "kinematics", "tilt_axis_nonorthogonality_deg");
  if (!no) return std::unexpected(no.error());
  auto c = jsonArray<3>(j, "kinematics", "camera_offset_mm");
  if (!c) return std::unexpected(c.error());
  auto m = jsonArray<3>(j, "kinematics", "camera_mount_deg");
  if (!m) return std::unexpected(m.error());
  auto pan = axisFromJson(j, "pan_servo");
  if (!pan) return std::unexpected(pan.error());
  auto tilt = axisFromJson(j, "tilt_servo");
  if (!tilt) return std::unexpected(tilt.error());
  k.pan_axis_tilt_deg = *lean;
  k.tilt_axis_offset_mm = *off;
  k.tilt_axis_nonorthogonality_deg = *no;
  k.camera_offset_mm = *c;
  k.camera_mount_deg = *m;
  k.pan = *pan;
  k.tilt = *tilt;
  return k;
}

Expected<Kinematics> parseKinematics(const yaml::Node& node) {
  auto m = yaml::MapReader::of(node, "kinematics");
  if (!m) return std::unexpected(m.error());
  Kinematics k;
  if (const yaml::Node* n = m->optional("pan_axis_tilt_deg")) {
    auto a = yamlArray<2>(*n);
    if (!a) return std::unexpected(a.error());
    k.pan_axis_tilt_deg = *a;
  }
  auto off = m->optional<double>("tilt_axis_offset_mm", 0.0);
  if (!off) return std::unexpected(off.error());
  k.tilt_axis_offset_mm = *off;
  auto no = m->optional<double>("tilt_axis_nonorthogonality_deg", 0.0);
  if (!no) return std::unexpected(no.error());
  k.tilt_axis_nonorthogonality_deg = *no;
  if (const yaml::Node* n = m->optional("camera_offset_mm")) {
    auto a = yamlArray<3>(*n);
    if (!a) return std::unexpected(a.error());
    k.camera_offset_mm = *a;
  }
  if (const yaml::Node* n = m->optional("camera_mount_deg")) {
    auto a = yamlArray<3>(*n);
    if (!a) return std::unexpected(a.error());
    k.camera_mount_deg = *a;
  }
  if (const yaml::Node* n = m->optional("pan_servo")) {
    auto a = yamlAxis(*n, "kinematics.pan_servo");
    if (!a) return std::unexpected(a.error());
    k.pan = *a;
  }
  if (const yaml::Node* n = m->optional("tilt_servo")) {
    auto a = yamlAxis(*n, "kinematics.tilt_servo");
    if (!a) return std::unexpected(a.error());
    k.tilt = *a;
  }
  if (auto f = m->finish(); !f) return std::unexpected(f.error());
  // Physically sensible bounds: small angles, offsets within the head's size.
  for (double v : k.pan_axis_tilt_deg) {
    if (std::abs(v) > 10) return std::unexpected(node.error("pan_axis_tilt_deg beyond +-10"));
  }
  if (std::abs(k.tilt_axis_nonorthogonality_deg) > 10) {
    return std::unexpected(node.error("tilt_axis_nonorthogonality_deg beyond +-10"));
  }
  for (double v : k.camera_mount_deg) {
    if (std::abs(v) > 30) return std::unexpected(node.error("camera_mount_deg beyond +-30"));
  }
  for (double v : k.camera_offset_mm) {
    if (std::abs(v) > 500) return std::unexpected(node.error("camera_offset_mm beyond +-500"));
  }
  if (std::abs(k.tilt_axis_offset_mm) > 500) {
    return std::unexpected(node.error("tilt_axis_offset_mm beyond +-500"));
  }
  return k;
}

}  // namespace relcam::rig
