// relcam's rig-aware stitcher against Hugin on the same simulated captures (bench/STITCH.md).
// bench/stitch_bench.py drives it and Hugin's command-line tools.
//
//   relcam_stitch_bench capture NAME --out DIR [--runs N] [--panoramas 1]
//   relcam_stitch_bench evaluate DIR --pto FILE [--pano FILE] [--json FILE] [--aligned-pto OUT]
//
// capture: writes the simulated capture set NAME into DIR (the stitching tests' fixtures,
// tests/calib/stitch_fixtures.h: a procedural far environment rendered through the true lens and
// head, 0.02 deg pointing noise per axis; capture.json, the shots, ground-truth.json), then runs
// relcam's stitchCapture N times with the true model as the calibration and writes
//   DIR/bench.json      the capture's description (what `evaluate` needs to rebuild the truth)
//   DIR/relcam.json     relcam's figures: rotation errors against the truth (raw and with the
//                       common rotation removed), PSNR against the truth, coverage, wall and CPU
//                       time of every run; the same for the rig model's prediction alone
//   DIR/relcam.exr, DIR/truth.exr   with --panoramas 1: relcam's panorama and the truth (for
//                       inspection; linear float, alpha = coverage)
//   DIR/relcam.pto      the solved stitch as a Hugin project, as calib::writePto writes it
//   DIR/relcam-refit.pto  the same with the lens refitted here by calib::fitHuginLens (since
//                       writePto fits v, a, b, c itself, the same lens as relcam.pto's; kept
//                       for stitch_bench.py's variants); relcam.json has both misfits
//   DIR/predicted.pto   relcam-refit.pto with every rotation reset to the rig model's prediction
//                       from the commanded angles and no control points: where a Hugin run that
//                       knows the calibration starts
//   NAME: small (320 x 240, 60 deg, 38 shots, 512 x 256 panorama), small-near (the same with
//   the near room: parallax), small-sky (a textureless sky above pitch 50 deg), full (1280 x
//   720, 65 deg, 48 shots, 4096 x 2048), full-near.
//
// evaluate: the same figures for another tool's result: the yaw, pitch and roll of the .pto's
// i-lines against ground-truth.json (matched by file name), and the panorama (an 8- or 16-bit
// sRGB image with alpha, e.g. enblend's TIFF, decoded to linear) against the truth. With
// --aligned-pto, also writes the project turned by the inverse of its common rotation (into the
// truth's gauge), to render the panorama as its user would orient it. The project's control
// points are checked against the truth too (the angle between their ends' true rays).
//
// Angles: Hugin's y, p, r are read as relcam's yaw (right), pitch (up), roll
// (docs/conventions.md, sphere.h cameraToWorld), as calib::writePto writes them; the bench
// checks this by rendering relcam.pto through nona (bench/STITCH.md). The truth of a panorama
// pixel is the radiance seen from the head's origin in its direction: the far environment, or
// the near room where a ray from the origin meets it (averaged over 2 x 2 samples per pixel,
// the room's edges being sharp; the far environment at the pixel centre, as the tests do).
#include <OpenImageIO/imageio.h>
#include <fmt/format.h>
#include <sys/resource.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "relcam/common/atomic_file.h"
#include "stitch_fixtures.h"

using namespace relcam;
using namespace relcam::calib;
using namespace relcam::calib::stitch_fixtures;
using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

