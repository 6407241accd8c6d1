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
#include "relcam/calib/intrinsics.h"
#include "relcam/calib/live_view.h"
#include "relcam/calib/rig_calibration.h"
#include "relcam/calib/stitch.h"
#include "relcam/calib/synthetic.h"
#include "relcam/common/atomic_file.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/rig_config.h"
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
  std::string intrinsics;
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
  app->add_option("--intrinsics", o.intrinsics,
                  "a lens calibrated beforehand (relcam-calib intrinsics --out): the solve "
                  "starts from it and holds it (--free NAME refines a parameter of it)")
      ->check(CLI::ExistingFile);
}

Expected<void> applyFreeFix(const CommonOptions& c, RigCalibrationOptions& opt) {
  const auto lens_names = lensParamNames(opt.initial_lens.model);
  opt.lens_free = c.intrinsics.empty() ? defaultLensFree(opt.initial_lens.model)
                                       : std::vector<bool>(lens_names.size(), false);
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

/// --intrinsics: the lens of a board calibration, for images of the capture's size.
Expected<void> useIntrinsics(const CommonOptions& c, int width, int height, lens::Lens& lens,
                             std::ostream& err) {
  if (c.intrinsics.empty()) return {};
  auto cal = readCalibration(c.intrinsics);
  if (!cal) return std::unexpected(cal.error());
  if (cal->width != width || cal->height != height) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("--intrinsics {}: calibrated for {}x{} images, the capture's are {}x{}",
                            c.intrinsics, cal->width, cal->height, width, height));
  }
  lens = cal->lens;
  err << "lens from " << c.intrinsics << " (held)\n";
  return {};
}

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
    if (auto r = useIntrinsics(c, width, height, opt.initial_lens, err); !r) {
      return std::unexpected(r.error());
    }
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
  if (auto r = useIntrinsics(c, width, height, opt.initial_lens, err); !r) {
    return std::unexpected(r.error());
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
  const bool any_kin = std::find(cal.kinematics_free.begin(), cal.kinematics_free.end(), true) !=
                       cal.kinematics_free.end();
  out << (any_kin ? "kinematics:\n" : "kinematics: all held (the nominal head)\n");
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
      "tracks in {} shots ({} outliers dropped){}\n",
      r.rms_px, r.median_px, r.max_px, r.observations, r.tracks, r.shots, r.outliers,
      cal.solve_seconds > 0 ? fmt::format("; solved in {:.2f} s", cal.solve_seconds)
                            : std::string());  // (a file does not keep the time)
  for (const auto& d : cal.diagnostics) out << "warning: " << d << "\n";
  out << plateAdvice(cal, threshold_mm) << "\n";
}

struct StitchCli {
  std::string dir, calibration, out, report, pto;
  StitchOptions options;
  bool no_exposure = false, no_vignetting = false, strict = false;
  std::optional<std::size_t> stop;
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
  app->add_option("--stop", o.stop,
                  "dolly stop to stitch, for a capture set shot at several stops along the "
                  "rail (capture.json's 'stop'; each stop is its own panorama)");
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
  c.options.stop = c.stop;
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

/// The board options that intrinsics and simulate-board share.
struct BoardArgs {
  std::string board = "9x6";
  double square_mm = 25;
  std::string pattern = "chessboard";
  double marker_mm = 0;
  std::string dictionary = "DICT_5X5_100";
};

void addBoardOptions(CLI::App* app, BoardArgs& o) {
  app->add_option("--board", o.board,
                  "the board's inner corners, COLSxROWS (a 10 x 7 squares board has 9x6)")
      ->capture_default_str();
  app->add_option("--square-mm", o.square_mm,
                  "the printed squares' side in mm (sets the poses' scale; the lens does not "
                  "depend on it)")
      ->capture_default_str();
  app->add_option("--pattern", o.pattern,
                  "chessboard (the whole board must be in view) or charuco (a marker in each "
                  "white square: every corner is identified, so a board partly out of the frame "
                  "or partly hidden still counts; OpenCV's CharucoBoard of (COLS+1) x (ROWS+1) "
                  "squares)")
      ->check(CLI::IsMember({"chessboard", "charuco"}))
      ->capture_default_str();
  app->add_option("--marker-mm", o.marker_mm,
                  "charuco: the markers' side in mm (0 = 0.6 of the square's)")
      ->capture_default_str();
  app->add_option("--dictionary", o.dictionary,
                  "charuco: OpenCV's ArUco dictionary (DICT_4X4_50 ... DICT_7X7_1000, "
                  "DICT_ARUCO_ORIGINAL)")
      ->capture_default_str();
}

Expected<BoardSpec> parseBoard(const BoardArgs& a) {
  BoardSpec b;
  char x = 0;
  char extra = 0;
  if (std::sscanf(a.board.c_str(), "%d%c%d%c", &b.cols, &x, &b.rows, &extra) != 3 ||
      (x != 'x' && x != 'X') || b.cols < 2 || b.rows < 2 || b.cols > 100 || b.rows > 100) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("--board \"{}\": expected COLSxROWS, the inner corners (e.g. 9x6)", a.board));
  }
  if (!(a.square_mm > 0)) {
    return fail(ErrorCode::kInvalidArgument, "--square-mm must be positive");
  }
  b.square_mm = a.square_mm;
  if (a.pattern == "charuco") {
    b.kind = BoardSpec::Kind::kCharuco;
    b.marker_mm = a.marker_mm;
    b.dictionary = a.dictionary;
    if (const std::string e = charucoSpecError(b); !e.empty()) {
      return fail(ErrorCode::kInvalidArgument, "--pattern charuco: " + e);
    }
  }
  return b;
}

