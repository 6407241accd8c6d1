#include "relcam/rig/sim_scene.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <thread>

#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"

namespace relcam::rig {

namespace {

using Eigen::Vector3d;
using Eigen::Vector3f;

constexpr std::uint64_t splitmix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

std::uint64_t hashCell(std::uint64_t seed, long long i, long long j, long long k = 0) {
  std::uint64_t h = splitmix(seed);
  h = splitmix(h ^ static_cast<std::uint64_t>(i));
  h = splitmix(h ^ static_cast<std::uint64_t>(j));
  return splitmix(h ^ static_cast<std::uint64_t>(k));
}

/// Uniform in [0, 1) from 24 bits of `h` starting at `shift`.
float unit24(std::uint64_t h, int shift) {
  return static_cast<float>((h >> shift) & 0xffffffu) / 16777216.0f;
}

Vector3f checkerAlbedo(const SceneTexture& tex, long long i, long long j, long long k, bool odd) {
  const std::uint64_t h = hashCell(tex.seed, i, j, k);
  const float b = odd ? 0.55f + 0.45f * unit24(h, 0) : 0.06f + 0.14f * unit24(h, 0);
  const Vector3f tint(1.0f + 0.3f * (unit24(h, 24) - 0.5f), 1.0f,
                      1.0f + 0.3f * (unit24(h, 40) - 0.5f));
  return b * tex.colour.cwiseProduct(tint);
}

Vector3f rectAlbedo(const SceneTexture& tex, double s, double t) {
  if (tex.kind == SceneTexture::Kind::kSpot) {
    return s * s + t * t <= tex.cell_mm * tex.cell_mm ? tex.colour : Vector3f::Zero();
  }
  const auto i = static_cast<long long>(std::floor(s / tex.cell_mm));
  const auto j = static_cast<long long>(std::floor(t / tex.cell_mm));
  return checkerAlbedo(tex, i, j, 0, ((i + j) & 1) != 0);
}

Vector3f sphereAlbedo(const SceneTexture& tex, const Vector3d& local) {
  if (tex.kind == SceneTexture::Kind::kSpot) {
    // A spot at the sphere's top.
    return (local - local.norm() * Vector3d::UnitZ()).norm() <= tex.cell_mm ? tex.colour
                                                                            : Vector3f::Zero();
  }
  const auto i = static_cast<long long>(std::floor(local.x() / tex.cell_mm));
  const auto j = static_cast<long long>(std::floor(local.y() / tex.cell_mm));
  const auto k = static_cast<long long>(std::floor(local.z() / tex.cell_mm));
  return checkerAlbedo(tex, i, j, k, ((i + j + k) & 1) != 0);
}

Eigen::Vector4d boundOf(const SceneObject& o) {
  Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& f : o.faces) {
    for (int a = -1; a <= 1; a += 2) {
      for (int b = -1; b <= 1; b += 2) {
        const Vector3d p = f.centre_mm + a * f.half_u_mm * f.u + b * f.half_v_mm * f.v;
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
    }
  }
  const Vector3d c = 0.5 * (lo + hi);
  double r = 0;
  for (const auto& f : o.faces) {
    for (int a = -1; a <= 1; a += 2) {
      for (int b = -1; b <= 1; b += 2) {
        r = std::max(r, (f.centre_mm + a * f.half_u_mm * f.u + b * f.half_v_mm * f.v - c).norm());
      }
    }
  }
  return {c.x(), c.y(), c.z(), r * (1 + 1e-9) + 1e-6};
}

nlohmann::json vec(const Vector3d& v) { return {v.x(), v.y(), v.z()}; }

/// A malformed file, thrown and caught inside this file only (with nlohmann's own errors).
struct BadJson : std::runtime_error {
  using std::runtime_error::runtime_error;
};

Vector3d vecFrom(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 3) throw BadJson("expected 3 numbers");
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

nlohmann::json textureJson(const SceneTexture& t) {
  return {{"kind", t.kind == SceneTexture::Kind::kSpot ? "spot" : "checker"},
          {"cell_mm", t.cell_mm},
          {"colour", {t.colour.x(), t.colour.y(), t.colour.z()}},
          {"seed", t.seed}};
}

SceneTexture textureFrom(const nlohmann::json& j) {
  SceneTexture t;
  const auto kind = j.at("kind").get<std::string>();
  if (kind != "spot" && kind != "checker") {
    throw BadJson("texture kind: checker or spot");
  }
  t.kind = kind == "spot" ? SceneTexture::Kind::kSpot : SceneTexture::Kind::kChecker;
  t.cell_mm = j.at("cell_mm").get<double>();
  const Vector3d c = vecFrom(j.at("colour"));
  t.colour = c.cast<float>();
  t.seed = j.at("seed").get<std::uint64_t>();
  if (!(t.cell_mm > 0)) throw BadJson("cell_mm must be > 0");
  return t;
}

}  // namespace

std::uint8_t linearToSrgb8(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<std::uint8_t>(std::lround(s * 255.0f));
}

// ---------------------------------------------------------------------------------------------
// Near geometry

void NearGeometry::finalise() {
  bounds.clear();
  normals.clear();
  for (const auto& o : objects) {
    bounds.push_back(boundOf(o));
    std::vector<Vector3d> n;
    for (const auto& f : o.faces) n.push_back(f.u.cross(f.v));
    normals.push_back(std::move(n));
  }
}

void NearGeometry::addRect(std::string name, const SceneRect& rect) {
  SceneObject o;
  o.name = std::move(name);
  o.faces.push_back(rect);
  objects.push_back(std::move(o));
  finalise();
}

void NearGeometry::addBox(std::string name, const Vector3d& c, const Vector3d& size, double yaw_deg,
                          const SceneTexture& texture) {
  const double y = degToRad(yaw_deg);
  // Box axes: ex, ey turned by yaw (positive = right turn, as everywhere), ez up.
  const Vector3d ex(std::cos(y), -std::sin(y), 0), ey(std::sin(y), std::cos(y), 0),
      ez = Vector3d::UnitZ();
  const Vector3d h = 0.5 * size;
  SceneObject o;
  o.name = std::move(name);
  auto face = [&](const Vector3d& n, double hn, const Vector3d& u, double hu, const Vector3d& v,
                  double hv, std::uint64_t salt) {
    SceneRect r;
    r.centre_mm = c + hn * n;
    r.u = u;
    r.v = v;
    r.half_u_mm = hu;
    r.half_v_mm = hv;
    r.texture = texture;
    r.texture.seed = splitmix(texture.seed + salt);
    o.faces.push_back(r);
  };
  face(ex, h.x(), ey, h.y(), ez, h.z(), 1);
  face(-ex, h.x(), ey, h.y(), ez, h.z(), 2);
  face(ey, h.y(), ex, h.x(), ez, h.z(), 3);
  face(-ey, h.y(), ex, h.x(), ez, h.z(), 4);
  face(ez, h.z(), ex, h.x(), ey, h.y(), 5);
  face(-ez, h.z(), ex, h.x(), ey, h.y(), 6);
  objects.push_back(std::move(o));
  finalise();
}

NearGeometry NearGeometry::defaultRoom() {
  NearGeometry g;
  auto tex = [](double cell, Vector3f colour, std::uint64_t seed) {
    SceneTexture t;
    t.cell_mm = cell;
    t.colour = colour;
    t.seed = seed;
    return t;
  };
  SceneRect floor;
  floor.centre_mm = {0, 0, -1200};
  floor.u = Vector3d::UnitX();
  floor.v = Vector3d::UnitY();
  floor.half_u_mm = floor.half_v_mm = 5000;
  floor.texture = tex(300, {0.55f, 0.5f, 0.45f}, 11);
  g.addRect("floor", floor);
  SceneRect wall;
  wall.centre_mm = {-4500, 0, 300};
  wall.u = Vector3d::UnitY();
  wall.v = Vector3d::UnitZ();
  wall.half_u_mm = 3500;
  wall.half_v_mm = 1500;
  wall.texture = tex(250, {0.7f, 0.7f, 0.75f}, 12);
  g.addRect("wall", wall);
  SceneRect poster;
  poster.centre_mm = {4800, -1500, 400};
  poster.u = Vector3d::UnitY();
  poster.v = Vector3d::UnitZ();
  poster.half_u_mm = 800;
  poster.half_v_mm = 600;
  poster.texture = tex(60, {0.9f, 0.85f, 0.6f}, 18);
  g.addRect("poster", poster);
  g.addBox("crate", {1500, 800, -750}, {600, 600, 900}, 20, tex(100, {0.8f, 0.55f, 0.3f}, 13));
  g.addBox("cube", {-900, -1200, -1000}, {400, 400, 400}, -35, tex(80, {0.4f, 0.6f, 0.85f}, 14));
  g.addBox("pillar", {600, -2500, -100}, {300, 300, 2200}, 0, tex(120, {0.75f, 0.75f, 0.7f}, 15));
  g.spheres.push_back({{450, 300, -300}, 120, tex(40, {0.9f, 0.3f, 0.3f}, 16)});
  g.spheres.push_back({{3500, 1800, 200}, 500, tex(150, {0.3f, 0.8f, 0.4f}, 17)});
  return g;
}

std::optional<NearGeometry::Hit> NearGeometry::intersect(const Vector3d& o,
                                                         const Vector3d& d) const {
  constexpr double kMinT = 1e-6;
  double best = std::numeric_limits<double>::infinity();
  const SceneRect* best_rect = nullptr;
  double best_s = 0, best_q = 0;
  const SceneSphere* best_sphere = nullptr;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const auto& faces = objects[i].faces;
    if (faces.size() > 1) {  // a single face is as quick to test as its bound
      const Eigen::Vector4d& b = bounds[i];
      const Vector3d oc = b.head<3>() - o;
      const double tca = oc.dot(d);
      const double d2 = oc.squaredNorm() - tca * tca;
      const double r2 = b.w() * b.w();
      if (d2 > r2 || tca + b.w() < 0) continue;
      if (tca - std::sqrt(std::max(0.0, r2 - d2)) > best) continue;
    }
    for (std::size_t fi = 0; fi < faces.size(); ++fi) {
      const SceneRect& f = faces[fi];
      const Vector3d& n = normals[i][fi];
      const double denom = d.dot(n);
      if (std::abs(denom) < 1e-12) continue;
      const Vector3d co = f.centre_mm - o;
      const double t = co.dot(n) / denom;
      if (t <= kMinT || t >= best) continue;
      const Vector3d p = t * d - co;
      const double s = p.dot(f.u);
      if (std::abs(s) > f.half_u_mm) continue;
      const double q = p.dot(f.v);
      if (std::abs(q) > f.half_v_mm) continue;
      best = t;
      best_rect = &f;
      best_sphere = nullptr;
      best_s = s;
      best_q = q;
    }
  }
  for (const SceneSphere& s : spheres) {
    const Vector3d oc = s.centre_mm - o;
    const double tca = oc.dot(d);
    const double d2 = oc.squaredNorm() - tca * tca;
    const double r2 = s.radius_mm * s.radius_mm;
    if (d2 > r2) continue;
    const double thc = std::sqrt(r2 - d2);
    double t = tca - thc;
    if (t <= kMinT) t = tca + thc;  // from inside
    if (t <= kMinT || t >= best) continue;
    best = t;
    best_sphere = &s;
    best_rect = nullptr;
  }
  if (best_rect != nullptr) return Hit{best, rectAlbedo(best_rect->texture, best_s, best_q)};
  if (best_sphere != nullptr) {
    return Hit{best, sphereAlbedo(best_sphere->texture, o + best * d - best_sphere->centre_mm)};
  }
  return std::nullopt;
}