namespace {

struct BenchSpec {
  std::string name;
  CaptureSpec capture;
  int pano_width = 512;
};

std::optional<BenchSpec> benchSpec(const std::string& name) {
  BenchSpec b;
  b.name = name;
  b.capture.name = "bench-" + name;
  if (name == "small") {
  } else if (name == "small-near") {
    b.capture.near = true;
  } else if (name == "small-sky") {
    b.capture.sky = true;
  } else if (name == "full" || name == "full-near") {
    b.capture.width = 1280;
    b.capture.height = 720;
    b.capture.hfov_deg = 65.0;
    b.capture.samples_per_axis = 1;
    b.capture.near = name == "full-near";
    b.pano_width = 4096;
  } else {
    return std::nullopt;
  }
  return b;
}

double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// ---- Rotations ----

Eigen::Vector3d logRotation(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d expRotation(const Eigen::Vector3d& v) {
  return v.norm() > 0 ? Eigen::Matrix3d(Eigen::AngleAxisd(v.norm(), v.normalized()))
                      : Eigen::Matrix3d::Identity();
}

struct RotationStats {
  std::size_t shots = 0;
  double mean = 0, max = 0;                         ///< angle(R_est, R_true), deg
  double common = 0;                                ///< angle of the common rotation G, deg
  Eigen::Matrix3d g = Eigen::Matrix3d::Identity();  ///< G (world frame: R_est ~ G R_true)
  double aligned_mean = 0, aligned_max = 0;         ///< angle(G^T R_est, R_true), deg
  double aligned_median = 0;
  std::vector<double> aligned;  ///< per shot
};

/// Errors of estimated camera -> world rotations against the truth. The common rotation G is
/// the Karcher mean of the world-frame errors R_est R_true^T (the gauge: a rotation of the
/// whole panorama, which images of a far scene cannot tell), started from their chordal mean
/// (the SVD projection of their sum, so that a tool whose gauge is far off still aligns);
/// with G removed the errors are the registration's own.
RotationStats compareRotations(const std::vector<Eigen::Matrix3d>& est,
                               const std::vector<Eigen::Matrix3d>& truth) {
  RotationStats s;
  s.shots = est.size();
  if (est.empty()) return s;
  std::vector<Eigen::Matrix3d> e(est.size());
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < est.size(); ++i) {
    e[i] = est[i] * truth[i].transpose();
    sum += e[i];
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  Eigen::Matrix3d g = svd.matrixU() * d * svd.matrixV().transpose();
  for (int it = 0; it < 50; ++it) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (const auto& ei : e) m += logRotation(g.transpose() * ei);
    m /= static_cast<double>(e.size());
    g = g * expRotation(m);
    if (m.norm() < 1e-14) break;
  }
  s.common = radToDeg(logRotation(g).norm());
  s.g = g;
  for (std::size_t i = 0; i < est.size(); ++i) {
    const double a = rotationAngleDeg(est[i], truth[i]);
    const double b = rotationAngleDeg(g.transpose() * est[i], truth[i]);
    s.mean += a;
    s.aligned_mean += b;
    s.max = std::max(s.max, a);
    s.aligned_max = std::max(s.aligned_max, b);
    s.aligned.push_back(b);
  }
  std::vector<double> sorted = s.aligned;
  std::sort(sorted.begin(), sorted.end());
  s.aligned_median = sorted[sorted.size() / 2];
  s.mean /= static_cast<double>(est.size());
  s.aligned_mean /= static_cast<double>(est.size());
  return s;
}

json toJson(const RotationStats& s) {
  return {{"shots", s.shots},
          {"mean_deg", s.mean},
          {"max_deg", s.max},
          {"common_deg", s.common},
          {"common_vector_deg",
           {radToDeg(logRotation(s.g).x()), radToDeg(logRotation(s.g).y()),
            radToDeg(logRotation(s.g).z())}},
          {"aligned_mean_deg", s.aligned_mean},
          {"aligned_max_deg", s.aligned_max},
          {"aligned_median_deg", s.aligned_median},
          {"aligned_deg_per_shot", s.aligned}};
}

// ---- The truth of a panorama ----

struct Truth {
  bool sky = false;
  rig::NearGeometry near;
  [[nodiscard]] bool hasNear() const { return !near.objects.empty() || !near.spheres.empty(); }
  /// Radiance seen from the head's origin in direction d (unit).
  [[nodiscard]] Eigen::Vector3f radiance(const Eigen::Vector3d& d) const {
    if (hasNear()) {
      if (auto hit = near.intersect(Eigen::Vector3d::Zero(), d)) return hit->albedo;
    }
    return noiseEnvironment(d, sky);
  }
};

struct PanoramaStats {
  double psnr = 0, psnr_caps = 0, psnr_band = 0;  ///< dB; |pitch| > 60 deg, <= 60 deg
  double coverage = 0;                            ///< fraction of the sphere's solid angle
};

/// PSNR (peak 1) of the covered pixels (alpha >= 0.5) against the truth, weighted by solid
/// angle, and the covered fraction of the sphere. With the far environment alone this is
/// stitch_fixtures::panoramaPsnr.
PanoramaStats panoramaStats(const Panorama& p, const Truth& truth) {
  const int n = truth.hasNear() ? 2 : 1;
  double se[3] = {0, 0, 0}, w[3] = {0, 0, 0}, covered = 0, total = 0;
  for (int y = 0; y < p.height; ++y) {
    const double pitch = (0.5 - (y + 0.5) / p.height) * std::numbers::pi;
    const double cw = std::cos(pitch);
    const int part = std::abs(pitch) > degToRad(60.0) ? 1 : 2;
    for (int x = 0; x < p.width; ++x) {
      total += cw;
      const float* px = p.rgba.data() + 4 * (static_cast<std::size_t>(y) * p.width + x);
      if (px[3] < 0.5f) continue;
      covered += cw;
      Eigen::Vector3f t = Eigen::Vector3f::Zero();
      for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
          t += truth.radiance(
              directionFromEquirect((x + (i + 0.5) / n) / p.width, (y + (j + 0.5) / n) / p.height));
        }
      }
      t /= static_cast<float>(n * n);
      double e = 0;
      for (int ch = 0; ch < 3; ++ch) e += (px[ch] - t[ch]) * (px[ch] - t[ch]) / 3.0;
      se[0] += cw * e;
      w[0] += cw;
      se[part] += cw * e;
      w[part] += cw;
    }
  }
  auto db = [](double s, double wt) { return wt > 0 && s > 0 ? -10.0 * std::log10(s / wt) : 0.0; };
  return {db(se[0], w[0]), db(se[1], w[1]), db(se[2], w[2]), total > 0 ? covered / total : 0.0};
}

