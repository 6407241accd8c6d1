// The stitch's outputs: the JSON report, the OpenEXR panorama with the report in its metadata,
// and the Hugin .pto project (stitch.h, docs/stitch.md).
#include <OpenImageIO/imageio.h>
#include <fmt/format.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <sstream>
#include <system_error>

#include "relcam/calib/stitch.h"
#include "relcam/common/atomic_file.h"
#include "relcam/common/sphere.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;

double round6(double v) { return std::round(v * 1e6) / 1e6; }

/// relcam's yaw, pitch, roll (degrees) of a camera -> world rotation (sphere.h cameraToWorld).
Eigen::Vector3d yawPitchRoll(const Eigen::Matrix3d& r) {
  const YawPitch yp = yawPitchFromDirection(r.col(0));
  const Eigen::Matrix3d m = cameraToWorld(yp.yaw, yp.pitch, 0).transpose() * r;  // = Rx(roll)
  return {radToDeg(yp.yaw), radToDeg(yp.pitch), radToDeg(std::atan2(m(2, 1), m(1, 1)))};
}

}  // namespace

nlohmann::json stitchReport(const StitchResult& r) {
  using nlohmann::json;
  json shots = json::array();
  for (const auto& s : r.shots) {
    const Eigen::Vector3d ypr = yawPitchRoll(s.rotation);
    shots.push_back(
        {{"index", s.index},
         {"file", s.file},
         {"commanded",
          {{"pan_deg", s.commanded.pan_cmd_deg}, {"tilt_deg", s.commanded.tilt_cmd_deg}}},
         {"yaw_pitch_roll_deg", {round6(ypr.x()), round6(ypr.y()), round6(ypr.z())}},
         {"correction_deg", round6(s.correction_deg)},
         {"centre_mm", {round6(s.centre_mm.x()), round6(s.centre_mm.y()), round6(s.centre_mm.z())}},
         {"keypoints", s.keypoints},
         {"pairs", s.pairs},
         {"observations", s.observations},
         {"rms_px", round6(s.rms_px)},
         {"max_px", round6(s.max_px)},
         {"placed", s.from_features ? "features" : "model prior"},
         {"reinitialised", s.reinitialised},
         {"gain", round6(s.gain)},
         {"flags", s.flags}});
  }
  json pairs = json::array();
  for (const auto& p : r.pairs) {
    pairs.push_back({{"a", r.shots[p.a].index},
                     {"b", r.shots[p.b].index},
                     {"predicted_overlap", round6(p.predicted_overlap)},
                     {"candidates", p.candidates},
                     {"inliers", p.inliers},
                     {"model_deg", round6(p.model_deg)},
                     {"residuals", p.residuals},
                     {"rms_px", round6(p.rms_px)},
                     {"max_px", round6(p.max_px)},
                     {"parallax_px", round6(p.parallax_px)},
                     {"flagged", p.flagged}});
  }
  std::size_t placed = 0, prior = 0;
  for (const auto& s : r.shots) (s.from_features ? placed : prior) += 1;
  return {
      {"format", "relcam.stitch-report"},
      {"schema_version", 1},
      {"image", {{"width", r.image_width}, {"height", r.image_height}}},
      {"panorama", {{"width", r.panorama.width}, {"height", r.panorama.height}}},
      {"shots_total", r.shots.size()},
      {"shots_placed_by_features", placed},
      {"shots_placed_by_prior", prior},
      {"missing_plan_shots", r.missing_plan_shots},
      {"coverage_percent", round6(100.0 * r.coverage)},
      {"residuals",
       {{"rms_px", round6(r.rms_px)},
        {"median_px", round6(r.median_px)},
        {"observations", r.observations},
        {"outliers", r.outliers},
        {"tracks", r.tracks}}},
      {"parallax",
       {{"median_px", round6(r.parallax_median_px)},
        {"max_px", round6(r.parallax_max_px)},
        {"nearest_feature_m", round6(r.nearest_feature_m)}}},
      {"vignetting",
       {{"log_coefficients", {r.vignetting[0], r.vignetting[1], r.vignetting[2], r.vignetting[3]}},
        {"theta_max_deg", round6(radToDeg(r.theta_max_rad))},
        {"corner",
         round6(std::exp(r.vignetting[0] + r.vignetting[1] + r.vignetting[2] + r.vignetting[3]))}}},
      {"timings_s",
       {{"load", round6(r.timings.load_s)},
        {"features", round6(r.timings.features_s)},
        {"matching", round6(r.timings.matching_s)},
        {"adjust", round6(r.timings.adjust_s)},
        {"photometric", round6(r.timings.photometric_s)},
        {"blend", round6(r.timings.blend_s)},
        {"total", round6(r.timings.total_s)}}},
      {"diagnostics", r.diagnostics},
      {"shots", shots},
      {"pairs", pairs}};
}

