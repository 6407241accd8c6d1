#include "relcam/calib/cli.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numbers>
#include <optional>

#include "relcam/calib/calibration_file.h"
#include "relcam/calib/features.h"
#include "relcam/calib/rig_calibration.h"
#include "relcam/calib/stitch.h"
#include "relcam/calib/synthetic.h"
#include "relcam/common/atomic_file.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/sim_scene.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;

struct CommonOptions {
  std::string dir;
  std::string observations = "ground-truth";
  std::size_t points = 3000;
  double noise_px = 0.3;
  std::uint64_t seed = 1;
  double range_sigma_mm = 2.0;
  std::vector<std::string> fix;
  std::vector<std::string> free;
  double huber_px = 1.0;
  double outlier_px = 3.0;
  int threads = 2;
  double threshold_mm = 0.5;
  double range_mm = 0;
  std::string range_at;
};

void addCommon(CLI::App* app, CommonOptions& o) {
  app->add_option("CAPTURE_DIR", o.dir, "capture set directory (capture.json and images)")
      ->required()
      ->check(CLI::ExistingDirectory);
  app->add_option("--observations", o.observations,
                  "where the feature observations come from: ground-truth = known points of a "
                  "simulated capture (ground-truth.json) projected through the true head and "
                  "lens with pixel noise, for validating the solver; images = features detected "
                  "and matched in the shots (SIFT; on rendered captures its estimates are still "
                  "biased: docs/calib.md)")
      ->check(CLI::IsMember({"ground-truth", "images"}))
      ->capture_default_str();
  app->add_option("--points", o.points, "ground-truth: points cast into the scene")
      ->capture_default_str();
  app->add_option("--noise-px", o.noise_px, "ground-truth: pixel noise (sigma per coordinate)")
      ->capture_default_str();
  app->add_option("--seed", o.seed, "ground-truth: random seed")->capture_default_str();
  app->add_option("--range-sigma-mm", o.range_sigma_mm,
                  "ground-truth: error of the simulated tape measurement of the nearest feature's "
                  "distance, which fixes the scale")
      ->capture_default_str();
  app->add_option("--range-mm", o.range_mm,
                  "images: the measured distance (mm) from the head's axes to the feature at "
                  "--range-at; without it a simulated capture's ground truth supplies one");
  app->add_option("--range-at", o.range_at,
                  "images: SHOT:X,Y, the shot index and pixel of the measured feature (the "
                  "nearest track there is used)");
  app->add_option("--fix", o.fix,
                  "hold a parameter at its starting value (repeatable; names as in the "
                  "calibration file, e.g. pan_quadratic_per_deg, k2)");
  app->add_option("--free", o.free,
                  "estimate a parameter held by default (repeatable; e.g. k3; freeing a gauge "
                  "parameter such as pan_offset_deg makes it unobservable)");
  app->add_option("--huber-px", o.huber_px, "robust loss scale in pixels")->capture_default_str();
  app->add_option("--outlier-px", o.outlier_px,
                  "after the first solve, drop observations above max(this, 5 sigma) pixels")
      ->capture_default_str();
  app->add_option("--threads", o.threads, "solver threads")->capture_default_str();
  app->add_option("--threshold-mm", o.threshold_mm,
                  "offsets below this are 'on the axes' in the advice and in verify")
      ->capture_default_str();
}

Expected<void> applyFreeFix(const CommonOptions& c, RigCalibrationOptions& opt) {
  const auto lens_names = lensParamNames(opt.initial_lens.model);
  opt.lens_free = defaultLensFree(opt.initial_lens.model);
  auto set = [&](const std::string& name, bool value) -> Expected<void> {
    const auto& kn = kinematicParamNames();
    for (std::size_t i = 0; i < kn.size(); ++i) {
      if (name == kn[i]) {
        opt.kinematics_free[i] = value;
        return {};
      }
    }
    for (std::size_t i = 0; i < lens_names.size(); ++i) {
      if (name == lens_names[i]) {
        opt.lens_free[i] = value;
        return {};
      }
    }
    std::string known;
    for (const char* n : kn) known += std::string(known.empty() ? "" : ", ") + n;
    for (const char* n : lens_names) known += std::string(", ") + n;
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("unknown parameter \"{}\" (known: {})", name, known));
  };
  for (const auto& n : c.fix) {
    if (auto r = set(n, false); !r) return r;
  }
  for (const auto& n : c.free) {
    if (auto r = set(n, true); !r) return r;
  }
  return {};
}