nlohmann::json NearGeometry::toJson() const {
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : objects) {
    nlohmann::json faces = nlohmann::json::array();
    for (const auto& f : o.faces) {
      faces.push_back({{"centre_mm", vec(f.centre_mm)},
                       {"u", vec(f.u)},
                       {"v", vec(f.v)},
                       {"half_u_mm", f.half_u_mm},
                       {"half_v_mm", f.half_v_mm},
                       {"texture", textureJson(f.texture)}});
    }
    objs.push_back({{"name", o.name}, {"faces", faces}});
  }
  nlohmann::json sph = nlohmann::json::array();
  for (const auto& s : spheres) {
    sph.push_back({{"centre_mm", vec(s.centre_mm)},
                   {"radius_mm", s.radius_mm},
                   {"texture", textureJson(s.texture)}});
  }
  return {{"objects", objs}, {"spheres", sph}};
}

Expected<NearGeometry> NearGeometry::fromJson(const nlohmann::json& j) {
  try {
    NearGeometry g;
    for (const auto& o : j.at("objects")) {
      SceneObject so;
      so.name = o.at("name").get<std::string>();
      for (const auto& f : o.at("faces")) {
        SceneRect r;
        r.centre_mm = vecFrom(f.at("centre_mm"));
        r.u = vecFrom(f.at("u"));
        r.v = vecFrom(f.at("v"));
        r.half_u_mm = f.at("half_u_mm").get<double>();
        r.half_v_mm = f.at("half_v_mm").get<double>();
        r.texture = textureFrom(f.at("texture"));
        if (std::abs(r.u.norm() - 1) > 1e-9 || std::abs(r.v.norm() - 1) > 1e-9 ||
            std::abs(r.u.dot(r.v)) > 1e-9) {
          return fail(ErrorCode::kParse, fmt::format("near geometry '{}': u and v must be "
                                                     "perpendicular unit vectors",
                                                     so.name));
        }
        so.faces.push_back(r);
      }
      g.objects.push_back(std::move(so));
    }
    for (const auto& s : j.at("spheres")) {
      g.spheres.push_back({vecFrom(s.at("centre_mm")), s.at("radius_mm").get<double>(),
                           textureFrom(s.at("texture"))});
    }
    g.finalise();
    return g;
  } catch (const std::exception& e) {  // nlohmann::json::exception or BadJson
    return fail(ErrorCode::kParse, fmt::format("near geometry: {}", e.what()));
  }
}

