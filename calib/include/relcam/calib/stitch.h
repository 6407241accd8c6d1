#pragma once
// Stitching (issue 5, docs/stitch.md): a capture set and its rig calibration -> a 4-pi
// equirectangular panorama (linear float RGBA, alpha = coverage), a stitch report (JSON and
// the EXR's metadata) and a Hugin .pto project.
//
// Pipeline:
//  1. Each shot's rotation is PREDICTED from its commanded axis angles through the calibrated
//     kinematic model (rig::cameraPose); its optical centre too (the calibrated offset).
//  2. SIFT keypoints per shot, unprojected through the calibrated lens; matched (Lowe's ratio)
//     only between the pairs the prediction says overlap, and only among the keypoints that
//     fall in the predicted overlap (with a margin); RANSAC on the pair's relative rotation
//     (two-ray minimal sets, Kabsch) rejects mismatches. Inlier matches join into tracks
//     (union-find; a track with two keypoints of one shot is dropped).
//  3. Shots whose measured relative rotations disagree with the prediction (median over their
//     pairs above `reinit_deg`) are re-initialised from their best neighbour: wrong commanded
//     angles or a slipped servo.
//  4. Bundle adjustment (Ceres): per shot a rotation correction delta (angle-axis, world frame,
//     R = Exp(delta) R_predicted) under a Gaussian prior of `prior_sigma_deg` per axis with a
//     Huber tail (so the data wins when it demands a large correction); per track a unit
//     bearing X and an inverse distance w >= 0 (1/m) seen from the calibrated optical centres,
//     p_cam = R^T (X - w C) (the parallax of near features does not bias the rotations);
//     optionally the intrinsics. Robust loss, then an outlier cut and a final solve.
//  5. Photometry: a per-shot gain and a radial vignetting law log V = sum_k b_k (theta /
//     theta_max)^(2k) (theta the ray's angle from the optical axis) fitted jointly, in the log
//     domain by iteratively reweighted least squares, to the brightness of directions seen by
//     two shots; the gains are anchored on the recorded exposures.
//  6. Blending: seams where each direction goes to the shot that sees it farthest from its
//     image border; multiband (Laplacian pyramid) blending on the equirectangular grid with the
//     horizontal wrap and, across the poles, the reflection that continues a column over the
//     zenith/nadir to the opposite meridian (no seam or pinching at the poles).
//
// Degenerate inputs are reported in StitchResult::diagnostics and per shot/pair `flags`: a
// coverage hole (with the plan's missing shots), a textureless shot (placed from the model
// prior), a shot whose rotation had to be corrected far from the prediction (wrong commanded
// angles), large residuals.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "relcam/calib/rig_calibration.h"
#include "relcam/common/error.h"