/// The range reference for image observations: the user's measurement (--range-mm at
/// --range-at), or, on a simulated capture, the true distance of the nearest track seen in
/// three shots or more (its first observation's ray cast into the ground-truth geometry).
Expected<void> addImageRange(const CommonOptions& c, const rig::GroundTruth* truth,
                             const rig::CaptureSet& set, CalibrationInput& in, std::ostream& err) {
  std::vector<int> seen(in.track_count, 0);
  std::vector<const Observation*> first(in.track_count, nullptr);
  for (const auto& o : in.observations) {
    ++seen[o.track];
    if (!first[o.track]) first[o.track] = &o;
  }
  if (c.range_mm > 0) {
    std::size_t shot = 0;
    double x = 0, y = 0;
    if (std::sscanf(c.range_at.c_str(), "%zu:%lf,%lf", &shot, &x, &y) != 3) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("--range-at \"{}\": expected SHOT:X,Y", c.range_at));
    }
    double best = 1e300;
    std::optional<std::size_t> track;
    for (const auto& o : in.observations) {
      const double d = (o.pixel - Eigen::Vector2d(x, y)).norm();
      if (o.shot == shot && seen[o.track] >= 2 && d < best) {
        best = d;
        track = o.track;
      }
    }
    if (!track || best > 10.0) {
      return fail(
          ErrorCode::kInvalidArgument,
          fmt::format("--range-at {}: no feature track within 10 px of that pixel", c.range_at));
    }
    in.ranges.push_back({*track, c.range_mm, c.range_sigma_mm});
    return {};
  }
  if (!truth) {
    return fail(ErrorCode::kInvalidArgument,
                "images: give --range-mm and --range-at (a measured distance to one feature): "
                "without a length the optical-centre offset has no scale");
  }
  std::map<std::size_t, rig::CameraPose> pose_by_index;
  for (const auto& g : truth->shots) pose_by_index[g.index] = g.pose;
  double best = 1e300;
  std::optional<RangeReference> ref;
  for (std::size_t t = 0; t < in.track_count; ++t) {
    if (seen[t] < 3) continue;
    const Observation& o = *first[t];
    const auto it = pose_by_index.find(set.shots[o.shot].index);
    if (it == pose_by_index.end()) continue;
    const auto ray = truth->lens.unproject(o.pixel);
    if (!ray) continue;
    const Eigen::Vector3d d = it->second.camera_to_world * *ray;
    const auto hit = truth->near.intersect(it->second.centre_mm, d);
    if (!hit) continue;
    const double dist = (it->second.centre_mm + hit->t * d).norm();
    if (dist < best) {
      best = dist;
      ref = RangeReference{t, dist, c.range_sigma_mm};
    }
  }
  if (!ref) return fail(ErrorCode::kInvalidArgument, "images: no near feature seen in 3 shots");
  err << fmt::format("range reference: track {} at {:.1f} mm (from the ground truth)\n", ref->track,
                     ref->distance_mm);
  in.ranges.push_back(*ref);
  return {};
}

struct Prepared {
  CalibrationInput input;
  RigCalibrationOptions options;
};

