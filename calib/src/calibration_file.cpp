#include "relcam/calib/calibration_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "relcam/common/atomic_file.h"
#include "relcam/common/yaml.h"

namespace relcam::calib {
namespace {

std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    if (ch == '"' || ch == '\\') out += '\\';
    out += ch;
  }
  return out + "\"";
}

std::string parameter(double value, bool free, double sd) {
  if (!free) return fmt::format("{{value: {}, fixed: true}}", value);
  if (!std::isfinite(sd)) return fmt::format("{{value: {}, unobservable: true}}", value);
  return fmt::format("{{value: {}, std: {}}}", value, sd);
}

struct Param {
  double value = 0;
  bool free = true;
  double sd = 0;
};

Expected<Param> readParam(const yaml::Node& n, std::string_view name) {
  auto m = yaml::MapReader::of(n, name);
  if (!m) return std::unexpected(m.error());
  Param p;
  auto v = m->required<double>("value");
  if (!v) return std::unexpected(v.error());
  p.value = *v;
  auto fixed = m->optional<bool>("fixed", false);
  if (!fixed) return std::unexpected(fixed.error());
  auto unobs = m->optional<bool>("unobservable", false);
  if (!unobs) return std::unexpected(unobs.error());
  const yaml::Node* sd = m->optional("std");
  const int kinds = (*fixed ? 1 : 0) + (*unobs ? 1 : 0) + (sd != nullptr ? 1 : 0);
  if (kinds != 1) {
    return std::unexpected(
        n.error(fmt::format("{}: give exactly one of std, fixed: true, unobservable: true", name)));
  }
  if (*fixed) {
    p.free = false;
  } else if (*unobs) {
    p.sd = std::numeric_limits<double>::infinity();
  } else {
    auto s = yaml::asDouble(*sd);
    if (!s) return std::unexpected(s.error());
    if (*s < 0) return std::unexpected(sd->error(fmt::format("{}: std must be >= 0", name)));
    p.sd = *s;
  }
  if (auto done = m->finish(); !done) return std::unexpected(done.error());
  return p;
}

}  // namespace

std::string calibrationToYaml(const RigCalibration& cal) {
  std::string y;
  y += "# relcam rig calibration (docs/calib.md)\n";
  y += fmt::format("format: {}\nschema_version: {}\n", kCalibrationFormat,
                   kCalibrationSchemaVersion);
  y += fmt::format("image: {{width: {}, height: {}}}\n", cal.width, cal.height);
  const bool fisheye = cal.lens.model == lens::Lens::Model::kFisheye;
  y += fmt::format("lens:\n  model: {}\n", fisheye ? "fisheye" : "brown-conrady");
  const auto names = lensParamNames(cal.lens.model);
  const auto values = lensToArray(cal.lens);
  for (std::size_t i = 0; i < names.size(); ++i) {
    const bool free = i < cal.lens_free.size() && cal.lens_free[i];
    y += fmt::format("  {}: {}\n", names[i], parameter(values[i], free, cal.lens_std[i]));
  }
  if (fisheye) {
    y +=
        fmt::format("  max_theta_deg: {}\n", cal.lens.fisheye.max_theta * 180.0 / std::numbers::pi);
  }
  y += "kinematics:\n";
  std::array<double, kKinParams> k;
  cal.kinematics.toArray(k.data());
  for (std::size_t i = 0; i < k.size(); ++i) {
    y += fmt::format("  {}: {}\n", kinematicParamNames()[i],
                     parameter(k[i], cal.kinematics_free[i], cal.kinematics_std[i]));
  }
  const Residuals& r = cal.residuals;
  y += fmt::format(
      "residuals: {{rms_px: {}, median_px: {}, max_px: {}, observations: {}, outliers: {}, "
      "tracks: {}, shots: {}}}\n",
      r.rms_px, r.median_px, r.max_px, r.observations, r.outliers, r.tracks, r.shots);
  y += "diagnostics:";
  if (cal.diagnostics.empty()) y += " []";
  y += "\n";
  for (const auto& d : cal.diagnostics) y += "  - " + quoted(d) + "\n";
  return y;
}

Expected<void> writeCalibration(const std::filesystem::path& path, const RigCalibration& cal) {
  return writeFileAtomic(path, calibrationToYaml(cal));
}