// ---------------------------------------------------------------------------------------------
// Lens JSON

nlohmann::json toJson(const lens::Lens& l) {
  if (l.model == lens::Lens::Model::kFisheye) {
    const auto& f = l.fisheye;
    return {{"model", "fisheye"}, {"f", f.f},   {"cx", f.cx},
            {"cy", f.cy},         {"k1", f.k1}, {"k2", f.k2},
            {"k3", f.k3},         {"k4", f.k4}, {"max_theta_deg", radToDeg(f.max_theta)}};
  }
  const auto& b = l.brown;
  return {{"model", "brown-conrady"},
          {"fx", b.fx},
          {"fy", b.fy},
          {"cx", b.cx},
          {"cy", b.cy},
          {"k1", b.k1},
          {"k2", b.k2},
          {"k3", b.k3},
          {"p1", b.p1},
          {"p2", b.p2}};
}

Expected<lens::Lens> lensFromJson(const nlohmann::json& j) {
  try {
    lens::Lens l;
    const auto model = j.at("model").get<std::string>();
    auto num = [&](const char* k) {
      const double v = j.at(k).get<double>();
      if (!std::isfinite(v)) throw BadJson(fmt::format("{} is not finite", k));
      return v;
    };
    if (model == "fisheye") {
      l.model = lens::Lens::Model::kFisheye;
      auto& f = l.fisheye;
      f.f = num("f"), f.cx = num("cx"), f.cy = num("cy");
      f.k1 = num("k1"), f.k2 = num("k2"), f.k3 = num("k3"), f.k4 = num("k4");
      f.max_theta = degToRad(num("max_theta_deg"));
      if (!(f.f > 0)) return fail(ErrorCode::kParse, "lens: f must be > 0");
    } else if (model == "brown-conrady") {
      auto& b = l.brown;
      b.fx = num("fx"), b.fy = num("fy"), b.cx = num("cx"), b.cy = num("cy");
      b.k1 = num("k1"), b.k2 = num("k2"), b.k3 = num("k3"), b.p1 = num("p1"), b.p2 = num("p2");
      if (!(b.fx > 0 && b.fy > 0)) return fail(ErrorCode::kParse, "lens: fx, fy must be > 0");
    } else {
      return fail(ErrorCode::kParse,
                  fmt::format("lens model '{}': brown-conrady or fisheye", model));
    }
    return l;
  } catch (const std::exception& e) {  // nlohmann::json::exception or BadJson
    return fail(ErrorCode::kParse, fmt::format("lens: {}", e.what()));
  }
}

