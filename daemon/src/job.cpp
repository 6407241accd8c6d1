#include "relcam/daemon/job.h"

#include <fmt/format.h>
#include <xxhash.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "relcam/calib/calibration_file.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"
#include "relcam/common/yaml.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/rig_config.h"

namespace relcam::daemon {

namespace fs = std::filesystem;
using yaml::MapReader;
using yaml::Node;

namespace {

#define RELCAM_TRY(var, expr)                                      \
  auto var##_result = (expr);                                      \
  if (!var##_result) return std::unexpected(var##_result.error()); \
  auto var = std::move(*var##_result)

/// A mapping read strictly, with the dotted field path in every message.
class Fields {
 public:
  static Expected<Fields> of(const Node& n, std::string path) {
    auto m = MapReader::of(n, path);
    if (!m) return std::unexpected(m.error());
    return Fields(std::move(*m), std::move(path));
  }

  [[nodiscard]] std::string field(std::string_view key) const {
    return path_.empty() ? std::string(key) : fmt::format("{}.{}", path_, key);
  }
  [[nodiscard]] const Node& node() const { return m_.node(); }

  const Node* optional(std::string_view key) { return m_.optional(key); }
  Expected<const Node*> required(std::string_view key) {
    const Node* n = m_.optional(key);
    if (n == nullptr) {
      return std::unexpected(node().error(fmt::format("missing field '{}'", field(key))));
    }
    return n;
  }

  Expected<double> number(const Node& n, std::string_view key, double lo, double hi) const {
    auto v = yaml::asDouble(n);
    if (!v) {
      return std::unexpected(
          n.error(fmt::format("{}: expected a finite number, got '{}'", field(key), n.scalar())));
    }
    if (!(*v >= lo && *v <= hi)) {
      return std::unexpected(
          n.error(fmt::format("{}: {} is outside [{}, {}]", field(key), n.scalar(), lo, hi)));
    }
    return *v;
  }
  Expected<double> number(std::string_view key, double fallback, double lo, double hi) {
    const Node* n = optional(key);
    if (n == nullptr) return fallback;
    return number(*n, key, lo, hi);
  }
  Expected<std::optional<double>> maybeNumber(std::string_view key, double lo, double hi) {
    const Node* n = optional(key);
    if (n == nullptr) return std::optional<double>();
    auto v = number(*n, key, lo, hi);
    if (!v) return std::unexpected(v.error());
    return std::optional<double>(*v);
  }
  Expected<long long> integer(std::string_view key, long long fallback, long long lo,
                              long long hi) {
    const Node* n = optional(key);
    if (n == nullptr) return fallback;
    auto v = yaml::asInteger(*n, std::numeric_limits<long long>::min(),
                             std::numeric_limits<long long>::max());
    if (!v) {
      return std::unexpected(
          n->error(fmt::format("{}: expected an integer, got '{}'", field(key), n->scalar())));
    }
    if (*v < lo || *v > hi) {
      return std::unexpected(
          n->error(fmt::format("{}: {} is outside [{}, {}]", field(key), *v, lo, hi)));
    }
    return *v;
  }
  Expected<bool> boolean(std::string_view key, bool fallback) {
    const Node* n = optional(key);
    if (n == nullptr) return fallback;
    auto v = yaml::asBool(*n);
    if (!v) {
      return std::unexpected(
          n->error(fmt::format("{}: expected true or false, got '{}'", field(key), n->scalar())));
    }
    return *v;
  }
  Expected<std::string> text(std::string_view key, std::string fallback) {
    const Node* n = optional(key);
    if (n == nullptr) return fallback;
    if (!n->isScalar()) {
      return std::unexpected(n->error(fmt::format("{}: expected a string", field(key))));
    }
    return n->scalar();
  }
  /// A string from a fixed set.
  Expected<std::string> choice(std::string_view key, std::string fallback,
                               std::initializer_list<std::string_view> allowed) {
    RELCAM_TRY(s, text(key, std::move(fallback)));
    if (std::find(allowed.begin(), allowed.end(), s) == allowed.end()) {
      std::string list;
      for (auto a : allowed) list += fmt::format("{}{}", list.empty() ? "" : ", ", a);
      const Node* n = optional(key);
      return std::unexpected(
          (n ? *n : node()).error(fmt::format("{}: '{}' is not one of {}", field(key), s, list)));
    }
    return s;
  }
  Expected<void> finish() const {
    if (auto ok = m_.finish(); !ok) {
      // MapReader names the mapping by its path already.
      return std::unexpected(ok.error());
    }
    return {};
  }

 private:
  Fields(MapReader m, std::string path) : m_(std::move(m)), path_(std::move(path)) {}
  MapReader m_;
  std::string path_;
};

Error at(const Node& n, std::string_view field, std::string_view message) {
  return n.error(fmt::format("{}: {}", field, message));
}

Expected<void> parseMetric(const Node& n, Job& job) {
  RELCAM_TRY(f, Fields::of(n, "render.metric"));
  RELCAM_TRY(kind_text, f.choice("kind", "", {"minkowski", "schwarzschild", "kerr", "alcubierre"}));
  auto kind = physics::parseMetricKind(kind_text);
  if (!kind) return std::unexpected(at(n, f.field("kind"), kind.error().message));
  physics::MetricParams& p = job.frame.view.metric;
  p.kind = *kind;
  using physics::MetricKind;
  const bool mk = p.kind == MetricKind::kMinkowski, sc = p.kind == MetricKind::kSchwarzschild,
             kr = p.kind == MetricKind::kKerr, al = p.kind == MetricKind::kAlcubierre;
  struct Param {
    const char* key;
    double* value;
    bool allowed, required;
    double lo, hi;
  };
  const Param params[] = {{"beta", &p.beta, mk, mk, -0.999999999, 0.999999999},
                          {"r_obs", &p.r_obs, sc || kr, sc || kr, 0.0, 1e12},
                          {"a", &p.a, kr, kr, -1.0, 1.0},
                          {"v", &p.v, al, al, 0.0, 1e6},
                          {"sigma", &p.sigma, al, false, 1e-6, 1e6},
                          {"radius", &p.radius, al, false, 1e-6, 1e12}};
  for (const Param& q : params) {
    const Node* v = f.optional(q.key);
    if (v != nullptr && !q.allowed) {
      return std::unexpected(
          at(*v, f.field(q.key), fmt::format("not a parameter of the {} metric", kind_text)));
    }
    if (v == nullptr) {
      if (q.required) {
        return std::unexpected(
            at(n, f.field(q.key), fmt::format("the {} metric needs it", kind_text)));
      }
      continue;
    }
    RELCAM_TRY(x, f.number(*v, q.key, q.lo, q.hi));
    *q.value = x;
  }
  RELCAM_TRY(integrator, f.text("integrator", "auto"));
  auto method = physics::parseMapMethod(integrator);
  if (!method) {
    const Node* in = f.optional("integrator");
    return std::unexpected(at(in ? *in : n, f.field("integrator"), method.error().message));
  }
  job.frame.method = *method;
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  if (auto ok = p.validate(); !ok)
    return std::unexpected(at(n, "render.metric", ok.error().message));
  return {};
}

/// {yaw, pitch} in degrees.
Expected<std::pair<double, double>> parseDirection(const Node& n, const std::string& path) {
  RELCAM_TRY(f, Fields::of(n, path));
  RELCAM_TRY(yaw, f.number("yaw", 0.0, -360.0, 360.0));
  RELCAM_TRY(pitch, f.number("pitch", 0.0, -90.0, 90.0));
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  return std::pair{yaw, pitch};
}

Expected<void> parseCamera(const Node& n, Job& job, const JobLimits& limits) {
  RELCAM_TRY(f, Fields::of(n, "render.camera"));
  auto& cam = job.frame.settings.camera;
  RELCAM_TRY(proj, f.choice("projection", "pinhole", {"pinhole", "equirect", "fisheye"}));
  cam.projection = *render::parseProjection(proj);
  RELCAM_TRY(w, f.integer("width", 1280, 1, limits.max_width));
  RELCAM_TRY(h, f.integer("height", 720, 1, limits.max_height));
  cam.width = int(w);
  cam.height = int(h);
  const double fov_max = cam.projection == render::Projection::kPinhole ? 179.0 : 360.0;
  RELCAM_TRY(
      fov, f.number("fov_deg", cam.projection == render::Projection::kEquirect ? 360.0 : 90.0, 0.1,
                    fov_max));
  cam.fov_deg = cam.projection == render::Projection::kEquirect ? 360.0 : fov;
  RELCAM_TRY(yaw, f.number("yaw", 0.0, -360.0, 360.0));
  RELCAM_TRY(pitch, f.number("pitch", 0.0, -90.0, 90.0));
  RELCAM_TRY(roll, f.number("roll", 0.0, -360.0, 360.0));
  cam.yaw = degToRad(yaw);
  cam.pitch = degToRad(pitch);
  cam.roll = degToRad(roll);
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  if (auto ok = cam.validate(); !ok)
    return std::unexpected(at(n, "render.camera", ok.error().message));
  return {};
}

Expected<void> parseRender(const Node& n, Job& job, const JobLimits& limits) {
  RELCAM_TRY(f, Fields::of(n, "render"));
  RELCAM_TRY(metric, f.required("metric"));
  if (auto ok = parseMetric(*metric, job); !ok) return ok;
  if (const Node* a = f.optional("axis")) {
    RELCAM_TRY(d, parseDirection(*a, "render.axis"));
    job.frame.view.axis_yaw = degToRad(d.first);
    job.frame.view.axis_pitch = degToRad(d.second);
  }
  if (const Node* b = f.optional("boost")) {
    RELCAM_TRY(bf, Fields::of(*b, "render.boost"));
    RELCAM_TRY(beta_node, bf.required("beta"));
    RELCAM_TRY(beta, bf.number(*beta_node, "beta", -0.999999999, 0.999999999));
    RELCAM_TRY(yaw, bf.number("yaw", 0.0, -360.0, 360.0));
    RELCAM_TRY(pitch, bf.number("pitch", 0.0, -90.0, 90.0));
    if (auto ok = bf.finish(); !ok) return ok;
    job.frame.view.boost =
        render::Boost{beta, directionFromYawPitch(degToRad(yaw), degToRad(pitch))};
  }
  if (const Node* c = f.optional("camera")) {
    if (auto ok = parseCamera(*c, job, limits); !ok) return ok;
  } else {
    auto& cam = job.frame.settings.camera;
    cam.width = std::min(cam.width, limits.max_width);
    cam.height = std::min(cam.height, limits.max_height);
  }
  RELCAM_TRY(filter, f.text("filter", "bilinear"));
  auto fs = render::parseFilter(filter);
  if (!fs) {
    return std::unexpected(at(*f.optional("filter"), f.field("filter"), fs.error().message));
  }
  if (fs->filter == render::Filter::kSupersample && fs->supersample > limits.max_supersample) {
    return std::unexpected(
        at(*f.optional("filter"), f.field("filter"),
           fmt::format("{} x {} samples exceed the limit of {} x {}", fs->supersample,
                       fs->supersample, limits.max_supersample, limits.max_supersample)));
  }
  job.frame.settings.filter = *fs;
  RELCAM_TRY(budget, f.number("budget_px", 0.05, limits.min_budget_px, 10.0));
  job.frame.budget_px = budget;
  RELCAM_TRY(doppler, f.boolean("doppler", false));
  RELCAM_TRY(searchlight, f.boolean("searchlight", true));
  job.frame.settings.doppler = doppler;
  job.frame.settings.searchlight = searchlight;
  if (const Node* ns = f.optional("no_source")) {
    if (!ns->isSequence() || ns->children().size() < 3 || ns->children().size() > 4) {
      return std::unexpected(at(*ns, f.field("no_source"), "expected [R, G, B] or [R, G, B, A]"));
    }
    float c[4] = {0, 0, 0, 1};
    for (std::size_t i = 0; i < ns->children().size(); ++i) {
      RELCAM_TRY(x, f.number(ns->children()[i], "no_source", 0.0, 1e6));
      c[i] = float(x);
    }
    job.frame.settings.no_source = render::Rgba(c[0], c[1], c[2], c[3]);
  }
  RELCAM_TRY(backend, f.choice("backend", "gl", {"gl", "cpu"}));
  job.backend = backend == "gl" ? render::Backend::kGl : render::Backend::kCpu;
  RELCAM_TRY(samples, f.integer("samples", 4, 1, limits.max_supersample));
  job.reference_samples = int(samples);
  return f.finish();
}

constexpr std::pair<std::string_view, std::string_view> kTracks[] = {
    {"v", "v"},         {"beta", "beta"},   {"r_obs", "r-obs"},      {"a", "a"},
    {"sigma", "sigma"}, {"boost", "boost"}, {"yaw", "yaw"},          {"pitch", "pitch"},
    {"roll", "roll"},   {"fov_deg", "fov"}, {"dolly_mm", "dolly_mm"}};

Expected<void> parseSequence(const Node& n, Job& job, const JobLimits& limits) {
  RELCAM_TRY(f, Fields::of(n, "sequence"));
  RELCAM_TRY(frames, f.integer("frames", 1, 1, limits.max_frames));
  job.frames = int(frames);
  RELCAM_TRY(fps, f.number("fps", 30.0, 1.0, 240.0));
  job.fps = fps;
  if (const Node* k = f.optional("keyframes")) {
    RELCAM_TRY(kf, Fields::of(*k, "sequence.keyframes"));
    for (std::size_t i = 0; i < k->keys().size(); ++i) {
      const std::string& name = k->keys()[i];
      const Node& track = k->children()[i];
      const std::string field = kf.field(name);
      const auto* it = std::find_if(std::begin(kTracks), std::end(kTracks),
                                    [&](const auto& t) { return t.first == name; });
      if (it == std::end(kTracks)) {
        std::string list;
        for (const auto& t : kTracks)
          list += fmt::format("{}{}", list.empty() ? "" : ", ", t.first);
        const yaml::Mark m = k->keyMarks()[i];
        return fail(ErrorCode::kParse, fmt::format("{}:{}:{}: {}: unknown track (known: {})",
                                                   k->file(), m.line, m.column, field, list));
      }
      (void)kf.optional(name);
      // A track must belong to the job's metric (or camera), else it would be silently ignored.
      using physics::MetricKind;
      const MetricKind kind = job.frame.view.metric.kind;
      const std::string_view track_name = it->first;
      const bool fits =
          (track_name == "v" || track_name == "sigma") ? kind == MetricKind::kAlcubierre
          : track_name == "r_obs"
              ? (kind == MetricKind::kSchwarzschild || kind == MetricKind::kKerr)
          : track_name == "a"     ? kind == MetricKind::kKerr
          : track_name == "beta"  ? kind == MetricKind::kMinkowski
          : track_name == "boost" ? job.frame.view.boost.has_value()
          // A path of panoramas: the capture's stops, or a capture set's.
          : track_name == "dolly_mm"
              ? (job.capture && !job.capture->stops_mm.empty()) || job.capture_set.has_value()
              : true;
      if (!fits) {
        return std::unexpected(at(
            track, field,
            track_name == "boost" ? std::string("needs render.boost (its direction)")
            : track_name == "dolly_mm"
                ? std::string("needs dolly stops: capture.stops_mm, or a capture_set shot at "
                              "several stops")
                : fmt::format("not a parameter of the {} metric", physics::metricKindName(kind))));
      }
      if (!track.isSequence() || track.children().empty()) {
        return std::unexpected(at(track, field, "expected a list of [t, value] pairs"));
      }
      if (track.children().size() > std::size_t(limits.max_keys)) {
        return std::unexpected(at(track, field,
                                  fmt::format("{} keys exceed the limit of {}",
                                              track.children().size(), limits.max_keys)));
      }
      std::vector<render::Key> keys;
      for (const Node& pair : track.children()) {
        if (!pair.isSequence() || pair.children().size() != 2) {
          return std::unexpected(at(pair, field, "each key is [t, value]"));
        }
        RELCAM_TRY(t, kf.number(pair.children()[0], name, 0.0, 1.0));
        RELCAM_TRY(value, kf.number(pair.children()[1], name, -1e12, 1e12));
        if (!keys.empty() && t <= keys.back().t) {
          return std::unexpected(at(pair, field, "key times must increase"));
        }
        keys.push_back({t, value});
      }
      if (track_name == "dolly_mm") {
        job.dolly_keys = std::move(keys);  // the runner's, not the renderer's
      } else {
        job.keyframes[std::string(it->second)] = std::move(keys);
      }
    }
    if (auto ok = kf.finish(); !ok) return ok;
  }
  return f.finish();
}

Expected<void> parseOutputs(const Node& n, Job& job) {
  RELCAM_TRY(f, Fields::of(n, "outputs"));
  RELCAM_TRY(png, f.boolean("png", true));
  RELCAM_TRY(exr, f.boolean("exr", false));
  RELCAM_TRY(movie, f.boolean("movie", false));
  RELCAM_TRY(exposure, f.number("exposure", 0.0, -30.0, 30.0));
  RELCAM_TRY(tm, f.choice("tone_map", "clamp", {"clamp", "reinhard", "aces"}));
  job.outputs = {png, exr, movie, exposure, *render::parseToneMap(tm)};
  if (!png && !exr)
    return std::unexpected(at(n, "outputs", "neither png nor exr frames asked for"));
  if (movie && !png) {
    return std::unexpected(
        at(n, "outputs.movie", "the movie is encoded from the PNG frames: set png: true"));
  }
  return f.finish();
}

/// A path the job names, confined to the input roots; errors name the field.
Expected<fs::path> confinedPath(Fields& f, std::string_view key, const Roots& roots,
                                InputKind kind = InputKind::kFile) {
  RELCAM_TRY(n, f.required(key));
  if (!n->isScalar() || n->scalar().empty()) {
    return std::unexpected(at(*n, f.field(key), "expected a path"));
  }
  auto p = confineInput(n->scalar(), roots, kind);
  if (!p) return std::unexpected(at(*n, f.field(key), p.error().message));
  return *p;
}

Expected<void> parseCapture(const Node& n, Job& job, const Roots& roots, const JobLimits& limits) {
  RELCAM_TRY(f, Fields::of(n, "capture"));
  CaptureStage c;
  RELCAM_TRY(rig, confinedPath(f, "rig", roots));
  c.rig = rig;
  // The rig configuration is read now: its errors (file:line:column) come at submit time.
  auto cfg = rig::loadRigConfig(c.rig);
  if (!cfg) return std::unexpected(at(*f.optional("rig"), f.field("rig"), cfg.error().message));
  RELCAM_TRY(plan, f.text("plan", "render"));
  const Node* plan_node = f.optional("plan");
  std::optional<rig::Region> region;
  if (plan.starts_with("region:")) {
    auto g = rig::parseRegion(std::string_view(plan).substr(7));
    if (!g) return std::unexpected(at(*plan_node, f.field("plan"), g.error().message));
    region = *g;
  } else if (plan != "full" && plan != "render") {
    return std::unexpected(at(*plan_node, f.field("plan"),
                              fmt::format("'{}' is not one of full, render, "
                                          "region:YAW_MIN:YAW_MAX:PITCH_MIN:PITCH_MAX",
                                          plan)));
  }
  c.plan = plan;
  RELCAM_TRY(overlap, f.number("overlap", 0.25, 0.0, 0.9));
  c.overlap = overlap;
  RELCAM_TRY(attempts, f.integer("max_attempts", 3, 1, 100));
  c.max_attempts = int(attempts);
  RELCAM_TRY(device_wait, f.number("device_wait_s", 0.0, 0.0, 86400.0));
  c.device_wait_s = device_wait;
  if (f.optional("scene") != nullptr) {
    if (cfg->camera_driver != "sim") {
      return std::unexpected(at(*f.optional("scene"), f.field("scene"),
                                fmt::format("only a simulated camera photographs a panorama; "
                                            "{} has camera driver '{}'",
                                            c.rig.filename().string(), cfg->camera_driver)));
    }
    RELCAM_TRY(scene, confinedPath(f, "scene", roots));
    std::error_code ec;
    const auto size = fs::file_size(scene, ec);
    if (ec || size > limits.max_panorama_bytes) {
      return std::unexpected(at(*f.optional("scene"), f.field("scene"),
                                fmt::format("{} bytes exceed the panorama limit of {}", size,
                                            limits.max_panorama_bytes)));
    }
    c.scene = scene;
  }
  if (const Node* sn = f.optional("stops_mm")) {
    const std::string field = f.field("stops_mm");
    if (!sn->isSequence() || sn->children().empty()) {
      return std::unexpected(at(*sn, field, "expected a list of dolly positions in mm"));
    }
    if (sn->children().size() > kMaxDollyStops) {
      return std::unexpected(at(
          *sn, field,
          fmt::format("{} stops exceed the limit of {}", sn->children().size(), kMaxDollyStops)));
    }
    if (!cfg->mount.dolly) {
      return std::unexpected(at(*sn, field,
                                fmt::format("the rig {} has no dolly axis (mount.axes.dolly)",
                                            c.rig.filename().string())));
    }
    const rig::AxisRange range = cfg->mount.dolly->limits;
    for (const Node& e : sn->children()) {
      RELCAM_TRY(mm, f.number(e, "stops_mm", -1e6, 1e6));
      if (!range.contains(mm)) {
        return std::unexpected(at(e, field,
                                  fmt::format("{} mm is outside the dolly's soft limits [{}, {}]",
                                              mm, range.min, range.max)));
      }
      if (std::find(c.stops_mm.begin(), c.stops_mm.end(), mm) != c.stops_mm.end()) {
        return std::unexpected(at(e, field, fmt::format("{} mm is named twice", mm)));
      }
      c.stops_mm.push_back(mm);
    }
  }
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  c.max_shots = limits.max_shots;
  if (plan != "render") {
    rig::PlanRequest rq;
    rq.hfov_deg = cfg->camera.hfov_deg;
    rq.vfov_deg = rig::verticalFov(cfg->camera.hfov_deg, cfg->camera.width, cfg->camera.height);
    rq.overlap = c.overlap;
    rq.region = region;
    rq.dolly_stops_mm = c.stops_mm;
    auto made = rig::CapturePlan::make(rq);
    if (!made) return std::unexpected(at(n, "capture", made.error().message));
    c.plan_shots = made->shots().size();
    if (auto ok = made->checkLimits(rig::MountLimits{
            cfg->mount.pan.limits, cfg->mount.tilt.limits,
            cfg->mount.dolly ? std::optional(cfg->mount.dolly->limits) : std::nullopt});
        !ok) {
      return std::unexpected(at(n, "capture", ok.error().message));
    }
    if (c.plan_shots > std::size_t(limits.max_shots)) {
      return std::unexpected(at(n, "capture",
                                fmt::format("the plan has {} shots, more than the limit of {}",
                                            c.plan_shots, limits.max_shots)));
    }
  }
  job.capture = std::move(c);
  return {};
}

Expected<void> parseValidity(const Node& n, Job& job) {
  RELCAM_TRY(f, Fields::of(n, "validity"));
  ValidityCheck v;
  v.given = true;
  RELCAM_TRY(depth, f.maybeNumber("scene_depth_m", 1e-3, 1e12));
  v.scene_depth_m = depth;
  RELCAM_TRY(offset, f.maybeNumber("centre_offset_mm", 0.0, 1e4));
  v.centre_offset_mm = offset;
  RELCAM_TRY(unit, f.number("unit_m", 0.0, 0.0, 1e15));
  v.unit_m = unit;
  RELCAM_TRY(max_px, f.number("max_parallax_px", 1.0, 1e-3, 1e6));
  v.max_parallax_px = max_px;
  RELCAM_TRY(strict, f.boolean("strict", false));
  v.strict = strict;
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  if (!v.scene_depth_m && !job.stitch) {
    return std::unexpected(at(n, "validity.scene_depth_m",
                              "needed: only a stitched panorama estimates the scene's depth"));
  }
  job.validity = v;
  return {};
}

Expected<void> parseStitch(const Node& n, Job& job, const Roots& roots, const JobLimits& limits) {
  RELCAM_TRY(f, Fields::of(n, "stitch"));
  StitchStage st;
  RELCAM_TRY(cal, confinedPath(f, "calibration", roots));
  st.calibration = cal;
  if (auto c = calib::readCalibration(st.calibration); !c) {
    return std::unexpected(
        at(*f.optional("calibration"), f.field("calibration"), c.error().message));
  }
  st.max_width = limits.max_stitch_width;
  const Node* w = f.optional("width");
  if (w == nullptr) {
    st.width_from_render = true;
  } else if (w->isScalar() && (w->scalar() == "render" || w->scalar() == "lens")) {
    st.width_from_render = w->scalar() == "render";
  } else {
    if (!yaml::asInteger(*w, std::numeric_limits<long long>::min(),
                         std::numeric_limits<long long>::max())) {
      return std::unexpected(w->error(
          fmt::format("{}: expected render, lens or an even integer, got '{}'", f.field("width"),
                      w->isScalar() ? w->scalar() : std::string("a collection"))));
    }
    RELCAM_TRY(width, f.integer("width", 0, 0, limits.max_stitch_width));
    if (width != 0 && (width < 64 || width % 2 != 0)) {
      return std::unexpected(
          at(*w, f.field("width"), "render, lens, or an even width of at least 64 (0: the lens')"));
    }
    st.width = int(width);
    st.width_from_render = false;
  }
  RELCAM_TRY(bands, f.integer("bands", 5, 0, 10));
  st.bands = int(bands);
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());
  job.stitch = std::move(st);
  return {};
}

}  // namespace

bool validJobName(std::string_view name) {
  if (name.empty() || name.size() > 64 || name.front() == '.') return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

double Job::dollyAt(int k, const std::vector<double>& stops_mm) const {
  const double t = frames > 1 ? double(k) / (frames - 1) : 0.0;
  if (!dolly_keys.empty()) return render::keyValue(dolly_keys, t);
  if (stops_mm.empty()) return 0.0;
  return stops_mm.front() + t * (stops_mm.back() - stops_mm.front());
}

std::size_t Job::stopAt(int k, const std::vector<double>& stops_mm) const {
  const double d = dollyAt(k, stops_mm);
  std::size_t best = 0;
  for (std::size_t i = 1; i < stops_mm.size(); ++i) {
    if (std::abs(stops_mm[i] - d) < std::abs(stops_mm[best] - d)) best = i;
  }
  return best;
}

Expected<render::FrameRenderer::Frame> Job::frameAt(int k) const {
  render::FrameRenderer::Frame f = frame;
  if (keyframes.empty()) return f;
  const double t = frames > 1 ? double(k) / (frames - 1) : 0.0;
  if (auto ok = render::applyKeyframes(keyframes, t, f); !ok) return std::unexpected(ok.error());
  return f;
}

Expected<Job> parseJob(std::string_view text, const std::string& file_name, const Roots& roots,
                       const JobLimits& limits) {
  yaml::Limits yl;
  yl.max_bytes = 256u << 10;
  yl.max_depth = 8;
  yl.max_nodes = 50000;
  yl.max_scalar_bytes = 4096;
  if (text.size() > yl.max_bytes) {
    return fail(ErrorCode::kParse, fmt::format("{}: {} bytes exceed the job size limit of {}",
                                               file_name, text.size(), yl.max_bytes));
  }
  RELCAM_TRY(root, yaml::parseString(text, file_name, yl));
  Job job;
  RELCAM_TRY(f, Fields::of(root, ""));
  RELCAM_TRY(version_node, f.required("version"));
  {
    auto v = yaml::asInteger(*version_node, 0, 1000000);
    if (!v || *v != kJobSchemaVersion) {
      return std::unexpected(at(*version_node, "version",
                                fmt::format("'{}' is not a supported schema version (this relcam "
                                            "reads version {})",
                                            version_node->scalar(), kJobSchemaVersion)));
    }
  }
  const std::string stem = fs::path(file_name).stem().string();
  RELCAM_TRY(name, f.text("name", validJobName(stem) ? stem : std::string("job")));
  if (!validJobName(name)) {
    return std::unexpected(
        at(*f.optional("name"), "name", "1 to 64 of A-Z a-z 0-9 . _ - (not starting with '.')"));
  }
  job.name = name;
  RELCAM_TRY(priority, f.integer("priority", 0, -100, 100));
  job.priority = int(priority);
  // The panorama: a file or a procedural one, or the rig's (capture or capture_set, then stitch).
  const Node* pano_node = f.optional("panorama");
  const Node* capture_node = f.optional("capture");
  const Node* set_node = f.optional("capture_set");
  const Node* stitch_node = f.optional("stitch");
  const int sources =
      int(pano_node != nullptr) + int(capture_node != nullptr) + int(set_node != nullptr);
  if (sources != 1) {
    const Node* second =
        sources == 0 ? &root : (pano_node && capture_node ? capture_node : set_node);
    const char* key = sources == 0             ? "panorama"
                      : second == capture_node ? "capture"
                                               : "capture_set";
    return std::unexpected(
        at(*second, key, "name exactly one of panorama, capture and capture_set"));
  }
  if (pano_node != nullptr) {
    if (stitch_node != nullptr) {
      return std::unexpected(
          at(*stitch_node, "stitch",
             "needs capture or capture_set (a panorama file is already stitched)"));
    }
    if (!pano_node->isScalar()) {
      return std::unexpected(at(*pano_node, "panorama", "expected a path or grid / directions"));
    }
    job.panorama = pano_node->scalar();
    const bool procedural =
        job.panorama == "grid" || job.panorama == "directions" || job.panorama.starts_with("grid:");
    if (procedural) {
      if (job.panorama.starts_with("grid:")) {
        const std::string w = job.panorama.substr(5);
        const bool digits =
            !w.empty() && w.size() <= 5 &&
            std::all_of(w.begin(), w.end(), [](char c) { return c >= '0' && c <= '9'; });
        if (!digits || std::stoi(w) < 16 || std::stoi(w) > 16384) {
          return std::unexpected(at(*pano_node, "panorama", "grid:WIDTH needs WIDTH in 16..16384"));
        }
      }
    } else {
      auto p = confineInput(job.panorama, roots);
      if (!p) return std::unexpected(at(*pano_node, "panorama", p.error().message));
      std::error_code ec;
      const auto size = fs::file_size(*p, ec);
      if (ec || size > limits.max_panorama_bytes) {
        return std::unexpected(at(*pano_node, "panorama",
                                  fmt::format("{} bytes exceed the panorama limit of {}", size,
                                              limits.max_panorama_bytes)));
      }
      job.panorama_path = *p;
    }
  } else {
    if (stitch_node == nullptr) {
      return std::unexpected(at(capture_node ? *capture_node : *set_node,
                                capture_node ? "capture" : "capture_set",
                                "needs a stitch section (the rig's calibration)"));
    }
    if (capture_node != nullptr) {
      if (auto ok = parseCapture(*capture_node, job, roots, limits); !ok)
        return std::unexpected(ok.error());
    } else {
      RELCAM_TRY(set, confinedPath(f, "capture_set", roots, InputKind::kDirectory));
      job.capture_set = set;
    }
    if (auto ok = parseStitch(*stitch_node, job, roots, limits); !ok)
      return std::unexpected(ok.error());
    job.panorama = "stitched";
  }
  RELCAM_TRY(render_node, f.required("render"));
  if (auto ok = parseRender(*render_node, job, limits); !ok) return std::unexpected(ok.error());
  const Node* seq = f.optional("sequence");
  if (seq != nullptr) {
    if (auto ok = parseSequence(*seq, job, limits); !ok) return std::unexpected(ok.error());
  }
  if (const Node* o = f.optional("outputs")) {
    if (auto ok = parseOutputs(*o, job); !ok) return std::unexpected(ok.error());
  }
  if (const Node* v = f.optional("validity")) {
    if (auto ok = parseValidity(*v, job); !ok) return std::unexpected(ok.error());
  }
  if (auto ok = f.finish(); !ok) return std::unexpected(ok.error());

  // Bounds over the whole job.
  const auto& cam = job.frame.settings.camera;
  double spp = 1.0;
  if (job.backend == render::Backend::kCpu)
    spp = double(job.reference_samples) * job.reference_samples;
  if (job.frame.settings.filter.filter == render::Filter::kSupersample) {
    spp = double(job.frame.settings.filter.supersample) * job.frame.settings.filter.supersample;
  }
  const double total = double(cam.width) * cam.height * job.frames * spp;
  if (total > limits.max_total_samples) {
    return std::unexpected(
        at(seq ? *seq : root, "sequence.frames",
           fmt::format("{} x {} x {} frames x {} samples = {:.3g} samples exceed "
                       "the job limit of {:.3g}",
                       cam.width, cam.height, job.frames, spp, total, limits.max_total_samples)));
  }
  if ((!job.keyframes.empty() || !job.dolly_keys.empty()) && job.frames < 2) {
    return std::unexpected(
        at(seq ? *seq : root, "sequence.keyframes", "keyframes need frames >= 2"));
  }
  // Every keyed time gives a valid frame (the parameters' domains are intervals, so the
  // straight segments in between stay valid too).
  std::vector<double> times{0.0, 1.0};
  for (const auto& [track, keys] : job.keyframes) {
    for (const render::Key& key : keys) times.push_back(key.t);
  }
  for (double t : times) {
    render::FrameRenderer::Frame fr = job.frame;
    if (auto ok = render::applyKeyframes(job.keyframes, t, fr); !ok) {
      return std::unexpected(at(seq ? *seq : root, "sequence.keyframes",
                                fmt::format("at t = {}: {}", t, ok.error().message)));
    }
  }
  return job;
}

Expected<Job> loadJob(const fs::path& path, const Roots& roots, const JobLimits& limits) {
  std::error_code ec;
  const auto st = fs::symlink_status(path, ec);
  if (ec || !fs::is_regular_file(st)) {
    return fail(ErrorCode::kIo, fmt::format("{}: not a regular file", path.string()),
                ec ? ec.value() : EINVAL);
  }
  const auto size = fs::file_size(path, ec);
  if (!ec && size > (256u << 10)) {
    return fail(ErrorCode::kParse, fmt::format("{}: {} bytes exceed the job size limit of {}",
                                               path.string(), size, 256u << 10));
  }
  RELCAM_TRY(text, readFile(path, 256u << 10));
  return parseJob(text, path.string(), roots, limits);
}

std::string describeJob(const Job& job) {
  const auto& f = job.frame;
  const auto& c = f.settings.camera;
  nlohmann::ordered_json j;
  j["version"] = job.version;
  j["name"] = job.name;
  j["priority"] = job.priority;
  if (job.stitch) {
    // What the stitched panorama depends on (its path, OUT/panorama.exr, is the runner's).
    if (job.capture) {
      const CaptureStage& cs = *job.capture;
      j["capture"] = {{"rig", cs.rig.string()},
                      {"plan", cs.plan},
                      {"overlap", cs.overlap},
                      {"max_attempts", cs.max_attempts},
                      {"scene", cs.scene ? cs.scene->string() : ""}};
      if (!cs.stops_mm.empty()) j["capture"]["stops_mm"] = cs.stops_mm;
    } else {
      j["capture_set"] = job.capture_set->string();
    }
    j["stitch"] = {
        {"calibration", job.stitch->calibration.string()},
        {"width", job.stitch->width_from_render ? nlohmann::ordered_json("render")
                                                : nlohmann::ordered_json(job.stitch->width)},
        {"bands", job.stitch->bands}};
  } else {
    j["panorama"] = job.panorama_path ? job.panorama_path->string() : job.panorama;
  }
  j["metric"] = f.view.metric.describe();
  j["integrator"] = physics::mapMethodName(f.method);
  j["axis_deg"] = {radToDeg(f.view.axis_yaw), radToDeg(f.view.axis_pitch)};
  if (f.view.boost) {
    j["boost"] = {f.view.boost->beta, f.view.boost->direction.x(), f.view.boost->direction.y(),
                  f.view.boost->direction.z()};
  }
  j["camera"] = {std::string(render::projectionName(c.projection)),
                 c.width,
                 c.height,
                 c.fov_deg,
                 c.yaw,
                 c.pitch,
                 c.roll};
  j["filter"] = render::filterName(f.settings.filter);
  j["budget_px"] = f.budget_px;
  j["doppler"] = f.settings.doppler;
  j["searchlight"] = f.settings.searchlight;
  j["no_source"] = {f.settings.no_source.x(), f.settings.no_source.y(), f.settings.no_source.z(),
                    f.settings.no_source.w()};
  j["backend"] = job.backend == render::Backend::kGl ? "gl" : "cpu";
  j["samples"] = job.reference_samples;
  j["frames"] = job.frames;
  j["fps"] = job.fps;
  nlohmann::ordered_json k = nlohmann::ordered_json::object();
  for (const auto& [name, keys] : job.keyframes) {
    for (const auto& key : keys) k[name].push_back({key.t, key.value});
  }
  for (const auto& key : job.dolly_keys) k["dolly_mm"].push_back({key.t, key.value});
  j["keyframes"] = k;
  if (job.validity.given) {
    const ValidityCheck& v = job.validity;
    j["validity"] = {{"scene_depth_m", v.scene_depth_m ? *v.scene_depth_m : 0.0},
                     {"centre_offset_mm", v.centre_offset_mm ? *v.centre_offset_mm : -1.0},
                     {"unit_m", v.unit_m},
                     {"max_parallax_px", v.max_parallax_px},
                     {"strict", v.strict}};
  }
  j["outputs"] = {{"png", job.outputs.png},
                  {"exr", job.outputs.exr},
                  {"movie", job.outputs.movie},
                  {"exposure", job.outputs.exposure},
                  {"tone_map", int(job.outputs.tone_map)}};
  return j.dump();
}

std::string jobHash(const Job& job) {
  const std::string s = describeJob(job);
  return fmt::format("{:016x}", XXH3_64bits(s.data(), s.size()));
}

}  // namespace relcam::daemon