Expected<void> writePanoramaExr(const fs::path& path, const StitchResult& r,
                                const std::string& date_time) {
  const Panorama& p = r.panorama;
  if (p.width <= 0 || p.height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "no panorama to write (stitched without blending)");
  }
  const fs::path tmp =
      path.parent_path() / fmt::format(".{}.{}.tmp", path.filename().string(), getpid());
  auto out = OIIO::ImageOutput::create("openexr");
  if (!out) return fail(ErrorCode::kIo, "OpenImageIO has no OpenEXR writer");
  OIIO::ImageSpec spec(p.width, p.height, 4, OIIO::TypeDesc::FLOAT);
  spec.channelnames = {"R", "G", "B", "A"};
  spec.alpha_channel = 3;
  spec.attribute("compression", "zip");
  spec.attribute("oiio:ColorSpace", "Linear");
  spec.attribute("Software", "relcam stitch");
  if (!date_time.empty()) spec.attribute("DateTime", date_time);
  spec.attribute("relcam:stitch_report", stitchReport(r).dump());
  spec.attribute("relcam:coverage_percent", static_cast<float>(100.0 * r.coverage));
  spec.attribute("relcam:residual_rms_px", static_cast<float>(r.rms_px));
  spec.attribute("relcam:diagnostics", static_cast<int>(r.diagnostics.size()));
  if (!out->open(tmp.string(), spec) || !out->write_image(OIIO::TypeDesc::FLOAT, p.rgba.data()) ||
      !out->close()) {
    const std::string msg = out->geterror();
    std::error_code ec;
    fs::remove(tmp, ec);
    return fail(ErrorCode::kIo, fmt::format("{}: {}", path.string(), msg));
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return fail(ErrorCode::kIo, fmt::format("{}: {}", path.string(), ec.message()));
  }
  return {};
}

HuginLens huginMisfit(const lens::Lens& l, int w, int h, HuginLens hl, bool fit) {
  const bool fisheye = l.model == lens::Lens::Model::kFisheye;
  const double half_diag = 0.5 * std::hypot(w, h), r0 = 0.5 * std::min(w, h);
  const double f_h =
      fisheye ? 0.5 * w / (0.5 * degToRad(hl.v_deg)) : 0.5 * w / std::tan(0.5 * degToRad(hl.v_deg));
  const Eigen::Vector2d pp = l.centre();
  struct Sample {
    double u, r_true;
  };
  std::vector<Sample> samples;
  const double du = fisheye ? degToRad(0.25) : 0.004;
  for (double u = du;; u += du) {
    const double theta = fisheye ? u : std::atan(u);
    if (theta >= degToRad(89.0)) break;
    double r = 0;
    int n = 0;
    for (int k = 0; k < 8; ++k) {
      const double phi = k * std::numbers::pi / 4;
      const Eigen::Vector3d ray(std::cos(theta), -std::sin(theta) * std::cos(phi),
                                -std::sin(theta) * std::sin(phi));
      if (auto p = l.project(ray)) {
        r += (*p - pp).norm();
        ++n;
      }
    }
    if (n < 8) break;
    samples.push_back({u, r / n});
    if (r / n > half_diag) break;
  }
  auto row = [&](double u) {
    const double rh = f_h * u, big_r = rh / r0;
    return Eigen::Vector3d(rh * (big_r * big_r * big_r - 1), rh * (big_r * big_r - 1),
                           rh * (big_r - 1));
  };
  if (fit) {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    for (const auto& s : samples) {
      const Eigen::Vector3d x = row(s.u);
      ata += s.u * x * x.transpose();
      atb += s.u * x * (s.r_true - f_h * s.u);
    }
    const Eigen::Vector3d abc = ata.ldlt().solve(atb);
    hl.a = abc.x();
    hl.b = abc.y();
    hl.c = abc.z();
  }
  double se = 0, sw = 0;
  hl.max_px = 0;
  for (const auto& s : samples) {
    const double e = f_h * s.u + row(s.u).dot(Eigen::Vector3d(hl.a, hl.b, hl.c)) - s.r_true;
    se += s.u * e * e;
    sw += s.u;
    hl.max_px = std::max(hl.max_px, std::abs(e));
  }
  hl.rms_px = sw > 0 ? std::sqrt(se / sw) : 0;
  return hl;
}