nlohmann::json SceneOptions::toJson() const {
  return {{"width", width},
          {"height", height},
          {"lens", rig::toJson(lens)},
          {"kinematics", rig::toJson(kinematics)},
          {"dolly_direction", {dolly_direction.x(), dolly_direction.y(), dolly_direction.z()}},
          {"near", near.toJson()},
          {"samples_per_axis", samples_per_axis},
          {"vignetting",
           {{"cos_power", vignetting_cos_power},
            {"poly", {vignetting_poly[0], vignetting_poly[1], vignetting_poly[2]}}}},
          {"noise", {{"read", read_noise}, {"shot", shot_noise}, {"seed", noise_seed}}},
          {"motion_blur",
           {{"pan_deg", blur.pan_deg}, {"tilt_deg", blur.tilt_deg}, {"samples", blur.samples}}},
          {"reference_exposure_us", reference_exposure_us}};
}

// ---------------------------------------------------------------------------------------------
// The scene camera

SimScene::SimScene(SceneOptions options, Environment far)
    : options_(std::move(options)), far_(far ? std::move(far) : Environment(defaultEnvironment)) {
  options_.samples_per_axis = std::clamp(options_.samples_per_axis, 1, 16);
  options_.blur.samples = std::clamp(options_.blur.samples, 1, 1024);
  buildRayTable();
}