json toJson(const PanoramaStats& s) {
  return {{"psnr_db", s.psnr},
          {"psnr_caps_db", s.psnr_caps},
          {"psnr_band_db", s.psnr_band},
          {"coverage_percent", 100 * s.coverage}};
}

float srgbToLinear(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

/// An sRGB image with alpha (any bit depth OIIO reads; a TIFF's data window is placed in its
/// full canvas) as a linear Panorama.
Expected<Panorama> readSrgbPanorama(const fs::path& path) {
  auto in = OIIO::ImageInput::open(path.string());
  if (!in) return fail(ErrorCode::kIo, fmt::format("{}: cannot open", path.string()));
  const OIIO::ImageSpec spec = in->spec();
  const int nc = spec.nchannels;
  std::vector<float> data(static_cast<std::size_t>(spec.width) * spec.height * nc);
  if (!in->read_image(0, 0, 0, nc, OIIO::TypeDesc::FLOAT, data.data())) {
    return fail(ErrorCode::kIo, fmt::format("{}: {}", path.string(), in->geterror()));
  }
  in->close();
  Panorama p;
  p.width = spec.full_width > 0 ? spec.full_width : spec.width;
  p.height = spec.full_height > 0 ? spec.full_height : spec.height;
  p.rgba.assign(static_cast<std::size_t>(p.width) * p.height * 4, 0.0f);
  const int ox = spec.x - spec.full_x, oy = spec.y - spec.full_y;
  for (int y = 0; y < spec.height; ++y) {
    for (int x = 0; x < spec.width; ++x) {
      const int px = x + ox, py = y + oy;
      if (px < 0 || py < 0 || px >= p.width || py >= p.height) continue;
      const float* s = data.data() + (static_cast<std::size_t>(y) * spec.width + x) * nc;
      float* d = p.rgba.data() + (static_cast<std::size_t>(py) * p.width + px) * 4;
      const float alpha = nc >= 4 ? s[3] : 1.0f;
      d[3] = alpha >= 0.5f ? 1.0f : 0.0f;
      for (int c = 0; c < 3; ++c) d[c] = srgbToLinear(s[std::min(c, nc - 1)]);
    }
  }
  return p;
}

// ---- Hugin projects ----

struct PtoImage {
  std::string file;
  double yaw = 0, pitch = 0, roll = 0;  ///< degrees, as written
  std::map<std::string, std::string> fields;
};

/// The i-lines of a .pto: each token is a variable name (letters) and a value (a number, or
/// "=k", a link to image k's), the file name n"...".
std::vector<PtoImage> readPtoImages(std::istream& in) {
  std::vector<PtoImage> images;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("i ", 0) != 0) continue;
    PtoImage img;
    const auto q = line.find(" n\"");
    if (q != std::string::npos) {
      const auto e = line.find('"', q + 3);
      img.file = line.substr(q + 3, e == std::string::npos ? std::string::npos : e - q - 3);
      line = line.substr(0, q);
    }
    std::istringstream tokens(line.substr(2));
    std::string tok;
    while (tokens >> tok) {
      std::size_t k = 0;
      while (k < tok.size() && std::isalpha(static_cast<unsigned char>(tok[k]))) ++k;
      img.fields[tok.substr(0, k)] = tok.substr(k);
    }
    auto number = [&](const char* name) {
      const auto it = img.fields.find(name);
      return it == img.fields.end() || it->second.empty() || it->second[0] == '='
                 ? 0.0
                 : std::strtod(it->second.c_str(), nullptr);
    };
    img.yaw = number("y");
    img.pitch = number("p");
    img.roll = number("r");
    images.push_back(std::move(img));
  }
  return images;
}