Expected<Prepared> prepare(const CommonOptions& c, std::ostream& err) {
  const fs::path dir = c.dir;
  err << "reading " << (dir / rig::kCaptureJson).string() << "\n";
  auto set = rig::readCaptureSet(dir, true);
  if (!set) return std::unexpected(set.error());
  if (set->shots.size() < 2) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{}: {} shot(s); a rig calibration needs a capture of many "
                            "overlapping shots (a full-sphere plan with 50 % overlap)",
                            dir.string(), set->shots.size()));
  }
  const int width = set->camera.value("width", 0);
  const int height = set->camera.value("height", 0);
  const double hfov = set->camera.value("hfov_deg", 0.0);
  if (width <= 0 || height <= 0 || !(hfov > 0 && hfov < 360)) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: capture.json's camera has no usable width, "
                                                 "height and hfov_deg",
                                                 dir.string()));
  }
  Prepared p;
  RigCalibrationOptions& opt = p.options;
  std::vector<rig::MountPose> commanded;
  for (const auto& s : set->shots) commanded.push_back(s.commanded);

  auto truth = rig::readGroundTruth(dir);
  if (c.observations == "images") {
    const lens::Lens::Model model = truth ? truth->lens.model : lens::Lens::Model::kBrownConrady;
    opt.initial_lens = model == lens::Lens::Model::kFisheye
                           ? lens::Lens::equidistant(width, height, hfov * std::numbers::pi / 180)
                           : lens::Lens::pinhole(width, height, hfov * std::numbers::pi / 180);
    FeatureOptions fo;
    fo.progress = [&err](const std::string& m) { err << m << "\n"; };
    auto in = imageObservations(dir, *set, opt.initial_lens, fo);
    if (!in) return std::unexpected(in.error());
    p.input = std::move(*in);
    if (p.input.track_count == 0) {
      return fail(ErrorCode::kInvalidArgument,
                  "images: no feature tracks: no two shots share matching features (blank or "
                  "blurred images, or shots that do not overlap)");
    }
    if (auto r = addImageRange(c, truth ? &*truth : nullptr, *set, p.input, err); !r) {
      return std::unexpected(r.error());
    }
    opt.huber_px = c.huber_px;
    opt.outlier_px = c.outlier_px;
    opt.threads = c.threads;
    opt.progress = [&err](const std::string& m) { err << m << "\n"; };
    if (auto r = applyFreeFix(c, opt); !r) return std::unexpected(r.error());
    return p;
  }
  if (!truth) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("--observations ground-truth needs {}: {}",
                            (dir / rig::kGroundTruthJson).string(), truth.error().message));
  }
  opt.initial_lens = truth->lens.model == lens::Lens::Model::kFisheye
                         ? lens::Lens::equidistant(width, height, hfov * std::numbers::pi / 180)
                         : lens::Lens::pinhole(width, height, hfov * std::numbers::pi / 180);
  if (truth->lens.model == lens::Lens::Model::kFisheye) {
    opt.initial_lens.fisheye.max_theta = truth->lens.fisheye.max_theta;
  }
  rig::SceneOptions so;
  so.width = truth->width;
  so.height = truth->height;
  so.lens = truth->lens;
  so.kinematics = truth->kinematics;
  so.near = truth->near;
  so.threads = 1;
  const rig::SimScene scene(so, {});
  std::map<std::size_t, rig::MountPose> true_by_index;
  for (const auto& g : truth->shots) true_by_index[g.index] = g.axes;
  std::vector<rig::MountPose> true_axes;
  for (const auto& s : set->shots) {
    const auto it = true_by_index.find(s.index);
    true_axes.push_back(it != true_by_index.end() ? it->second : s.commanded);
  }
  SyntheticOptions syn;
  syn.points = c.points;
  syn.pixel_sigma = c.noise_px;
  syn.seed = c.seed;
  syn.range_sigma_mm = c.range_sigma_mm;
  SyntheticCapture cap = synthesizeObservations(scene, commanded, syn, true_axes);
  err << fmt::format(
      "observations: {} from {} points projected through the true model ({} near), noise {} px\n",
      cap.input.observations.size(), cap.points.size(), cap.near_tracks, c.noise_px);
  p.input = std::move(cap.input);
  opt.huber_px = c.huber_px;
  opt.outlier_px = c.outlier_px;
  opt.threads = c.threads;
  opt.progress = [&err](const std::string& s) { err << s << "\n"; };
  if (auto r = applyFreeFix(c, opt); !r) return std::unexpected(r.error());
  return p;
}

void report(const RigCalibration& cal, double threshold_mm, std::ostream& out) {
  std::array<double, kKinParams> k;
  cal.kinematics.toArray(k.data());
  out << "kinematics:\n";
  for (std::size_t i = 0; i < k.size(); ++i) {
    if (!cal.kinematics_free[i]) continue;
    out << fmt::format("  {:32} {:12.6g} +- {:.3g}\n", kinematicParamNames()[i], k[i],
                       cal.kinematics_std[i]);
  }
  out << "lens (" << (cal.lens.model == lens::Lens::Model::kFisheye ? "fisheye" : "brown-conrady")
      << "):\n";
  const auto names = lensParamNames(cal.lens.model);
  const auto v = lensToArray(cal.lens);
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (!cal.lens_free[i]) continue;
    out << fmt::format("  {:32} {:12.6g} +- {:.3g}\n", names[i], v[i], cal.lens_std[i]);
  }
  const Residuals& r = cal.residuals;
  out << fmt::format(
      "residuals: RMS {:.3f} px, median {:.3f} px, max {:.3f} px over {} observations of {} "
      "tracks in {} shots ({} outliers dropped); solved in {:.2f} s\n",
      r.rms_px, r.median_px, r.max_px, r.observations, r.tracks, r.shots, r.outliers,
      cal.solve_seconds);
  for (const auto& d : cal.diagnostics) out << "warning: " << d << "\n";
  out << plateAdvice(cal, threshold_mm) << "\n";
}

