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

std::string ptoProject(const StitchResult& r, const fs::path& dir) {
  std::ostringstream o;
  const int w = r.image_width, h = r.image_height;
  const bool fisheye = r.lens.model == lens::Lens::Model::kFisheye;
  // Hugin's lens: the ideal projection of field of view v, then radial distortion
  // r_src = (a R^3 + b R^2 + c R + 1 - a - b - c) R with R the radius over half the shorter
  // side; d, e the principal point's shift in pixels.
  const double f = fisheye ? r.lens.fisheye.f : r.lens.brown.fx;
  const double hfov = fisheye ? radToDeg(w / f) : radToDeg(2.0 * std::atan(0.5 * w / f));
  const double rho = 0.5 * std::min(w, h) / f;  // R = 1 in normalised units
  const double r_max = 0.5 * std::hypot(w, h) / (0.5 * std::min(w, h));
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atb = Eigen::Vector3d::Zero();
  for (int k = 1; k <= 100; ++k) {
    const double rr = r_max * k / 100.0;
    const double x = rr * rho;  // normalised radius (or theta for the fisheye)
    const double x2 = x * x;
    const double ratio =
        fisheye
            ? 1 + x2 *
                      (r.lens.fisheye.k1 +
                       x2 * (r.lens.fisheye.k2 + x2 * (r.lens.fisheye.k3 + x2 * r.lens.fisheye.k4)))
            : 1 + x2 * (r.lens.brown.k1 + x2 * (r.lens.brown.k2 + x2 * r.lens.brown.k3));
    const Eigen::Vector3d row(rr * rr * rr - 1, rr * rr - 1, rr - 1);
    ata += row * row.transpose();
    atb += row * (ratio - 1);
  }
  const Eigen::Vector3d abc = ata.ldlt().solve(atb);
  const Eigen::Vector2d pp = r.lens.centre();
  o << "# hugin project file (written by relcam stitch, docs/stitch.md)\n";
  o << "#hugin_ptoversion 2\n";
  o << fmt::format("p f2 w{} h{} v360 E0 R0 n\"EXR_m\"\n", std::max(2, r.panorama.width),
                   std::max(1, r.panorama.height));
  o << "m i0\n\n";
  o << "# images: relcam's yaw (right), pitch (up) and roll of each shot; the lens of the "
       "calibration";
  if (!fisheye)
    o << " (fx " << r.lens.brown.fx << ", fy " << r.lens.brown.fy
      << "; Hugin has one focal length)";
  o << "\n";
  for (const auto& s : r.shots) {
    const Eigen::Vector3d ypr = yawPitchRoll(s.rotation);
    o << fmt::format(
        "i w{} h{} f{} v{:.8g} Ra0 Rb0 Rc0 Rd0 Re0 Eev0 Er1 Eb1 r{:.8g} p{:.8g} y{:.8g} TrX0 TrY0 "
        "TrZ0 Tpy0 Tpp0 j0 a{:.8g} b{:.8g} c{:.8g} d{:.8g} e{:.8g} g0 t0 Va1 Vb0 Vc0 Vd0 Vx0 "
        "Vy0 Vm5 n\"{}\"\n",
        w, h, fisheye ? 3 : 0, hfov, ypr.z(), ypr.y(), ypr.x(), abc.x(), abc.y(), abc.z(),
        pp.x() - 0.5 * w, pp.y() - 0.5 * h, (dir / s.file).string());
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