/// Hugin's lens of the project (image 0's, the others link to it): v, a, b, c, d, e.
json ptoLens(const std::vector<PtoImage>& images) {
  json j = json::object();
  if (images.empty()) return j;
  for (const char* k : {"v", "a", "b", "c", "d", "e", "Vb", "Vc", "Vd", "Eev"}) {
    const auto it = images[0].fields.find(k);
    if (it != images[0].fields.end() && !it->second.empty() && it->second[0] != '=') {
      j[k] = std::strtod(it->second.c_str(), nullptr);
    }
  }
  return j;
}

/// relcam's (and Hugin's) yaw, pitch, roll in degrees of a camera -> world rotation: the inverse
/// of cameraToWorld.
Eigen::Vector3d yawPitchRollDeg(const Eigen::Matrix3d& r) {
  const YawPitch yp = yawPitchFromDirection(r.col(0));
  const Eigen::Matrix3d m = cameraToWorld(yp.yaw, yp.pitch, 0).transpose() * r;  // Rx(roll)
  return {radToDeg(yp.yaw), radToDeg(yp.pitch), radToDeg(std::atan2(m(2, 1), m(1, 1)))};
}

/// The project with every i-line's rotation R replaced by G^T R: the panorama turned into the
/// truth's gauge (what a user does by hand to orient a panorama), rendered without resampling
/// twice.
std::string rotatedPto(const std::string& pto, const Eigen::Matrix3d& g) {
  std::istringstream in(pto);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.rfind("i ", 0) == 0) {
      std::istringstream one(line);
      const auto img = readPtoImages(one);
      if (!img.empty()) {
        const Eigen::Vector3d ypr = yawPitchRollDeg(
            g.transpose() *
            cameraToWorld(degToRad(img[0].yaw), degToRad(img[0].pitch), degToRad(img[0].roll)));
        const auto q = line.find(" n\"");
        std::istringstream tokens(line.substr(2, q == std::string::npos ? q : q - 2));
        std::string tok, head = "i";
        while (tokens >> tok) {
          if (tok.size() > 1 && tok[1] != '=' &&
              !std::isalpha(static_cast<unsigned char>(tok[1]))) {
            if (tok[0] == 'y') tok = fmt::format("y{:.12g}", ypr.x());
            if (tok[0] == 'p') tok = fmt::format("p{:.12g}", ypr.y());
            if (tok[0] == 'r') tok = fmt::format("r{:.12g}", ypr.z());
          }
          head += " " + tok;
        }
        line = head + (q == std::string::npos ? "" : line.substr(q));
      }
    }
    out += line + "\n";
  }
  return out;
}