namespace relcam::calib {

struct StitchOptions {
  // Features and matching
  int max_features = 2000;      ///< SIFT keypoints per shot
  double sift_contrast = 0.02;  ///< SIFT's contrast threshold (OpenCV's default is 0.04)
  double ratio = 0.75;          ///< Lowe's ratio test
  double min_overlap = 0.04;    ///< predicted fraction of a shot inside the other to match them
  double match_margin_deg = 6;  ///< keypoints this far outside the predicted overlap still match
  double ransac_px = 3.0;  ///< RANSAC threshold on the relative rotation (pixels at the centre)
  std::size_t min_pair_inliers = 12;
  std::size_t min_keypoints = 40;  ///< fewer: the shot is textureless
  // Bundle adjustment
  double prior_sigma_deg = 0.2;  ///< prior of the per-shot correction, per axis
  double huber_px = 1.0;
  double outlier_px = 2.0;  ///< observations above max(this, 5 sigma) are dropped
  bool refine_intrinsics = false;
  bool scale_weighting = true;  ///< weight observations by the inverse of the keypoint's scale
  bool refine_depth = true;     ///< per-track inverse distance (parallax of near features)
  double reinit_deg = 1.0;  ///< re-initialise a shot whose pairs disagree with the model by more
  /// Per solve. The final solve creeps on (cost -0.5 % over 75 more iterations at 1280 x 720)
  /// without moving a rotation by 1e-5 deg: measured, 30 is enough.
  int max_iterations = 30;
  // Flags
  double flag_residual_px = 1.5;     ///< per shot/pair RMS above: flagged
  double flag_correction_deg = 0.5;  ///< correction from the prediction above: flagged
  // Photometry
  bool exposure = true;
  bool vignetting = true;
  // Panorama
  bool blend = true;  ///< false: registration and report only (no panorama)
  int width = 0;      ///< equirectangular width (height = width / 2); 0 = the lens' resolution
  int max_width = 8192;
  int bands = 5;  ///< multiband levels (0 = feathered seams only)
  int threads = 2;
  /// Byte-identical results for the same input: the bundle adjustment runs on one thread (Ceres'
  /// multithreaded Schur elimination sums in scheduling order). The other threaded stages are
  /// deterministic anyway.
  bool deterministic = true;
  /// A capture set with dolly stops holds one panorama per stop: the stop to stitch (the
  /// shots' `stop` in capture.json). nullopt: every shot, which must then share one stop.
  std::optional<std::size_t> stop;
  std::function<void(const std::string&)> progress;
  /// Polled between the stages and the bundle adjustment's iterations: true ends the stitch
  /// with ECANCELED ("stitch stopped ..."), so SIGTERM need not wait for a whole stitch.
  std::function<bool()> should_stop;
};

struct StitchShot {
  std::size_t index = 0;  ///< the plan's shot index (capture.json)
  std::string file;
  ShotAxes commanded;
  Eigen::Matrix3d predicted = Eigen::Matrix3d::Identity();  ///< camera -> world, the model's
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();   ///< camera -> world, estimated
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();      ///< calibrated optical centre
  std::size_t keypoints = 0;
  std::size_t pairs = 0;         ///< matched pairs it belongs to
  std::size_t observations = 0;  ///< in the final solve
  double rms_px = 0;
  double max_px = 0;
  double correction_deg = 0;   ///< angle between `rotation` and `predicted`
  bool from_features = false;  ///< false: placed from the model prior alone
  bool reinitialised = false;  ///< its pairs disagreed with the prediction (step 3)
  double gain = 1;             ///< photometric gain (image = gain * vignetting * radiance)
  std::vector<std::string> flags;
};

struct StitchPair {
  std::size_t a = 0, b = 0;  ///< positions in StitchResult::shots
  double predicted_overlap = 0;
  std::size_t candidates = 0;  ///< ratio-test matches
  std::size_t inliers = 0;     ///< RANSAC inliers
  double model_deg = 0;        ///< measured relative rotation against the prediction
  std::size_t residuals = 0;   ///< observations of both shots in shared tracks, final solve
  double rms_px = 0;           ///< their reprojection RMS
  double max_px = 0;
  double parallax_px = 0;  ///< RMS shift of the shared tracks between the centres and the origin
  bool flagged = false;
};

/// A control point for the .pto (pixel coordinates in relcam's convention).
struct ControlPoint {
  std::size_t a = 0, b = 0;
  Eigen::Vector2d pa = Eigen::Vector2d::Zero(), pb = Eigen::Vector2d::Zero();
};

struct StitchTimings {
  double load_s = 0, features_s = 0, matching_s = 0, adjust_s = 0, photometric_s = 0, blend_s = 0,
         total_s = 0;
};

struct Panorama {
  int width = 0, height = 0;
  std::vector<float> rgba;  ///< rows top (zenith) first, 4 floats per pixel
};

struct StitchResult {
  int image_width = 0, image_height = 0;
  lens::Lens lens;  ///< the calibrated lens, refined when asked
  std::vector<StitchShot> shots;
  std::vector<StitchPair> pairs;
  std::vector<ControlPoint> control_points;
  std::size_t tracks = 0, observations = 0, outliers = 0;
  double rms_px = 0, median_px = 0;
  double parallax_median_px = 0, parallax_max_px = 0;  ///< over observations (see StitchPair)
  double nearest_feature_m = 0;                        ///< 0: every track at infinity
  std::array<double, 4> vignetting{};                  ///< log V coefficients b_1..b_4
  double theta_max_rad = 0;                            ///< the half diagonal's ray angle
  double coverage = 0;  ///< fraction of the sphere's solid angle (0 without a panorama)
  std::vector<std::size_t> missing_plan_shots;  ///< planned shot indices absent from the set
  std::vector<std::string> diagnostics;         ///< empty = nothing wrong found
  StitchTimings timings;
  Panorama panorama;
};

/// The panorama width a stitch with `options` makes: options.width, or where that is 0 the
/// lens' resolution, one texel a pixel at the calibrated lens' centre (ceil(2 pi f)); clamped
/// to [64, options.max_width], then rounded up to a multiple of 2^(bands + 1) (the multiband
/// pyramid's levels halve it; 64 for 5 bands).
[[nodiscard]] int stitchWidth(const RigCalibration& cal, const StitchOptions& options);

/// Stitches the capture set in `dir` with the calibration `cal` (lens and kinematic model).
/// Fails on unusable input (unreadable set or images, image size unlike the calibration's, no
/// shots); degenerate inputs are reported in the result's diagnostics.
[[nodiscard]] Expected<StitchResult> stitchCapture(const std::filesystem::path& dir,
                                                   const RigCalibration& cal,
                                                   const StitchOptions& options);

/// The stitch report (docs/stitch.md): shots, pairs, residuals, coverage, parallax, timings.
[[nodiscard]] nlohmann::json stitchReport(const StitchResult& r);
/// The panorama as a float OpenEXR (RGBA, linear), the report in its metadata
/// ("relcam:stitch_report"), written atomically. `date_time` ("YYYY:MM:DD HH:MM:SS", when the
/// scene was captured) is its DateTime; empty: OpenImageIO stamps the time of writing.
[[nodiscard]] Expected<void> writePanoramaExr(const std::filesystem::path& path,
                                              const StitchResult& r,
                                              const std::string& date_time = {});
/// Hugin's lens (PanoTools): the ideal projection of horizontal field v (rectilinear, or the
/// equidistant fisheye), then the radial polynomial r_src = (a R^3 + b R^2 + c R + 1 - a - b -
/// c) R with R the radius over half the shorter side. R = 1 is left unchanged, so the scale
/// there belongs to v, which therefore is fitted with a, b, c (not taken from fx alone).
struct HuginLens {
  double v_deg = 0, a = 0, b = 0, c = 0;
  double rms_px = 0, max_px = 0;  ///< radial misfit against the lens over the image
};
/// Radial misfit of a Hugin lens against `l`: for ideal coordinates u (tan of the ray's angle
/// for the rectilinear projection, the angle for the fisheye) out to the image corner, the
/// distorted radius (mean over 8 azimuths, so fx != fy and tangential terms average out)
/// against Hugin's. With `fit`, a, b, c are fitted by least squares (weight u, the area) for
/// the given v; returns the lens with its misfit.
[[nodiscard]] HuginLens huginMisfit(const lens::Lens& l, int w, int h, HuginLens hl, bool fit);
/// The Hugin lens closest to `l`: v by golden-section search (a, b, c by least squares for
/// each v), minimising the weighted RMS radial misfit.
[[nodiscard]] HuginLens fitHuginLens(const lens::Lens& l, int w, int h);

/// A Hugin project of the stitch: the equirectangular output, every image with yaw, pitch,
/// roll, image 0 with the lens (fitHuginLens, d and e the principal point's shift) and every
/// other image's lens and photometric response linked to it (as pto_gen links the images of
/// one lens), and the control points.
[[nodiscard]] std::string ptoProject(const StitchResult& r, const std::filesystem::path& dir);
[[nodiscard]] Expected<void> writePto(const std::filesystem::path& path, const StitchResult& r,
                                      const std::filesystem::path& dir);

/// Angle (degrees) between two rotations.
[[nodiscard]] double rotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

}  // namespace relcam::calib