void SimScene::buildRayTable() {
  const int w = options_.width, h = options_.height;
  corner_rays_.assign(static_cast<std::size_t>(w + 1) * static_cast<std::size_t>(h + 1),
                      Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  for (int j = 0; j <= h; ++j) {
    for (int i = 0; i <= w; ++i) {
      if (auto r = options_.lens.unproject({static_cast<double>(i), static_cast<double>(j)})) {
        corner_rays_[static_cast<std::size_t>(j) * static_cast<std::size_t>(w + 1) +
                     static_cast<std::size_t>(i)] = r->cast<float>();
      }
    }
  }
}

CameraPose SimScene::pose(const MountPose& axes) const {
  CameraPose p = cameraPose(options_.kinematics, axes.pan_deg, axes.tilt_deg);
  if (axes.dolly_mm) p.centre_mm += *axes.dolly_mm * options_.dolly_direction;
  return p;
}

std::optional<Eigen::Vector2d> SimScene::projectWorld(const MountPose& axes,
                                                      const Vector3d& world_mm) const {
  const CameraPose p = pose(axes);
  return options_.lens.project(p.camera_to_world.transpose() * (world_mm - p.centre_mm));
}

LinearImage SimScene::renderLinear(const MountPose& axes, const Exposure& exposure,
                                   bool noise) const {
  const SceneOptions& o = options_;
  const int w = o.width, h = o.height;
  LinearImage img;
  img.width = w;
  img.height = h;
  img.rgb.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3, 0.0f);

  // Sample pattern: n x n strata at one pose, or with motion blur N samples each at its own
  // time (R2 low-discrepancy positions inside the pixel).
  const int n = o.samples_per_axis;
  struct Sample {
    double dx, dy;
    int pose;
  };
  std::vector<Sample> samples;
  std::vector<CameraPose> poses;
  if (o.blur.enabled()) {
    const int count = std::max(n * n, o.blur.samples);
    for (int k = 0; k < count; ++k) {
      const double t = (k + 0.5) / count - 0.5;  // -1/2 .. 1/2 of the exposure
      MountPose p = axes;
      p.pan_deg += t * o.blur.pan_deg;
      p.tilt_deg += t * o.blur.tilt_deg;
      poses.push_back(pose(p));
      const double a1 = 0.7548776662466927, a2 = 0.5698402909980532;
      samples.push_back({std::fmod(0.5 + a1 * k, 1.0), std::fmod(0.5 + a2 * k, 1.0), k});
    }
  } else {
    poses.push_back(pose(axes));
    for (int sy = 0; sy < n; ++sy) {
      for (int sx = 0; sx < n; ++sx) samples.push_back({(sx + 0.5) / n, (sy + 0.5) / n, 0});
    }
  }
  std::vector<Eigen::Matrix3f> rot;
  for (const auto& p : poses) rot.push_back(p.camera_to_world.cast<float>());

  const double scale = exposure.time_us * exposure.gain / o.reference_exposure_us;
  const Eigen::Vector2d pp = o.lens.centre();
  const double half_diag = 0.5 * std::hypot(w, h);
  const float inv_samples = 1.0f / static_cast<float>(samples.size());

  std::uint64_t key = splitmix(o.noise_seed);
  key = splitmix(key ^ std::bit_cast<std::uint64_t>(axes.pan_deg));
  key = splitmix(key ^ std::bit_cast<std::uint64_t>(axes.tilt_deg));
  // A head at dolly 0 (or without a dolly) draws the noise it drew before the rail existed.
  if (axes.dolly_mm && *axes.dolly_mm != 0.0) {
    key = splitmix(key ^ std::bit_cast<std::uint64_t>(*axes.dolly_mm));
  }
  key = splitmix(key ^ std::bit_cast<std::uint64_t>(exposure.time_us * exposure.gain));

  const std::size_t stride = static_cast<std::size_t>(w) + 1;
  auto ray = [&](int i, int j, double fx, double fy) -> Vector3f {
    const std::size_t k = static_cast<std::size_t>(j) * stride + static_cast<std::size_t>(i);
    const auto a = static_cast<float>(fx), b = static_cast<float>(fy);
    return (1 - b) * ((1 - a) * corner_rays_[k] + a * corner_rays_[k + 1]) +
           b * ((1 - a) * corner_rays_[k + stride] + a * corner_rays_[k + stride + 1]);
  };

  auto renderRow = [&](int j) {
    for (int i = 0; i < w; ++i) {
      Vector3f acc = Vector3f::Zero();
      for (const Sample& s : samples) {
        const Vector3f rc = ray(i, j, s.dx, s.dy);
        if (!rc.allFinite()) continue;
        const Vector3d dir =
            (rot[static_cast<std::size_t>(s.pose)] * rc).cast<double>().normalized();
        const Vector3d& origin = poses[static_cast<std::size_t>(s.pose)].centre_mm;
        if (auto hit = o.near.intersect(origin, dir)) {
          acc += hit->albedo;
        } else {
          acc += far_(dir);
        }
      }
      acc *= inv_samples;
      // Vignetting at the pixel centre.
      const Vector3f rc = ray(i, j, 0.5, 0.5);
      double vig = 0.0;
      if (rc.allFinite()) {
        const double c = std::max(0.0, static_cast<double>(rc.x()) / rc.norm());
        const double r2 =
            (Eigen::Vector2d(i + 0.5, j + 0.5) - pp).squaredNorm() / (half_diag * half_diag);
        vig = (o.vignetting_cos_power == 0.0 ? 1.0 : std::pow(c, o.vignetting_cos_power)) *
              (1 + r2 * (o.vignetting_poly[0] +
                         r2 * (o.vignetting_poly[1] + r2 * o.vignetting_poly[2])));
      }
      const std::size_t px =
          static_cast<std::size_t>(j) * static_cast<std::size_t>(w) + static_cast<std::size_t>(i);
      float g[4] = {0, 0, 0, 0};
      if (noise && (o.read_noise > 0 || o.shot_noise > 0)) {
        // Box-Muller on a counter-based hash: independent of threads and shot order.
        for (int pair = 0; pair < 2; ++pair) {
          const std::uint64_t hsh = splitmix(key ^ (2 * px + static_cast<std::size_t>(pair)));
          const double u1 = (static_cast<double>(hsh >> 32) + 1.0) / 4294967296.0;
          const double u2 = static_cast<double>(hsh & 0xffffffffu) / 4294967296.0;
          const double m = std::sqrt(-2.0 * std::log(u1));
          g[2 * pair] = static_cast<float>(m * std::cos(2 * std::numbers::pi * u2));
          g[2 * pair + 1] = static_cast<float>(m * std::sin(2 * std::numbers::pi * u2));
        }
      }
      for (int c = 0; c < 3; ++c) {
        double v = scale * vig * acc[c];
        if (noise) {
          if (o.read_noise > 0 || o.shot_noise > 0) {
            const double var = o.read_noise * o.read_noise + o.shot_noise * std::max(0.0, v);
            v += std::sqrt(var) * g[c];
          }
          v = std::clamp(v, 0.0, 1.0);
        }
        img.rgb[3 * px + static_cast<std::size_t>(c)] = static_cast<float>(v);
      }
    }
  };

  int threads = o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, std::max(1, h));
  if (threads == 1) {
    for (int j = 0; j < h; ++j) renderRow(j);
  } else {
    std::atomic<int> next{0};
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back([&] {
        for (int j = next.fetch_add(1); j < h; j = next.fetch_add(1)) renderRow(j);
      });
    }
    for (auto& th : pool) th.join();
  }
  return img;
}