// ---- Hugin's lens ----

/// Hugin's (Panorama Tools') lens: the ideal projection (f0 rectilinear, f3 equidistant
/// fisheye) of horizontal field v, then the radial correction r_src = (a R^3 + b R^2 + c R + 1 -
/// a - b - c) r with R = r / (half the shorter side): at R = 1 the radius is unchanged, so the
/// scale there belongs to v, not to the polynomial.
json toJson(const HuginLens& l) {
  return {{"v", l.v_deg}, {"a", l.a},           {"b", l.b},
          {"c", l.c},     {"rms_px", l.rms_px}, {"max_px", l.max_px}};
}

/// The project with v, a, b, c of every i-line that holds values (not links) replaced.
std::string withHuginLens(const std::string& pto, const HuginLens& l) {
  std::istringstream in(pto);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.rfind("i ", 0) == 0) {
      const auto q = line.find(" n\"");
      std::istringstream tokens(line.substr(2, q == std::string::npos ? q : q - 2));
      std::string tok, head = "i";
      while (tokens >> tok) {
        std::size_t k = 0;
        while (k < tok.size() && std::isalpha(static_cast<unsigned char>(tok[k]))) ++k;
        const std::string name = tok.substr(0, k);
        const bool value = k < tok.size() && tok[k] != '=';
        if (value && name == "v") tok = fmt::format("v{:.12g}", l.v_deg);
        if (value && name == "a") tok = fmt::format("a{:.12g}", l.a);
        if (value && name == "b") tok = fmt::format("b{:.12g}", l.b);
        if (value && name == "c") tok = fmt::format("c{:.12g}", l.c);
        head += " " + tok;
      }
      line = head + (q == std::string::npos ? "" : line.substr(q));
    }
    out += line + "\n";
  }
  return out;
}

// ---- Commands ----

struct Args {
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;
};