HuginLens fitHuginLens(const lens::Lens& l, int w, int h) {
  const bool fisheye = l.model == lens::Lens::Model::kFisheye;
  const double f0 = fisheye ? l.fisheye.f : l.brown.fx;
  auto v_of = [&](double f) {
    return fisheye ? radToDeg(w / f) : radToDeg(2.0 * std::atan(0.5 * w / f));
  };
  auto cost = [&](double f) {
    HuginLens hl;
    hl.v_deg = v_of(f);
    return huginMisfit(l, w, h, hl, true).rms_px;
  };
  double lo = 0.7 * f0, hi = 1.3 * f0;
  const double g = 0.5 * (std::sqrt(5.0) - 1);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), c1 = cost(x1), c2 = cost(x2);
  for (int it = 0; it < 100 && hi - lo > 1e-9 * f0; ++it) {
    if (c1 < c2) {
      hi = x2;
      x2 = x1;
      c2 = c1;
      x1 = hi - g * (hi - lo);
      c1 = cost(x1);
    } else {
      lo = x1;
      x1 = x2;
      c1 = c2;
      x2 = lo + g * (hi - lo);
      c2 = cost(x2);
    }
  }
  HuginLens hl;
  hl.v_deg = v_of(0.5 * (lo + hi));
  return huginMisfit(l, w, h, hl, true);
}

std::string ptoProject(const StitchResult& r, const fs::path& dir) {
  std::ostringstream o;
  const int w = r.image_width, h = r.image_height;
  const bool fisheye = r.lens.model == lens::Lens::Model::kFisheye;
  const HuginLens hl = fitHuginLens(r.lens, w, h);
  const Eigen::Vector2d pp = r.lens.centre();
  o << "# hugin project file (written by relcam stitch, docs/stitch.md)\n";
  o << "#hugin_ptoversion 2\n";
  o << fmt::format("p f2 w{} h{} v360 E0 R0 n\"EXR_m\"\n", std::max(2, r.panorama.width),
                   std::max(1, r.panorama.height));
  o << "m i0\n\n";
  o << "# images: relcam's yaw (right), pitch (up) and roll of each shot; the lens of the "
       "calibration refitted to Hugin's (radial misfit "
    << fmt::format("{:.3f} px RMS, {:.3f} px max", hl.rms_px, hl.max_px);
  if (!fisheye)
    o << "; fx " << r.lens.brown.fx << ", fy " << r.lens.brown.fy
      << ", Hugin has one focal length and no tangential terms";
  o << ") on image 0, linked there from the others\n";
  for (std::size_t i = 0; i < r.shots.size(); ++i) {
    const auto& s = r.shots[i];
    const Eigen::Vector3d ypr = yawPitchRoll(s.rotation);
    const std::string lens_vars = i == 0 ? fmt::format("v{:.12g} Ra0 Rb0 Rc0 Rd0 Re0", hl.v_deg)
                                         : std::string("v=0 Ra=0 Rb=0 Rc=0 Rd=0 Re=0");
    const std::string shape =
        i == 0 ? fmt::format(
                     "a{:.12g} b{:.12g} c{:.12g} d{:.8g} e{:.8g} g0 t0 Va1 Vb0 Vc0 Vd0 "
                     "Vx0 Vy0",
                     hl.a, hl.b, hl.c, pp.x() - 0.5 * w, pp.y() - 0.5 * h)
               : std::string("a=0 b=0 c=0 d=0 e=0 g=0 t=0 Va=0 Vb=0 Vc=0 Vd=0 Vx=0 Vy=0");
    o << fmt::format(
        "i w{} h{} f{} {} Eev0 Er1 Eb1 r{:.8g} p{:.8g} y{:.8g} TrX0 TrY0 TrZ0 Tpy0 Tpp0 j0 {} "
        "Vm5 n\"{}\"\n",
        w, h, fisheye ? 3 : 0, lens_vars, ypr.z(), ypr.y(), ypr.x(), shape,
        (dir / s.file).string());
  }
  o << "\n# variables to optimise (none: the stitch is solved)\nv\n\n";
  o << "# control points (pixel centres at integers, Hugin's convention)\n";
  for (const auto& c : r.control_points) {
    o << fmt::format("c n{} N{} x{:.4f} y{:.4f} X{:.4f} Y{:.4f} t0\n", c.a, c.b, c.pa.x() - 0.5,
                     c.pa.y() - 0.5, c.pb.x() - 0.5, c.pb.y() - 0.5);
  }
  return o.str();
}

Expected<void> writePto(const fs::path& path, const StitchResult& r, const fs::path& dir) {
  return writeFileAtomic(path, ptoProject(r, fs::absolute(dir)));
}

}  // namespace relcam::calib