Frame SimScene::render(const MountPose& axes, const Exposure& exposure) const {
  const LinearImage img = renderLinear(axes, exposure, true);
  Frame f;
  f.width = img.width;
  f.height = img.height;
  f.format = PixelFormat::kRgb8;
  f.exposure = exposure;
  f.data.resize(img.rgb.size());
  for (std::size_t k = 0; k < img.rgb.size(); ++k) f.data[k] = linearToSrgb8(img.rgb[k]);
  return f;
}

// ---------------------------------------------------------------------------------------------
// Ground truth

GroundTruth makeGroundTruth(const SimScene& scene, const std::vector<ShotRecord>& shots) {
  GroundTruth g;
  const SceneOptions& o = scene.options();
  g.width = o.width;
  g.height = o.height;
  g.lens = o.lens;
  g.kinematics = o.kinematics;
  g.near = o.near;
  g.render = o.toJson();
  g.render.erase("lens");
  g.render.erase("kinematics");
  g.render.erase("near");
  for (const ShotRecord& r : shots) {
    if (!r.truth) continue;
    g.shots.push_back({r.index, r.file, *r.truth, scene.pose(*r.truth)});
  }
  return g;
}

nlohmann::json toJson(const GroundTruth& g) {
  nlohmann::json shots = nlohmann::json::array();
  for (const auto& s : g.shots) {
    nlohmann::json rot = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) {
      rot.push_back({s.pose.camera_to_world(r, 0), s.pose.camera_to_world(r, 1),
                     s.pose.camera_to_world(r, 2)});
    }
    nlohmann::json axes{{"pan_deg", s.axes.pan_deg}, {"tilt_deg", s.axes.tilt_deg}};
    if (s.axes.dolly_mm) axes["dolly_mm"] = *s.axes.dolly_mm;
    shots.push_back({{"index", s.index},
                     {"file", s.file},
                     {"axes", axes},
                     {"camera_to_world", rot},
                     {"centre_mm", vec(s.pose.centre_mm)}});
  }
  return {{"format", kGroundTruthFormat},
          {"schema_version", kGroundTruthSchemaVersion},
          {"width", g.width},
          {"height", g.height},
          {"lens", toJson(g.lens)},
          {"kinematics", toJson(g.kinematics)},
          {"near", g.near.toJson()},
          {"render", g.render},
          {"shots", shots}};
}