lens::Lens::Model parseModel(const std::string& m) {
  return m == "fisheye" ? lens::Lens::Model::kFisheye : lens::Lens::Model::kBrownConrady;
}

struct IntrinsicsCli {
  std::vector<std::string> inputs;
  BoardArgs board;
  std::string model = "brown-conrady";
  std::string out;
  double fov_deg = 180;
  double huber_px = 1.0;
  std::vector<std::string> fix, free;
  int threads = 2;
  bool strict = false;
};

void addIntrinsics(CLI::App* app, IntrinsicsCli& o) {
  app->add_option("IMAGES", o.inputs,
                  "images of the board, or directories of them (PNG, JPEG, TIFF, BMP; "
                  "read as grey, in name order)")
      ->required();
  addBoardOptions(app, o.board);
  app->add_option("--model", o.model, "lens model (common/lens.h)")
      ->check(CLI::IsMember({"brown-conrady", "fisheye"}))
      ->capture_default_str();
  app->add_option("--fov-deg", o.fov_deg,
                  "fisheye: the field of view across the width to start from, if OpenCV's "
                  "fisheye calibration does not converge")
      ->capture_default_str();
  app->add_option("--fix", o.fix, "hold a lens parameter at its start (repeatable; e.g. p1)");
  app->add_option("--free", o.free, "estimate a parameter held by default (k3; fisheye k3, k4)");
  app->add_option("--huber-px", o.huber_px, "robust loss scale in pixels")->capture_default_str();
  app->add_option("--threads", o.threads, "solver threads")->capture_default_str();
  app->add_option("--out", o.out,
                  "calibration file to write (atomically): the lens with its standard "
                  "deviations, the nominal head; relcam-calib rig --intrinsics reads it")
      ->required();
  app->add_flag("--strict", o.strict,
                "exit 3 when the calibration found something wrong (the file is still written)");
}

/// Files named by the inputs: files as given, directories' images in name order.
Expected<std::vector<fs::path>> imageFiles(const std::vector<std::string>& inputs) {
  std::vector<fs::path> out;
  for (const auto& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::vector<fs::path> dir;
      for (const auto& e : fs::directory_iterator(in, ec)) {
        std::string ext = e.path().extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(),
                       [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
        if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg" ||
                                    ext == ".tif" || ext == ".tiff" || ext == ".bmp")) {
          dir.push_back(e.path());
        }
      }
      if (ec) return fail(ErrorCode::kIo, fmt::format("{}: {}", in, ec.message()));
      std::sort(dir.begin(), dir.end());
      out.insert(out.end(), dir.begin(), dir.end());
    } else if (fs::exists(in, ec)) {
      out.emplace_back(in);
    } else {
      return fail(ErrorCode::kIo, fmt::format("{}: no such file or directory", in));
    }
  }
  if (out.empty()) return fail(ErrorCode::kIo, "no images among the inputs");
  return out;
}