struct StitchCli {
  std::string dir, calibration, out, report, pto;
  StitchOptions options;
  bool no_exposure = false, no_vignetting = false, strict = false;
};

void addStitch(CLI::App* app, StitchCli& o) {
  app->add_option("CAPTURE_DIR", o.dir, "capture set directory (capture.json and images)")
      ->required()
      ->check(CLI::ExistingDirectory);
  app->add_option("--calibration", o.calibration,
                  "rig calibration (relcam-calib rig --out): the lens and the kinematic model "
                  "that predict each shot's rotation from its commanded angles")
      ->required()
      ->check(CLI::ExistingFile);
  app->add_option("--out", o.out,
                  "equirectangular panorama to write: float OpenEXR, linear RGBA "
                  "(alpha = coverage), the stitch report in its metadata")
      ->required();
  app->add_option("--report", o.report, "also write the stitch report as JSON here");
  app->add_option("--pto", o.pto, "also write a Hugin project of the stitch here");
  app->add_option("--width", o.options.width,
                  "panorama width in pixels (height = width / 2); 0 = the lens' resolution")
      ->capture_default_str();
  app->add_option("--bands", o.options.bands, "multiband blending levels (0 = hard seams)")
      ->capture_default_str();
  app->add_option("--features", o.options.max_features, "SIFT keypoints per shot")
      ->capture_default_str();
  app->add_option("--prior-deg", o.options.prior_sigma_deg,
                  "standard deviation (deg, per axis) of each shot's rotation about the rig "
                  "model's prediction; larger corrections are flagged")
      ->capture_default_str();
  app->add_flag("--refine-intrinsics", o.options.refine_intrinsics,
                "also refine the lens in the bundle adjustment");
  app->add_flag("--no-exposure", o.no_exposure, "no per-shot gain compensation");
  app->add_flag("--no-vignetting", o.no_vignetting, "no vignetting compensation");
  app->add_option("--threads", o.options.threads, "threads")->capture_default_str();
  app->add_flag("--strict", o.strict,
                "exit 3 when the stitch found something wrong (the outputs are still written)");
}

int runStitch(StitchCli& c, std::ostream& out, std::ostream& err) {
  auto cal = readCalibration(c.calibration);
  if (!cal) {
    err << "relcam-calib: " << cal.error().describe() << "\n";
    return 1;
  }
  c.options.exposure = !c.no_exposure;
  c.options.vignetting = !c.no_vignetting;
  c.options.progress = [&err](const std::string& m) { err << m << "\n"; };
  auto r = stitchCapture(c.dir, *cal, c.options);
  if (!r) {
    err << "relcam-calib: " << r.error().describe() << "\n";
    return 1;
  }
  if (auto w = writePanoramaExr(c.out, *r); !w) {
    err << "relcam-calib: " << w.error().describe() << "\n";
    return 1;
  }
  err << "wrote " << c.out << "\n";
  if (!c.report.empty()) {
    if (auto w = writeFileAtomic(c.report, stitchReport(*r).dump(2) + "\n"); !w) {
      err << "relcam-calib: " << w.error().describe() << "\n";
      return 1;
    }
    err << "wrote " << c.report << "\n";
  }
  if (!c.pto.empty()) {
    if (auto w = writePto(c.pto, *r, c.dir); !w) {
      err << "relcam-calib: " << w.error().describe() << "\n";
      return 1;
    }
    err << "wrote " << c.pto << "\n";
  }
  std::size_t placed = 0;
  for (const auto& s : r->shots) placed += s.from_features ? 1 : 0;
  out << fmt::format(
      "stitch: {} of {} shots placed by features ({} from the rig model alone), coverage {:.3f} "
      "%\n",
      placed, r->shots.size(), r->shots.size() - placed, 100.0 * r->coverage);
  out << fmt::format(
      "residuals: RMS {:.3f} px, median {:.3f} px over {} observations of {} tracks ({} "
      "outliers dropped)\n",
      r->rms_px, r->median_px, r->observations, r->tracks, r->outliers);
  out << fmt::format(
      "parallax: median {:.3f} px, max {:.2f} px{}\n", r->parallax_median_px, r->parallax_max_px,
      r->nearest_feature_m > 0 ? fmt::format(", nearest feature {:.2f} m", r->nearest_feature_m)
                               : std::string());
  const auto& t = r->timings;
  out << fmt::format(
      "time: {:.2f} s (read {:.2f}, features {:.2f}, matching {:.2f}, adjustment {:.2f}, "
      "photometry {:.2f}, blending {:.2f})\n",
      t.total_s, t.load_s, t.features_s, t.matching_s, t.adjust_s, t.photometric_s, t.blend_s);
  for (const auto& d : r->diagnostics) out << "warning: " << d << "\n";
  return c.strict && !r->diagnostics.empty() ? 3 : 0;
}

}  // namespace