Expected<GroundTruth> groundTruthFromJson(const nlohmann::json& j) {
  try {
    if (j.at("format").get<std::string>() != kGroundTruthFormat) {
      return fail(ErrorCode::kParse, "ground truth: wrong format");
    }
    if (j.at("schema_version").get<int>() != kGroundTruthSchemaVersion) {
      return fail(ErrorCode::kParse, "ground truth: unknown schema_version");
    }
    GroundTruth g;
    g.width = j.at("width").get<int>();
    g.height = j.at("height").get<int>();
    auto l = lensFromJson(j.at("lens"));
    if (!l) return std::unexpected(l.error());
    g.lens = *l;
    auto k = kinematicsFromJson(j.at("kinematics"));
    if (!k) return std::unexpected(k.error());
    g.kinematics = *k;
    auto n = NearGeometry::fromJson(j.at("near"));
    if (!n) return std::unexpected(n.error());
    g.near = std::move(*n);
    g.render = j.at("render");
    for (const auto& s : j.at("shots")) {
      GroundTruthShot gs;
      gs.index = s.at("index").get<std::size_t>();
      gs.file = s.at("file").get<std::string>();
      const auto& a = s.at("axes");
      gs.axes.pan_deg = a.at("pan_deg").get<double>();
      gs.axes.tilt_deg = a.at("tilt_deg").get<double>();
      if (a.contains("dolly_mm")) gs.axes.dolly_mm = a.at("dolly_mm").get<double>();
      const auto& rot = s.at("camera_to_world");
      for (int r = 0; r < 3; ++r) {
        gs.pose.camera_to_world.row(r) = vecFrom(rot.at(static_cast<std::size_t>(r))).transpose();
      }
      gs.pose.centre_mm = vecFrom(s.at("centre_mm"));
      g.shots.push_back(gs);
    }
    return g;
  } catch (const std::exception& e) {  // nlohmann::json::exception or BadJson
    return fail(ErrorCode::kParse, fmt::format("ground truth: {}", e.what()));
  }
}

Expected<void> writeGroundTruth(const SimScene& scene, const std::filesystem::path& dir) {
  auto set = readCaptureSet(dir, false);
  if (!set) return std::unexpected(set.error());
  const GroundTruth g = makeGroundTruth(scene, set->shots);
  return writeFileAtomic(dir / kGroundTruthJson, toJson(g).dump(1) + "\n");
}

Expected<GroundTruth> readGroundTruth(const std::filesystem::path& dir) {
  auto text = readFile(dir / kGroundTruthJson, kMaxCaptureJsonBytes);
  if (!text) return std::unexpected(text.error());
  auto j = nlohmann::json::parse(*text, nullptr, false);
  if (j.is_discarded()) {
    return fail(ErrorCode::kParse, fmt::format("{}: not JSON", (dir / kGroundTruthJson).string()));
  }
  return groundTruthFromJson(j);
}

}  // namespace relcam::rig