int runIntrinsics(const IntrinsicsCli& c, std::ostream& out, std::ostream& err) {
  auto board = parseBoard(c.board);
  if (!board) {
    err << "relcam-calib: " << board.error().message << "\n";
    return 2;
  }
  auto files = imageFiles(c.inputs);
  if (!files) {
    err << "relcam-calib: " << files.error().describe() << "\n";
    return 1;
  }
  IntrinsicsOptions opt;
  opt.model = parseModel(c.model);
  opt.fisheye_fov_deg = c.fov_deg;
  opt.huber_px = c.huber_px;
  opt.threads = c.threads;
  opt.progress = [&err](const std::string& m) { err << m << "\n"; };
  const auto names = lensParamNames(opt.model);
  opt.lens_free = defaultLensFree(opt.model);
  for (const auto* list : {&c.fix, &c.free}) {
    for (const auto& n : *list) {
      const auto it =
          std::find_if(names.begin(), names.end(), [&](const char* k) { return n == k; });
      if (it == names.end()) {
        std::string known;
        for (const char* k : names) known += std::string(known.empty() ? "" : ", ") + k;
        err << fmt::format("relcam-calib: unknown lens parameter \"{}\" (known: {})\n", n, known);
        return 2;
      }
      opt.lens_free[static_cast<std::size_t>(it - names.begin())] = list == &c.free;
    }
  }
  std::vector<BoardView> views;
  std::vector<std::string> missed;
  int width = 0, height = 0;
  for (std::size_t i = 0; i < files->size(); ++i) {
    const fs::path& f = (*files)[i];
    auto img = readGray(f);
    if (!img) {
      err << "relcam-calib: " << img.error().describe() << "\n";
      return 1;
    }
    if (width == 0) {
      width = img->width;
      height = img->height;
    } else if (img->width != width || img->height != height) {
      err << fmt::format(
          "relcam-calib: {}: {}x{}, the first image is {}x{}; one calibration "
          "is for one image size\n",
          f.string(), img->width, img->height, width, height);
      return 1;
    }
    auto view = detectBoard(*img, *board);
    err << fmt::format("[{}/{}] {}: {}\n", i + 1, files->size(), f.filename().string(),
                       !view ? std::string("no board")
                       : view->ids.empty()
                           ? std::string("board found")
                           : fmt::format("{} of {} corners", view->ids.size(), board->count()));
    if (view) {
      view->name = f.filename().string();
      views.push_back(std::move(*view));
    } else {
      missed.push_back(f.filename().string());
    }
  }
  auto cal = calibrateIntrinsics(width, height, *board, views, opt);
  if (!cal) {
    err << "relcam-calib: " << cal.error().describe() << "\n";
    return 1;
  }
  if (!missed.empty()) {
    std::string list;
    for (const auto& m : missed) list += (list.empty() ? "" : ", ") + m;
    cal->diagnostics.insert(
        cal->diagnostics.begin(),
        board->kind == BoardSpec::Kind::kCharuco
            ? fmt::format("no {} ChArUco board ({}) found in {} of {} images ({}): at least 8 "
                          "corners must be identified; check --dictionary and --board, "
                          "sharpness and exposure",
                          c.board.board, board->dictionary, missed.size(), files->size(), list)
            : fmt::format("no {} board found in {} of {} images ({}): the whole board must be in "
                          "view, sharp and not overexposed (--pattern charuco accepts a board "
                          "partly out of view)",
                          c.board.board, missed.size(), files->size(), list));
  }
  out << fmt::format("lens ({}), {}x{}:\n", c.model, width, height);
  const auto v = lensToArray(cal->lens);
  for (std::size_t i = 0; i < names.size(); ++i) {
    out << (cal->lens_free[i]
                ? fmt::format("  {:4} {:14.8g} +- {:.3g}\n", names[i], v[i], cal->lens_std[i])
                : fmt::format("  {:4} {:14.8g} (held)\n", names[i], v[i]));
  }
  out << fmt::format(
      "residuals: RMS {:.3f} px, median {:.3f} px, max {:.3f} px over {} corners in {} views; "
      "coverage {:.0f} % of the image; solved in {:.2f} s\n",
      cal->rms_px, cal->median_px, cal->max_px, cal->corners, cal->views.size(),
      100 * cal->coverage, cal->solve_seconds);
  out << "views (RMS px, max px, board tilt deg, distance mm):\n";
  for (const auto& vf : cal->views) {
    out << fmt::format("  {:24} {:6.3f} {:6.3f} {:5.1f} {:7.0f}\n", vf.name, vf.rms_px, vf.max_px,
                       vf.tilt_deg, vf.t_mm.norm());
  }
  for (const auto& d : cal->diagnostics) out << "warning: " << d << "\n";
  if (auto w = writeCalibration(c.out, asRigCalibration(*cal)); !w) {
    err << "relcam-calib: " << w.error().describe() << "\n";
    return 1;
  }
  err << "wrote " << c.out << "\n";
  return c.strict && !cal->diagnostics.empty() ? 3 : 0;
}