int calibMain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "relcam-calib: calibrates the pan/tilt head and its camera from a capture set.\n\n"
      "The head's kinematic model (rig/kinematics.h: tilt-axis offset and non-orthogonality, "
      "the camera's optical-centre offset and its mounting rotation, servo gains and "
      "non-linearity) and the lens are estimated with Ceres from features seen in many "
      "overlapping shots of a scene with near (0.5-3 m) and far features: the parallax of the "
      "near ones reveals the offset, a measured distance fixes its scale. The pan axis defines "
      "the world's vertical and the pan and tilt zero offsets are held (docs/calib.md).",
      "relcam-calib"};
  app.require_subcommand(1);
  CommonOptions rig_opt;
  std::string out_path;
  CLI::App* rig_cmd = app.add_subcommand(
      "rig",
      "calibrate: writes CAL.yaml (every parameter with its standard deviation, the "
      "residuals) and prints how to move the camera on its plate");
  addCommon(rig_cmd, rig_opt);
  rig_cmd->add_option("--out", out_path, "calibration file to write (atomically)")->required();
  CommonOptions ver_opt;
  CLI::App* ver_cmd = app.add_subcommand(
      "verify",
      "after moving the camera: calibrates a new capture and exits 0 when the optical "
      "centre is within --threshold-mm of the tilt axis, 1 otherwise");
  addCommon(ver_cmd, ver_opt);
  StitchCli stitch_opt;
  CLI::App* stitch_cmd = app.add_subcommand(
      "stitch",
      "stitch a capture set into a 4-pi equirectangular panorama with the rig calibration: "
      "rotations predicted from the commanded angles, features matched between predicted "
      "overlaps, a rig-aware bundle adjustment, exposure and vignetting compensation, "
      "multiband blending (docs/stitch.md). Exit 0, 1 on failure, 3 with --strict when "
      "something is wrong (a coverage hole, a textureless or misplaced shot)");
  addStitch(stitch_cmd, stitch_opt);

  std::vector<std::string> rev(args.rbegin(), args.rend());
  try {
    app.parse(rev);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return 0;
  } catch (const CLI::ParseError& e) {
    // Subcommand help and errors.
    if (e.get_exit_code() == 0) {
      out << (rig_cmd->parsed()      ? rig_cmd->help()
              : ver_cmd->parsed()    ? ver_cmd->help()
              : stitch_cmd->parsed() ? stitch_cmd->help()
                                     : app.help());
      return 0;
    }
    err << "relcam-calib: " << e.what() << "\n";
    return 2;
  }
  if (stitch_cmd->parsed()) return runStitch(stitch_opt, out, err);
  const bool verify = ver_cmd->parsed();
  const CommonOptions& c = verify ? ver_opt : rig_opt;
  auto prepared = prepare(c, err);
  if (!prepared) {
    err << "relcam-calib: " << prepared.error().describe() << "\n";
    return 1;
  }
  auto cal = calibrateRig(prepared->input, prepared->options);
  if (!cal) {
    err << "relcam-calib: " << cal.error().describe() << "\n";
    return 1;
  }
  report(*cal, c.threshold_mm, out);
  if (verify) {
    const auto& o = cal->kinematics.camera_offset_mm;
    const bool observable = std::find(cal->unobservable.begin(), cal->unobservable.end(),
                                      "camera_offset_x_mm") == cal->unobservable.end();
    const bool on = observable && std::all_of(o.begin(), o.end(), [&](double v) {
                      return std::abs(v) < c.threshold_mm;
                    });
    out << (on ? fmt::format("verify: OK, the optical centre is on the tilt axis within {} mm\n",
                             c.threshold_mm)
               : fmt::format("verify: FAILED, the optical centre is not within {} mm of the tilt "
                             "axis{}\n",
                             c.threshold_mm, observable ? "" : " (the offset is undetermined)"));
    return on ? 0 : 1;
  }
  if (auto w = writeCalibration(out_path, *cal); !w) {
    err << "relcam-calib: " << w.error().describe() << "\n";
    return 1;
  }
  err << "wrote " << out_path << "\n";
  return 0;
}

}  // namespace relcam::calib