Args parseArgs(int argc, char** argv) {
  Args a;
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    if (s.rfind("--", 0) == 0 && i + 1 < argc) {
      a.options[s.substr(2)] = argv[++i];
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

int usage() {
  std::fputs(
      "usage: relcam_stitch_bench capture small|small-near|small-sky|full|full-near --out DIR "
      "[--runs N]\n"
      "       relcam_stitch_bench evaluate DIR --pto FILE [--pano FILE] [--json FILE] "
      "[--aligned-pto OUT]\n",
      stderr);
  return 2;
}

Expected<Truth> readTruth(const fs::path& dir) {
  std::ifstream bf(dir / "bench.json");
  if (!bf) return fail(ErrorCode::kIo, fmt::format("{}: no bench.json", dir.string()));
  const json b = json::parse(bf, nullptr, false);
  if (b.is_discarded()) return fail(ErrorCode::kParse, "bench.json: not JSON");
  auto gt = rig::readGroundTruth(dir);
  if (!gt) return std::unexpected(gt.error());
  Truth t;
  t.sky = b.value("sky", false);
  t.near = gt->near;
  return t;
}

int capture(const Args& a) {
  if (a.positional.size() != 1 || !a.options.contains("out")) return usage();
  const auto spec = benchSpec(a.positional[0]);
  if (!spec) return usage();
  const int runs =
      a.options.contains("runs") ? std::max(1, std::atoi(a.options.at("runs").c_str())) : 1;
  const fs::path out = a.options.at("out");
  std::fprintf(stderr, "%s: rendering the capture set\n", spec->name.c_str());
  const double t_render = cpuSeconds();
  Capture c = writeCapture(spec->capture);
  if (c.truth.empty()) {
    std::fprintf(stderr, "%s: the capture could not be written\n", spec->name.c_str());
    return 1;
  }
  std::fprintf(stderr, "%s: %zu shots rendered (%.1f s CPU)\n", spec->name.c_str(), c.truth.size(),
               cpuSeconds() - t_render);
  std::error_code ec;
  fs::remove_all(out, ec);
  fs::create_directories(out.parent_path().empty() ? fs::path(".") : out.parent_path());
  fs::rename(c.dir, out, ec);
  if (ec) {  // another file system: copy
    fs::copy(c.dir, out, fs::copy_options::recursive);
    fs::remove_all(c.dir);
  }
  c.dir = out;
  const json bench = {{"format", "relcam.stitch-bench-capture"},
                      {"name", spec->name},
                      {"width", spec->capture.width},
                      {"height", spec->capture.height},
                      {"hfov_deg", spec->capture.hfov_deg},
                      {"overlap", spec->capture.overlap},
                      {"near", spec->capture.near},
                      {"sky", spec->capture.sky},
                      {"pointing_sigma_deg", spec->capture.pointing_sigma_deg},
                      {"pano_width", spec->pano_width},
                      {"shots", c.truth.size()}};
  if (auto w = writeFileAtomic(out / "bench.json", bench.dump(1) + "\n"); !w) {
    std::fprintf(stderr, "%s\n", w.error().describe().c_str());
    return 1;
  }
  auto truth = readTruth(out);
  if (!truth) {
    std::fprintf(stderr, "%s\n", truth.error().describe().c_str());
    return 1;
  }

  StitchOptions o;
  o.width = spec->pano_width;
  o.threads = 2;
  json run_list = json::array();
  std::optional<StitchResult> last;
  for (int k = 0; k < runs; ++k) {
    std::fprintf(stderr, "%s: relcam stitch, run %d of %d\n", spec->name.c_str(), k + 1, runs);
    const auto t0 = Clock::now();
    const double cpu0 = cpuSeconds();
    auto r = stitchCapture(out, c.calibration, o);
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    const double cpu = cpuSeconds() - cpu0;
    if (!r) {
      std::fprintf(stderr, "%s\n", r.error().describe().c_str());
      return 1;
    }
    const auto& t = r->timings;
    run_list.push_back({{"wall_s", wall},
                        {"cpu_s", cpu},
                        {"timings_s",
                         {{"load", t.load_s},
                          {"features", t.features_s},
                          {"matching", t.matching_s},
                          {"adjust", t.adjust_s},
                          {"photometric", t.photometric_s},
                          {"blend", t.blend_s},
                          {"total", t.total_s}}}});
    last = std::move(*r);
  }
  const StitchResult& r = *last;
  std::vector<Eigen::Matrix3d> est, pred;
  for (const auto& s : r.shots) {
    est.push_back(s.rotation);
    pred.push_back(s.predicted);
  }
  std::size_t by_prior = 0;
  for (const auto& s : r.shots) by_prior += s.from_features ? 0 : 1;
  const RotationStats rs = compareRotations(est, c.truth);
  const PanoramaStats ps = panoramaStats(r.panorama, *truth);
  json result = {{"tool", "relcam"},
                 {"capture", spec->name},
                 {"rotation", toJson(rs)},
                 {"prediction", toJson(compareRotations(pred, c.truth))},
                 {"panorama", toJson(ps)},
                 {"panorama_size", {r.panorama.width, r.panorama.height}},
                 {"stitch_coverage_percent", 100 * r.coverage},
                 {"rms_px", r.rms_px},
                 {"observations", r.observations},
                 {"tracks", r.tracks},
                 {"pairs", r.pairs.size()},
                 {"shots_placed_by_prior", by_prior},
                 {"parallax_median_px", r.parallax_median_px},
                 {"parallax_max_px", r.parallax_max_px},
                 {"nearest_feature_m", r.nearest_feature_m},
                 {"diagnostics", r.diagnostics},
                 {"runs", run_list}};
  if (a.options.contains("panoramas") && a.options.at("panoramas") == "1") {
    // For inspection: relcam's panorama and the truth at its size (float OpenEXR, linear).
    if (auto w = writePanoramaExr(out / "relcam.exr", r); !w) {
      std::fprintf(stderr, "%s\n", w.error().describe().c_str());
      return 1;
    }
    StitchResult t;
    t.panorama.width = r.panorama.width;
    t.panorama.height = r.panorama.height;
    t.panorama.rgba.assign(r.panorama.rgba.size(), 1.0f);
    for (int y = 0; y < t.panorama.height; ++y) {
      for (int x = 0; x < t.panorama.width; ++x) {
        const Eigen::Vector3f rad = truth->radiance(
            directionFromEquirect((x + 0.5) / t.panorama.width, (y + 0.5) / t.panorama.height));
        float* px =
            t.panorama.rgba.data() + 4 * (static_cast<std::size_t>(y) * t.panorama.width + x);
        for (int ch = 0; ch < 3; ++ch) px[ch] = rad[ch];
      }
    }
    if (auto w = writePanoramaExr(out / "truth.exr", t); !w) {
      std::fprintf(stderr, "%s\n", w.error().describe().c_str());
      return 1;
    }
  }
  // relcam's .pto as calib::writePto writes it, and the same with the lens refitted here (v
  // free: see HuginLens); the start of the Hugin run that knows the calibration.
  if (auto w = writePto(out / "relcam.pto", r, out); !w) {
    std::fprintf(stderr, "%s\n", w.error().describe().c_str());
    return 1;
  }
  const std::string written = ptoProject(r, fs::absolute(out));
  std::istringstream written_in(written);
  const auto written_images = readPtoImages(written_in);
  HuginLens as_written;
  if (!written_images.empty()) {
    auto num = [&](const char* k) {
      const auto it = written_images[0].fields.find(k);
      return it == written_images[0].fields.end() ? 0.0 : std::strtod(it->second.c_str(), nullptr);
    };
    as_written = {num("v"), num("a"), num("b"), num("c"), 0, 0};
    as_written = huginMisfit(r.lens, r.image_width, r.image_height, as_written, false);
  }
  const HuginLens refit = fitHuginLens(r.lens, r.image_width, r.image_height);
  result["hugin_lens_written"] = toJson(as_written);
  result["hugin_lens_refit"] = toJson(refit);
  if (auto w = writeFileAtomic(out / "relcam-refit.pto", withHuginLens(written, refit)); !w) {
    std::fprintf(stderr, "%s\n", w.error().describe().c_str());
    return 1;
  }
  StitchResult start = r;
  for (auto& s : start.shots) s.rotation = s.predicted;
  start.control_points.clear();
  if (auto w = writeFileAtomic(out / "predicted.pto",
                               withHuginLens(ptoProject(start, fs::absolute(out)), refit));
      !w) {
    std::fprintf(stderr, "%s\n", w.error().describe().c_str());
    return 1;
  }
  if (auto w = writeFileAtomic(out / "relcam.json", result.dump(1) + "\n"); !w) {
    std::fprintf(stderr, "%s\n", w.error().describe().c_str());
    return 1;
  }
  std::fprintf(stderr,
               "%s: relcam: rotation error mean %.5f max %.5f deg (aligned %.5f / %.5f); PSNR "
               "%.2f dB; coverage %.3f %%\n",
               spec->name.c_str(), rs.mean, rs.max, rs.aligned_mean, rs.aligned_max, ps.psnr,
               100 * ps.coverage);
  std::printf("%s\n", result.dump(1).c_str());
  return 0;
}

int evaluate(const Args& a) {
  if (a.positional.size() != 1 || !a.options.contains("pto")) return usage();
  const fs::path dir = a.positional[0];
  auto truth = readTruth(dir);
  if (!truth) {
    std::fprintf(stderr, "%s\n", truth.error().describe().c_str());
    return 1;
  }
  auto gt = rig::readGroundTruth(dir);
  if (!gt) {
    std::fprintf(stderr, "%s\n", gt.error().describe().c_str());
    return 1;
  }
  std::ifstream pf(a.options.at("pto"));
  if (!pf) {
    std::fprintf(stderr, "%s: cannot open\n", a.options.at("pto").c_str());
    return 1;
  }
  const auto images = readPtoImages(pf);
  std::map<std::string, Eigen::Matrix3d> by_file;
  for (const auto& s : gt->shots) by_file[s.file] = s.pose.camera_to_world;
  std::vector<Eigen::Matrix3d> est, tru;
  std::vector<std::optional<Eigen::Matrix3d>> truth_of_image;  // per pto image
  json files = json::array();
  for (const auto& img : images) {
    const auto it = by_file.find(fs::path(img.file).filename().string());
    truth_of_image.push_back(it == by_file.end() ? std::nullopt
                                                 : std::optional<Eigen::Matrix3d>(it->second));
    if (it == by_file.end()) continue;
    files.push_back(it->first);
    est.push_back(cameraToWorld(degToRad(img.yaw), degToRad(img.pitch), degToRad(img.roll)));
    tru.push_back(it->second);
  }
  const RotationStats rs = compareRotations(est, tru);
  json result = {{"pto", a.options.at("pto")}, {"images", images.size()},
                 {"matched", est.size()},      {"truth_shots", gt->shots.size()},
                 {"rotation", toJson(rs)},     {"files", files},
                 {"lens", ptoLens(images)}};
  // The control points against the truth: the angle between the true rays of their two ends
  // (the true lens and rotations), in pixels at the image centre. Far scene: 0 for a right
  // match; the near room adds its parallax.
  {
    std::ifstream again(a.options.at("pto"));
    std::string line;
    std::vector<double> px;
    while (std::getline(again, line)) {
      if (line.rfind("c ", 0) != 0) continue;
      std::istringstream tokens(line.substr(2));
      std::string tok;
      std::map<std::string, double> v;
      while (tokens >> tok) {
        if (tok.size() > 1) v[tok.substr(0, 1)] = std::strtod(tok.c_str() + 1, nullptr);
      }
      const auto ia = static_cast<std::size_t>(v["n"]), ib = static_cast<std::size_t>(v["N"]);
      if (ia >= truth_of_image.size() || ib >= truth_of_image.size() || !truth_of_image[ia] ||
          !truth_of_image[ib]) {
        continue;
      }
      // Hugin's pixel centres are at integers, relcam's at half-integers.
      const auto ra = gt->lens.unproject({v["x"] + 0.5, v["y"] + 0.5});
      const auto rb = gt->lens.unproject({v["X"] + 0.5, v["Y"] + 0.5});
      if (!ra || !rb) continue;
      const double ang = angleBetween(*truth_of_image[ia] * ra->normalized(),
                                      *truth_of_image[ib] * rb->normalized());
      px.push_back(ang * (gt->lens.model == lens::Lens::Model::kFisheye ? gt->lens.fisheye.f
                                                                        : gt->lens.brown.fx));
    }
    std::sort(px.begin(), px.end());
    auto above = [&](double t) {
      return static_cast<std::size_t>(px.end() - std::upper_bound(px.begin(), px.end(), t));
    };
    result["control_points"] = {{"count", px.size()},
                                {"median_px", px.empty() ? 0.0 : px[px.size() / 2]},
                                {"above_2px", above(2.0)},
                                {"above_10px", above(10.0)}};
  }
  if (a.options.contains("aligned-pto")) {
    std::ifstream again(a.options.at("pto"));
    std::stringstream text;
    text << again.rdbuf();
    if (auto w = writeFileAtomic(a.options.at("aligned-pto"), rotatedPto(text.str(), rs.g)); !w) {
      std::fprintf(stderr, "%s\n", w.error().describe().c_str());
      return 1;
    }
  }
  if (a.options.contains("pano")) {
    auto p = readSrgbPanorama(a.options.at("pano"));
    if (!p) {
      result["panorama_error"] = p.error().describe();
    } else {
      result["panorama"] = toJson(panoramaStats(*p, *truth));
      result["panorama_size"] = {p->width, p->height};
    }
  }
  const std::string text = result.dump(1) + "\n";
  if (a.options.contains("json")) {
    if (auto w = writeFileAtomic(a.options.at("json"), text); !w) {
      std::fprintf(stderr, "%s\n", w.error().describe().c_str());
      return 1;
    }
  }
  std::fputs(text.c_str(), stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return usage();
  const std::string cmd = argv[1];
  const Args a = parseArgs(argc, argv);
  if (cmd == "capture") return capture(a);
  if (cmd == "evaluate") return evaluate(a);
  return usage();
}