struct SimBoardCli {
  std::string out;
  BoardArgs board;
  std::string model = "brown-conrady";
  int width = 640, height = 480;
  double fov_deg = 0;
  int views = 15;
  double noise = 1.0;
  std::uint64_t seed = 1;
};

void addSimBoard(CLI::App* app, SimBoardCli& o) {
  app->add_option("--out", o.out, "directory to write board-NN.png and truth.yaml into")
      ->required();
  addBoardOptions(app, o.board);
  app->add_option("--model", o.model,
                  "the simulated lens: brown-conrady (k1 -0.12, k2 0.03, p1 5e-4, p2 -3e-4) or "
                  "fisheye (equidistant, k1 -0.01, k2 0.002)")
      ->check(CLI::IsMember({"brown-conrady", "fisheye"}))
      ->capture_default_str();
  app->add_option("--width", o.width, "image width")
      ->capture_default_str()
      ->check(CLI::Range(64, 8192));
  app->add_option("--height", o.height, "image height")
      ->capture_default_str()
      ->check(CLI::Range(64, 8192));
  app->add_option("--fov-deg", o.fov_deg,
                  "horizontal field of view (0 = 70 deg pinhole, 160 deg fisheye)");
  app->add_option("--views", o.views, "number of images")
      ->capture_default_str()
      ->check(CLI::Range(1, 200));
  app->add_option("--noise", o.noise, "pixel noise, grey levels (sigma)")->capture_default_str();
  app->add_option("--seed", o.seed, "random seed")->capture_default_str();
}

int runSimBoard(const SimBoardCli& c, std::ostream& out, std::ostream& err) {
  auto board = parseBoard(c.board);
  if (!board) {
    err << "relcam-calib: " << board.error().message << "\n";
    return 2;
  }
  const lens::Lens l = exampleBoardLens(parseModel(c.model), c.width, c.height, c.fov_deg);
  std::error_code ec;
  fs::create_directories(c.out, ec);
  if (ec) {
    err << fmt::format("relcam-calib: {}: {}\n", c.out, ec.message());
    return 1;
  }
  const auto poses = boardPoses(l, c.width, c.height, *board, c.views, c.seed);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const GrayImage img = renderBoard(l, c.width, c.height, *board, poses[i], c.noise, c.seed + i);
    const fs::path f = fs::path(c.out) / fmt::format("board-{:02}.png", i);
    if (auto w = writeGrayPng(f, img); !w) {
      err << "relcam-calib: " << w.error().describe() << "\n";
      return 1;
    }
    err << fmt::format("[{}/{}] {}\n", i + 1, poses.size(), f.string());
  }
  RigCalibration truth;
  truth.width = c.width;
  truth.height = c.height;
  truth.lens = l;
  truth.lens_free.assign(lensParamNames(l.model).size(), false);
  truth.kinematics_free.fill(false);
  truth.diagnostics.emplace_back("simulated: the true lens of the board images beside this file");
  if (auto w = writeCalibration(fs::path(c.out) / "truth.yaml", truth); !w) {
    err << "relcam-calib: " << w.error().describe() << "\n";
    return 1;
  }
  out << fmt::format("wrote {} board images and truth.yaml to {}\n", poses.size(), c.out);
  return 0;
}

struct LiveCli {
  std::string rig = "config/rig-sim-scene.yaml";
  std::string calibration;
  LiveViewOptions options;
  std::string screenshot;
};

void addLive(CLI::App* app, LiveCli& o) {
  app->add_option("--rig", o.rig,
                  "rig config YAML (the simulated head with the scene camera "
                  "by default)")
      ->capture_default_str();
  app->add_option("--calibration", o.calibration,
                  "a calibration (rig or intrinsics --out): its lens turns pixels into bearings "
                  "and its plate advice is shown")
      ->check(CLI::ExistingFile);
  app->add_option("--sweep-deg", o.options.sweep_deg, "pan sweep half-width")
      ->capture_default_str();
  app->add_option("--step-deg", o.options.step_deg, "pan step per frame")->capture_default_str();
  app->add_option("--tilt-deg", o.options.tilt_deg, "tilt during the sweep")->capture_default_str();
  app->add_option("--frames", o.options.max_frames, "stop after N frames (0: until Q or Esc)")
      ->capture_default_str();
  app->add_option("--screenshot", o.screenshot, "write the window's last frame here (PNG)");
  app->add_option("--threshold-mm", o.options.threshold_mm, "for the advice")
      ->capture_default_str();
}