Expected<RigCalibration> calibrationFromYaml(std::string_view text, std::string name) {
  auto root = yaml::parseString(text, std::move(name));
  if (!root) return std::unexpected(root.error());
  auto m = yaml::MapReader::of(*root, "calibration");
  if (!m) return std::unexpected(m.error());
  auto format = m->required<std::string>("format");
  if (!format) return std::unexpected(format.error());
  if (*format != kCalibrationFormat) {
    return std::unexpected(root->find("format")->error(
        fmt::format("format is \"{}\", expected \"{}\"", *format, kCalibrationFormat)));
  }
  auto version = m->requiredInteger("schema_version", 1, 1000);
  if (!version) return std::unexpected(version.error());
  if (*version != kCalibrationSchemaVersion) {
    return std::unexpected(root->find("schema_version")
                               ->error(fmt::format("schema_version {} is not supported (this "
                                                   "build reads {})",
                                                   *version, kCalibrationSchemaVersion)));
  }
  RigCalibration cal;
  {
    auto img = m->required("image");
    if (!img) return std::unexpected(img.error());
    auto im = yaml::MapReader::of(**img, "image");
    if (!im) return std::unexpected(im.error());
    auto w = im->requiredInteger("width", 1, 1 << 16);
    if (!w) return std::unexpected(w.error());
    auto h = im->requiredInteger("height", 1, 1 << 16);
    if (!h) return std::unexpected(h.error());
    if (auto done = im->finish(); !done) return std::unexpected(done.error());
    cal.width = static_cast<int>(*w);
    cal.height = static_cast<int>(*h);
  }
  {
    auto ln = m->required("lens");
    if (!ln) return std::unexpected(ln.error());
    auto lm = yaml::MapReader::of(**ln, "lens");
    if (!lm) return std::unexpected(lm.error());
    auto model = lm->required<std::string>("model");
    if (!model) return std::unexpected(model.error());
    if (*model == "fisheye") {
      cal.lens.model = lens::Lens::Model::kFisheye;
    } else if (*model != "brown-conrady") {
      return std::unexpected((*ln)->find("model")->error(
          fmt::format("lens model \"{}\": expected brown-conrady or fisheye", *model)));
    }
    const auto names = lensParamNames(cal.lens.model);
    std::array<double, kMaxLensParams> v{};
    cal.lens_free.assign(names.size(), false);
    for (std::size_t i = 0; i < names.size(); ++i) {
      auto n = lm->required(names[i]);
      if (!n) return std::unexpected(n.error());
      auto p = readParam(**n, names[i]);
      if (!p) return std::unexpected(p.error());
      v[i] = p->value;
      cal.lens_free[i] = p->free;
      cal.lens_std[i] = p->sd;
    }
    if (cal.lens.model == lens::Lens::Model::kFisheye) {
      auto mt = lm->optional<double>("max_theta_deg", 180.0);
      if (!mt) return std::unexpected(mt.error());
      if (!(*mt > 0 && *mt <= 180)) {
        return std::unexpected((*ln)->error("lens max_theta_deg must be in (0, 180]"));
      }
      cal.lens.fisheye.max_theta = *mt * std::numbers::pi / 180.0;
    }
    if (auto done = lm->finish(); !done) return std::unexpected(done.error());
    lensFromArray(cal.lens, v.data());
  }
  {
    auto kn = m->required("kinematics");
    if (!kn) return std::unexpected(kn.error());
    auto km = yaml::MapReader::of(**kn, "kinematics");
    if (!km) return std::unexpected(km.error());
    std::array<double, kKinParams> v{};
    for (std::size_t i = 0; i < v.size(); ++i) {
      const char* key = kinematicParamNames()[i];
      auto n = km->required(key);
      if (!n) return std::unexpected(n.error());
      auto p = readParam(**n, key);
      if (!p) return std::unexpected(p.error());
      v[i] = p->value;
      cal.kinematics_free[i] = p->free;
      cal.kinematics_std[i] = p->sd;
      if (!std::isfinite(p->sd)) cal.unobservable.emplace_back(key);
    }
    if (auto done = km->finish(); !done) return std::unexpected(done.error());
    cal.kinematics = rig::Kinematics::fromArray(v.data());
  }
  for (std::size_t i = 0; i < cal.lens_free.size(); ++i) {
    if (!std::isfinite(cal.lens_std[i])) {
      cal.unobservable.emplace_back(lensParamNames(cal.lens.model)[i]);
    }
  }
  {
    auto rn = m->required("residuals");
    if (!rn) return std::unexpected(rn.error());
    auto rm = yaml::MapReader::of(**rn, "residuals");
    if (!rm) return std::unexpected(rm.error());
    Residuals& r = cal.residuals;
    for (auto [key, dst] : {std::pair<const char*, double*>{"rms_px", &r.rms_px},
                            {"median_px", &r.median_px},
                            {"max_px", &r.max_px}}) {
      auto x = rm->required<double>(key);
      if (!x) return std::unexpected(x.error());
      *dst = *x;
    }
    for (auto [key, dst] : {std::pair<const char*, std::size_t*>{"observations", &r.observations},
                            {"outliers", &r.outliers},
                            {"tracks", &r.tracks},
                            {"shots", &r.shots}}) {
      auto x = rm->requiredInteger(key, 0, std::numeric_limits<long long>::max());
      if (!x) return std::unexpected(x.error());
      *dst = static_cast<std::size_t>(*x);
    }
    if (auto done = rm->finish(); !done) return std::unexpected(done.error());
  }
  if (const yaml::Node* d = m->optional("diagnostics")) {
    if (!d->isSequence()) return std::unexpected(d->error("diagnostics must be a list"));
    for (const auto& item : d->children()) {
      auto s = yaml::asString(item);
      if (!s) return std::unexpected(s.error());
      cal.diagnostics.push_back(*s);
    }
  }
  if (auto done = m->finish(); !done) return std::unexpected(done.error());
  cal.covariance_ok = true;
  return cal;
}

Expected<RigCalibration> readCalibration(const std::filesystem::path& path) {
  auto text = readFile(path, 1u << 20);
  if (!text) return std::unexpected(text.error());
  return calibrationFromYaml(*text, path.string());
}

}  // namespace relcam::calib