int runLive(LiveCli& c, std::ostream& err) {
  auto cfg = rig::loadRigConfig(c.rig);
  if (!cfg) {
    err << "relcam-calib: " << cfg.error().describe() << "\n";
    return 1;
  }
  rig::SystemClock clock;
  auto r = rig::makeRig(*cfg, clock);
  if (!r) {
    err << "relcam-calib: " << r.error().describe() << "\n";
    return 1;
  }
  const rig::CameraInfo info = r->camera->info();
  if (r->scene) c.options.nominal_lens_note = "the simulated camera's true lens";
  c.options.nominal_lens = r->scene ? r->scene->options().lens
                                    : lens::Lens::pinhole(info.width, info.height,
                                                          info.hfov_deg * std::numbers::pi / 180);
  if (!c.calibration.empty()) {
    auto cal = readCalibration(c.calibration);
    if (!cal) {
      err << "relcam-calib: " << cal.error().describe() << "\n";
      return 1;
    }
    if (cal->width != info.width || cal->height != info.height) {
      err << fmt::format("relcam-calib: {}: calibrated for {}x{} images, the camera gives {}x{}\n",
                         c.calibration, cal->width, cal->height, info.width, info.height);
      return 1;
    }
    c.options.calibration = std::move(*cal);
  }
  c.options.screenshot = c.screenshot;
  c.options.progress = [&err](const std::string& m) { err << m << "\n"; };
  if (auto v = runLiveView(*r->mount, *r->camera, clock, c.options); !v) {
    err << "relcam-calib: " << v.error().describe() << "\n";
    return 1;
  }
  if (!c.screenshot.empty()) err << "wrote " << c.screenshot << "\n";
  return 0;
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
      "the world's vertical and the pan and tilt zero offsets are held (docs/calib.md). The lens "
      "may instead be calibrated first from chessboard images (intrinsics) and held (rig "
      "--intrinsics).",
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
  IntrinsicsCli intr_opt;
  CLI::App* intr_cmd = app.add_subcommand(
      "intrinsics",
      "calibrate the lens from images of a chessboard or ChArUco board (OpenCV's detection and "
      "closed-form "
      "start, refined in Ceres): prints each parameter with its standard deviation, the "
      "residuals per view and what to improve; writes CAL.yaml for rig --intrinsics");
  addIntrinsics(intr_cmd, intr_opt);
  std::string report_path;
  double report_threshold = 0.5;
  CLI::App* report_cmd = app.add_subcommand(
      "report",
      "print a calibration file (rig or intrinsics --out): every estimated parameter with its "
      "standard deviation, the residuals, the warnings and the plate advice");
  report_cmd->add_option("CAL", report_path, "calibration file")
      ->required()
      ->check(CLI::ExistingFile);
  report_cmd
      ->add_option("--threshold-mm", report_threshold,
                   "offsets below this are 'on the axes' in the advice")
      ->capture_default_str();
  LiveCli live_opt;
  CLI::App* live_cmd = app.add_subcommand(
      "live",
      "a window with the camera's picture while the head sweeps in pan: feature tracks "
      "coloured by their parallax (green < 0.5 px, yellow < 2 px, red), the parallax figures "
      "and the calibration's plate advice, for adjusting the camera on its plate by eye");
  addLive(live_cmd, live_opt);
  SimBoardCli sim_opt;
  CLI::App* sim_cmd = app.add_subcommand("simulate-board",
                                         "render chessboard or ChArUco images through a known lens "
                                         "(and write it as truth.yaml), to try "
                                         "intrinsics without a camera");
  addSimBoard(sim_cmd, sim_opt);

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
              : intr_cmd->parsed()   ? intr_cmd->help()
              : report_cmd->parsed() ? report_cmd->help()
              : live_cmd->parsed()   ? live_cmd->help()
              : sim_cmd->parsed()    ? sim_cmd->help()
                                     : app.help());
      return 0;
    }
    err << "relcam-calib: " << e.what() << "\n";
    return 2;
  }
  if (stitch_cmd->parsed()) return runStitch(stitch_opt, out, err);
  if (intr_cmd->parsed()) return runIntrinsics(intr_opt, out, err);
  if (sim_cmd->parsed()) return runSimBoard(sim_opt, out, err);
  if (live_cmd->parsed()) return runLive(live_opt, err);
  if (report_cmd->parsed()) {
    auto cal = readCalibration(report_path);
    if (!cal) {
      err << "relcam-calib: " << cal.error().describe() << "\n";
      return 1;
    }
    out << fmt::format("{}: {}x{} images\n", report_path, cal->width, cal->height);
    report(*cal, report_threshold, out);
    return 0;
  }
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
