// The stitcher's registration: predicted rotations, features matched between predicted
// overlaps, RANSAC on relative rotations, re-initialisation of shots the model gets wrong, the
// rig-aware bundle adjustment and the per-shot/per-pair report (stitch.h, docs/stitch.md).
#include "relcam/calib/stitch.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "median.h"
#include "relcam/common/sphere.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/kinematics.h"
#include "sift_features.h"
#include "solver_options.h"
#include "stitch_internal.h"

namespace relcam::calib {
namespace {

namespace fs = std::filesystem;
using SteadyClock = std::chrono::steady_clock;

double since(SteadyClock::time_point t0) {
  return std::chrono::duration<double>(SteadyClock::now() - t0).count();
}

/// R with b_k ~ R a_k (least squares, proper rotation).
Eigen::Matrix3d kabsch(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                       const std::vector<std::size_t>& idx) {
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (std::size_t i : idx) h += a[i] * b[i].transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) d(2, 2) = -1;
  return svd.matrixV() * d * svd.matrixU().transpose();
}

struct RansacResult {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  std::vector<std::size_t> inliers;
};

/// Relative rotation of a pair (rays of a -> rays of b) by RANSAC on two-ray samples.
RansacResult ransacRotation(const std::vector<Eigen::Vector3d>& ra,
                            const std::vector<Eigen::Vector3d>& rb, double threshold_rad,
                            std::uint64_t seed) {
  RansacResult best;
  const std::size_t n = ra.size();
  if (n < 2) return best;
  const double cos_thr = std::cos(threshold_rad);
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  auto count = [&](const Eigen::Matrix3d& r, std::vector<std::size_t>* out) {
    std::size_t c = 0;
    for (std::size_t k = 0; k < n; ++k) {
      if ((r * ra[k]).dot(rb[k]) > cos_thr) {
        ++c;
        if (out) out->push_back(k);
      }
    }
    return c;
  };
  std::size_t best_count = 0;
  int iterations = 500;
  for (int it = 0; it < iterations; ++it) {
    const std::size_t i = pick(rng), j = pick(rng);
    if (i == j || ra[i].cross(ra[j]).norm() < 0.01) continue;
    const Eigen::Matrix3d r = kabsch(ra, rb, {i, j});
    const std::size_t c = count(r, nullptr);
    if (c > best_count) {
      best_count = c;
      best.r = r;
      const double frac = static_cast<double>(c) / static_cast<double>(n);
      const double need = std::log(1e-3) / std::log(std::max(1e-9, 1.0 - frac * frac));
      iterations = std::min(iterations, std::max(20, static_cast<int>(std::ceil(need))) + it);
    }
  }
  if (best_count < 2) return best;
  for (int refine = 0; refine < 3; ++refine) {
    std::vector<std::size_t> in;
    count(best.r, &in);
    if (in.size() < 2) break;
    best.inliers = in;
    best.r = kabsch(ra, rb, in);
  }
  best.inliers.clear();
  count(best.r, &best.inliers);
  return best;
}

/// Reprojection of a track point (unit bearing x, inverse distance w in 1/m) in a shot whose
/// rotation is Exp(delta) R_pred, seen from centre c (metres).
template <template <class> class LensT>
struct StitchCost {
  Eigen::Matrix3d rt;  ///< R_pred^T
  Eigen::Vector3d c_m;
  Eigen::Vector2d px;
  double max_theta = std::numbers::pi;

  template <class T>
  bool operator()(const T* delta, const T* point, const T* lens, T* res) const {
    T q[3];
    for (int i = 0; i < 3; ++i) q[i] = point[i] - point[3] * T(c_m[i]);
    const T nd[3] = {-delta[0], -delta[1], -delta[2]};
    T qr[3];
    ceres::AngleAxisRotatePoint(nd, q, qr);
    lens::Vec3T<T> p;
    for (int k = 0; k < 3; ++k)
      p[k] = T(rt(k, 0)) * qr[0] + T(rt(k, 1)) * qr[1] + T(rt(k, 2)) * qr[2];
    auto l = LensT<T>::fromArray(lens);
    if constexpr (std::is_same_v<LensT<T>, lens::Fisheye<T>>) l.max_theta = max_theta;
    const auto pr = l.project(p);
    if (!pr) return false;
    res[0] = pr->x() - T(px.x());
    res[1] = pr->y() - T(px.y());
    return true;
  }
};

/// The prior of a shot's correction about `centre` (the prediction, 0, or for a shot whose
/// pairs contradicted the prediction its re-initialised rotation).
struct RotationPrior {
  double inv_sigma = 1;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  template <class T>
  bool operator()(const T* d, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = (d[i] - T(centre[i])) * T(inv_sigma);
    return true;
  }
};

struct DepthPrior {
  double inv_sigma = 0.1;
  template <class T>
  bool operator()(const T* p, T* r) const {
    r[0] = p[3] * T(inv_sigma);
    return true;
  }
};

Eigen::Matrix3d expRot(const Eigen::Vector3d& d) {
  const double a = d.norm();
  if (a < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, d / a).toRotationMatrix();
}

Eigen::Vector3d logRot(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

struct Obs {
  std::size_t shot = 0, track = 0;
  Eigen::Vector2d px;
  Eigen::Vector3d ray;  ///< camera-frame ray of the keypoint
  double sigma = 1;     ///< relative localisation error (the keypoint's scale)
  bool active = true;
  double residual = 0;  ///< length, px (last evaluation)
  double parallax = 0;  ///< px
};

struct PairWork {
  std::size_t a = 0, b = 0;
  double overlap = 0;
  std::size_t candidates = 0;
  Eigen::Matrix3d r_ab = Eigen::Matrix3d::Identity();        ///< measured, rays of a -> rays of b
  std::vector<std::pair<std::size_t, std::size_t>> matches;  ///< inlier keypoint indices
  bool measured = false;
};

std::string angleText(double deg) { return fmt::format("{:.3f} deg", deg); }

/// A pair's match as a candidate control point for the .pto: its score is the sum of its two
/// observations' residuals (px), an estimate of how far apart the true directions of its two
/// pixels are, since the solved rotations are good to a tenth of a pixel.
struct CpCandidate {
  double score = 0;
  Eigen::Vector2d pa, pb;
};

/// The control points a pair writes to the .pto. Hugin weights every control point alike, where
/// the bundle adjustment weights each observation by its keypoint's scale: a coarse keypoint
/// that the solve keeps (its residual is within its own sigma) can be 2-10 px off, and Hugin
/// would fit to it. So: none scored above kMaxScorePx (unless fewer than kMin are below it: then
/// the best kMin), and at most kMax spread over the first image as cpfind's sieve does (the best
/// in each of kCols x kRows cells, the cells' best first), then the best of the rest.
std::vector<CpCandidate> pickControlPoints(std::vector<CpCandidate> c, int width, int height) {
  constexpr std::size_t kMax = 40, kMin = 8;
  constexpr int kCols = 8, kRows = 5;
  constexpr double kMaxScorePx = 1.5;
  std::erase_if(c, [](const CpCandidate& x) { return !std::isfinite(x.score); });
  std::stable_sort(c.begin(), c.end(),
                   [](const CpCandidate& a, const CpCandidate& b) { return a.score < b.score; });
  // Above the cut only where a pair would otherwise write fewer than kMin: a pair left
  // without control points is not connected in Hugin.
  std::size_t good = 0;
  while (good < c.size() && c[good].score <= kMaxScorePx) ++good;
  c.resize(std::min(c.size(), std::max(good, kMin)));
  std::vector<CpCandidate> out, rest;
  std::vector<char> taken(kCols * kRows, 0);
  for (const CpCandidate& x : c) {
    const int cx =
        std::clamp(static_cast<int>(x.pa.x() * kCols / std::max(1, width)), 0, kCols - 1);
    const int cy =
        std::clamp(static_cast<int>(x.pa.y() * kRows / std::max(1, height)), 0, kRows - 1);
    char& t = taken[static_cast<std::size_t>(cy * kCols + cx)];
    if (t || out.size() >= kMax) {
      rest.push_back(x);
    } else {
      t = 1;
      out.push_back(x);
    }
  }
  for (std::size_t k = 0; k < rest.size() && out.size() < kMax; ++k) out.push_back(rest[k]);
  return out;
}

/// Ends a bundle adjustment between iterations when a stop is asked for (SIGTERM).
class StopCallback final : public ceres::IterationCallback {
 public:
  explicit StopCallback(const std::function<bool()>& stop) : stop_(stop) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return stop_ && stop_() ? ceres::SOLVER_ABORT : ceres::SOLVER_CONTINUE;
  }

 private:
  const std::function<bool()>& stop_;
};

}  // namespace

double rotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::AngleAxisd aa(a.transpose() * b);
  return radToDeg(std::abs(aa.angle()));
}

int stitchWidth(const RigCalibration& cal, const StitchOptions& opt) {
  const double f_px =
      cal.lens.model == lens::Lens::Model::kFisheye ? cal.lens.fisheye.f : cal.lens.brown.fx;
  int width = opt.width;
  if (width <= 0) width = static_cast<int>(std::ceil(2.0 * std::numbers::pi * f_px));
  width = std::clamp(width, 64, std::max(64, opt.max_width));
  // The multiband pyramid halves the panorama bands + 1 times: its width is a multiple of that.
  const int align = 1 << (std::clamp(opt.bands, 0, 8) + 1);
  return std::max(align * 2, (width + align - 1) / align * align);
}

Expected<StitchResult> stitchCapture(const fs::path& dir, const RigCalibration& cal,
                                     const StitchOptions& opt) {
  const auto t_start = SteadyClock::now();
  auto say = [&](const std::string& s) {
    if (opt.progress) opt.progress(s);
  };
  auto stopped = [&] { return opt.should_stop && opt.should_stop(); };
  auto stopError = [](const char* where) {
    return fail(ErrorCode::kIo, fmt::format("stitch stopped {}", where), ECANCELED);
  };
  StitchResult res;
  auto t0 = SteadyClock::now();
  auto set = rig::readCaptureSet(dir, true);
  if (!set) return std::unexpected(set.error());
  // One stop's shots: the panorama of one place on the path.
  std::set<std::size_t> stops;
  for (const auto& s : set->shots) stops.insert(s.stop);
  if (opt.stop) {
    std::erase_if(set->shots, [&](const rig::ShotRecord& s) { return s.stop != *opt.stop; });
  } else if (stops.size() > 1) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{}: the shots are from {} dolly stops: stitch one stop at a time "
                            "(each is its own panorama)",
                            dir.string(), stops.size()));
  }
  if (set->shots.empty()) {
    return fail(ErrorCode::kInvalidArgument,
                opt.stop ? fmt::format("{}: no shots of stop {} to stitch", dir.string(), *opt.stop)
                         : fmt::format("{}: no shots to stitch", dir.string()));
  }
  // The plan's shots (of this stop) that the set lacks (a capture stopped early, a shot deleted).
  if (auto plan = rig::CapturePlan::fromJson(set->plan); plan) {
    std::set<std::size_t> have;
    for (const auto& s : set->shots) have.insert(s.index);
    for (const auto& p : plan->shots()) {
      if (opt.stop && p.stop != *opt.stop) continue;
      if (!have.count(p.index)) res.missing_plan_shots.push_back(p.index);
    }
  }
  const std::size_t n = set->shots.size();
  res.lens = cal.lens;
  res.image_width = cal.width;
  res.image_height = cal.height;
  std::vector<cv::Mat> images(n);
  std::vector<double> exposure(n, 1.0);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& rec = set->shots[i];
    const fs::path file = dir / rec.file;
    images[i] = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (images[i].empty()) {
      return fail(ErrorCode::kIo, fmt::format("{}: cannot decode the image", file.string()));
    }
    if (images[i].cols != cal.width || images[i].rows != cal.height) {
      return fail(
          ErrorCode::kInvalidArgument,
          fmt::format("{}: {} x {}, but the calibration is for {} x {} images", file.string(),
                      images[i].cols, images[i].rows, cal.width, cal.height));
    }
    StitchShot s;
    s.index = rec.index;
    s.file = rec.file;
    s.commanded = {rec.commanded.pan_deg, rec.commanded.tilt_deg};
    const rig::CameraPose pose =
        rig::cameraPose(cal.kinematics, rec.commanded.pan_deg, rec.commanded.tilt_deg);
    s.predicted = pose.camera_to_world;
    s.rotation = pose.camera_to_world;
    s.centre_mm = pose.centre_mm;
    res.shots.push_back(s);
    exposure[i] = rec.exposure.time_us * rec.exposure.gain;
  }
  {
    const double m = detail::median(exposure);
    const double ref = m > 0 ? m : 1.0;
    for (double& v : exposure) v = v > 0 ? v / ref : 1.0;
  }
  res.timings.load_s = since(t0);
  say(fmt::format("stitch: {} shots of {} x {} read in {:.2f} s", n, cal.width, cal.height,
                  res.timings.load_s));
  if (stopped()) return stopError("after reading the shots");

  // ---- Features ----
  t0 = SteadyClock::now();
  cv::setNumThreads(std::max(1, opt.threads));
  std::vector<std::vector<Eigen::Vector2d>> kp(n);
  std::vector<std::vector<Eigen::Vector3d>> rays(n);
  std::vector<std::vector<double>> sizes(n);  ///< keypoint diameters, px
  std::vector<cv::Mat> desc(n);
  // One shot per task (OpenCV runs the nested parallel loops inside SIFT serially): the whole
  // per-shot work, grey conversion and Gaussian pyramid included, spreads over the threads. In
  // batches of 4 shots a thread, with a stop polled between them on this thread, so that a
  // SIGTERM waits for one batch (4 shots' SIFT a thread), not for every shot's features.
  const std::size_t batch = 4 * static_cast<std::size_t>(std::max(1, opt.threads));
  for (std::size_t b0 = 0; b0 < n; b0 += batch) {
    if (b0 > 0 && stopped()) return stopError("in the features");
    const std::size_t b1 = std::min(n, b0 + batch);
    cv::parallel_for_(
        cv::Range(static_cast<int>(b0), static_cast<int>(b1)),
        [&](const cv::Range& range) {
          auto sift = cv::SIFT::create(opt.max_features, 3, opt.sift_contrast);
          for (int si = range.start; si < range.end; ++si) {
            const auto i = static_cast<std::size_t>(si);
            cv::Mat gray;
            cv::cvtColor(images[i], gray, cv::COLOR_BGR2GRAY);
            // Positions in relcam's convention, SIFT's 1/4 px bias corrected (sift_features.h).
            const detail::SiftKeypoints k = detail::detectSift(*sift, gray);
            std::vector<int> keep;
            for (std::size_t j = 0; j < k.px.size(); ++j) {
              const auto ray = cal.lens.unproject(k.px[j]);
              if (!ray) continue;
              kp[i].push_back(k.px[j]);
              rays[i].push_back(*ray);
              sizes[i].push_back(k.size[j]);
              keep.push_back(static_cast<int>(j));
            }
            if (!keep.empty()) {
              desc[i] =
                  cv::Mat(static_cast<int>(keep.size()), k.descriptors.cols, k.descriptors.type());
              for (std::size_t j = 0; j < keep.size(); ++j)
                k.descriptors.row(keep[j]).copyTo(desc[i].row(static_cast<int>(j)));
            }
          }
        },
        static_cast<double>(b1 - b0));
  }
  for (std::size_t i = 0; i < n; ++i) res.shots[i].keypoints = kp[i].size();
  res.timings.features_s = since(t0);
  std::size_t total_kp = 0;
  for (const auto& k : kp) total_kp += k.size();
  say(fmt::format("stitch: {} SIFT keypoints in {:.2f} s", total_kp, res.timings.features_s));
  if (stopped()) return stopError("after the features");

  // ---- Matching between predicted overlaps ----
  t0 = SteadyClock::now();
  const double theta_max = detail::thetaMax(cal.lens, cal.width, cal.height);
  res.theta_max_rad = theta_max;
  const double f_px =
      cal.lens.model == lens::Lens::Model::kFisheye ? cal.lens.fisheye.f : cal.lens.brown.fx;
  // Predicted overlap: the fraction of a grid of a's pixels that lands inside b.
  auto inside = [&](const Eigen::Vector3d& cam, double margin_px) {
    const auto p = cal.lens.project(cam);
    return p && p->x() >= -margin_px && p->y() >= -margin_px && p->x() <= cal.width + margin_px &&
           p->y() <= cal.height + margin_px;
  };
  std::vector<Eigen::Vector3d> grid;
  for (int gy = 0; gy < 9; ++gy) {
    for (int gx = 0; gx < 12; ++gx) {
      const auto r = cal.lens.unproject(
          Eigen::Vector2d((gx + 0.5) * cal.width / 12.0, (gy + 0.5) * cal.height / 9.0));
      if (r) grid.push_back(*r);
    }
  }
  const double margin_px = f_px * degToRad(opt.match_margin_deg);
  std::vector<PairWork> pairs;
  cv::BFMatcher matcher(cv::NORM_L2);
  const double thr = opt.ransac_px / f_px;
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = a + 1; b < n; ++b) {
      const Eigen::Matrix3d& ra = res.shots[a].predicted;
      const Eigen::Matrix3d& rb = res.shots[b].predicted;
      if (angleBetween(ra.col(0), rb.col(0)) > 2.0 * theta_max + degToRad(opt.match_margin_deg)) {
        continue;
      }
      const Eigen::Matrix3d ab = rb.transpose() * ra;  // rays of a -> rays of b (predicted)
      std::size_t in = 0;
      for (const auto& g : grid) in += inside(ab * g, 0) ? 1 : 0;
      const double overlap =
          grid.empty() ? 0.0 : static_cast<double>(in) / static_cast<double>(grid.size());
      if (overlap < opt.min_overlap) continue;
      PairWork pw;
      pw.a = a;
      pw.b = b;
      pw.overlap = overlap;
      // Keypoints in the predicted overlap (with a margin for wrong predictions).
      std::vector<int> ia, ib;
      for (std::size_t k = 0; k < rays[a].size(); ++k) {
        if (inside(ab * rays[a][k], margin_px)) ia.push_back(static_cast<int>(k));
      }
      for (std::size_t k = 0; k < rays[b].size(); ++k) {
        if (inside(ab.transpose() * rays[b][k], margin_px)) ib.push_back(static_cast<int>(k));
      }
      if (ia.size() >= 2 && ib.size() >= 2) {
        cv::Mat da(static_cast<int>(ia.size()), desc[a].cols, desc[a].type());
        cv::Mat db(static_cast<int>(ib.size()), desc[b].cols, desc[b].type());
        for (std::size_t k = 0; k < ia.size(); ++k)
          desc[a].row(ia[k]).copyTo(da.row(static_cast<int>(k)));
        for (std::size_t k = 0; k < ib.size(); ++k)
          desc[b].row(ib[k]).copyTo(db.row(static_cast<int>(k)));
        std::vector<std::vector<cv::DMatch>> knn;
        matcher.knnMatch(da, db, knn, 2);
        std::vector<std::pair<std::size_t, std::size_t>> cand;
        std::vector<Eigen::Vector3d> va, vb;
        for (const auto& m : knn) {
          if (m.size() < 2 || !(m[0].distance < opt.ratio * m[1].distance)) continue;
          const auto ka = static_cast<std::size_t>(ia[static_cast<std::size_t>(m[0].queryIdx)]);
          const auto kb = static_cast<std::size_t>(ib[static_cast<std::size_t>(m[0].trainIdx)]);
          cand.emplace_back(ka, kb);
          va.push_back(rays[a][ka]);
          vb.push_back(rays[b][kb]);
        }
        pw.candidates = cand.size();
        if (cand.size() >= opt.min_pair_inliers) {
          const RansacResult rr = ransacRotation(va, vb, thr, 0x5eed + a * 7919 + b);
          if (rr.inliers.size() >= opt.min_pair_inliers) {
            pw.measured = true;
            pw.r_ab = rr.r;
            for (std::size_t k : rr.inliers) pw.matches.push_back(cand[k]);
          }
        }
      }
      pairs.push_back(std::move(pw));
    }
  }
  res.timings.matching_s = since(t0);
  {
    std::size_t measured = 0, matches = 0;
    for (const auto& p : pairs) {
      measured += p.measured ? 1 : 0;
      matches += p.matches.size();
    }
    say(fmt::format("stitch: {} predicted overlaps, {} matched ({} inlier matches) in {:.2f} s",
                    pairs.size(), measured, matches, res.timings.matching_s));
  }
  if (stopped()) return stopError("after the matching");

  // ---- Re-initialise shots whose pairs disagree with the prediction ----
  std::vector<Eigen::Matrix3d> init(n);
  for (std::size_t i = 0; i < n; ++i) init[i] = res.shots[i].predicted;
  auto discrepancy = [&](std::size_t i) {
    std::vector<double> d;
    for (const auto& p : pairs) {
      if (!p.measured || (p.a != i && p.b != i)) continue;
      d.push_back(rotationAngleDeg(p.r_ab, init[p.b].transpose() * init[p.a]));
    }
    return detail::median(std::move(d));  // 0 for none
  };
  for (std::size_t round = 0; round < n; ++round) {
    std::vector<double> disc(n);
    for (std::size_t i = 0; i < n; ++i) disc[i] = discrepancy(i);
    std::size_t worst = n;
    double worst_d = opt.reinit_deg;
    for (std::size_t i = 0; i < n; ++i) {
      if (!res.shots[i].reinitialised && disc[i] > worst_d) {
        worst_d = disc[i];
        worst = i;
      }
    }
    if (worst == n) break;
    const PairWork* best = nullptr;
    bool best_good = false;
    for (const auto& p : pairs) {
      if (!p.measured || (p.a != worst && p.b != worst)) continue;
      const std::size_t j = p.a == worst ? p.b : p.a;
      const bool good = disc[j] <= opt.reinit_deg;
      if (!best || (good && !best_good) ||
          (good == best_good && p.matches.size() > best->matches.size())) {
        best = &p;
        best_good = good;
      }
    }
    if (!best) break;
    init[worst] = best->a == worst ? Eigen::Matrix3d(init[best->b] * best->r_ab)
                                   : Eigen::Matrix3d(init[best->a] * best->r_ab.transpose());
    res.shots[worst].reinitialised = true;
    say(
        fmt::format("stitch: shot {} disagrees with the rig model by {}: re-initialised from "
                    "shot {}",
                    res.shots[worst].index, angleText(worst_d),
                    res.shots[best->a == worst ? best->b : best->a].index));
  }

  // ---- Tracks ----
  std::vector<std::size_t> offset(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) offset[i + 1] = offset[i] + kp[i].size();
  detail::UnionFind uf(offset[n]);
  for (const auto& p : pairs) {
    for (const auto& [ka, kb] : p.matches) uf.join(offset[p.a] + ka, offset[p.b] + kb);
  }
  std::map<std::size_t, std::vector<std::pair<std::size_t, std::size_t>>> groups;
  std::vector<char> matched(offset[n], 0);
  for (const auto& p : pairs) {
    for (const auto& [ka, kb] : p.matches) {
      matched[offset[p.a] + ka] = 1;
      matched[offset[p.b] + kb] = 1;
    }
  }
  for (std::size_t s = 0; s < n; ++s) {
    for (std::size_t k = 0; k < kp[s].size(); ++k) {
      if (matched[offset[s] + k]) groups[uf.find(offset[s] + k)].emplace_back(s, k);
    }
  }
  std::vector<Obs> obs;
  std::vector<long> obs_of_key(offset[n], -1);
  std::size_t tracks = 0;
  for (const auto& [root, members] : groups) {
    if (members.size() < 2) continue;
    std::vector<std::size_t> shots;
    for (const auto& m : members) shots.push_back(m.first);
    std::sort(shots.begin(), shots.end());
    if (std::adjacent_find(shots.begin(), shots.end()) != shots.end()) continue;
    for (const auto& [s, k] : members) {
      obs_of_key[offset[s] + k] = static_cast<long>(obs.size());
      obs.push_back({s, tracks, kp[s][k], rays[s][k], sizes[s][k], true, 0, 0});
    }
    ++tracks;
  }
  res.tracks = tracks;
  {
    // SIFT localises a keypoint to a fraction of its scale: weight by the inverse (relative to
    // the median size, at least 1; sift_features.h).
    std::vector<double> sz;
    sz.reserve(obs.size());
    for (const auto& o : obs) sz.push_back(o.sigma);
    const std::vector<double> sigma = detail::scaleSigmas(sz);
    for (std::size_t k = 0; k < obs.size(); ++k)
      obs[k].sigma = opt.scale_weighting ? sigma[k] : 1.0;
  }

  // ---- Bundle adjustment ----
  t0 = SteadyClock::now();
  std::vector<std::array<double, 3>> delta(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = logRot(init[i] * res.shots[i].predicted.transpose());
    delta[i] = {d.x(), d.y(), d.z()};
  }
  std::vector<Eigen::Vector3d> prior_centre(n, Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < n; ++i) {
    if (res.shots[i].reinitialised) prior_centre[i] = {delta[i][0], delta[i][1], delta[i][2]};
  }
  std::vector<std::array<double, 4>> points(tracks);
  {
    std::vector<Eigen::Vector3d> sum(tracks, Eigen::Vector3d::Zero());
    for (const auto& o : obs) sum[o.track] += init[o.shot] * o.ray;
    for (std::size_t t = 0; t < tracks; ++t) {
      const Eigen::Vector3d x = sum[t].normalized();
      points[t] = {x.x(), x.y(), x.z(), 0.0};
    }
  }
  std::array<double, kMaxLensParams> lens_p = lensToArray(cal.lens);
  const bool fisheye = cal.lens.model == lens::Lens::Model::kFisheye;
  const int n_lens = fisheye ? lens::Fisheye<double>::kParams : lens::BrownConrady<double>::kParams;
  std::vector<Eigen::Vector3d> centre_m(n);
  for (std::size_t i = 0; i < n; ++i) centre_m[i] = res.shots[i].centre_mm / 1000.0;

  auto makeCost = [&](const Obs& o) -> ceres::CostFunction* {
    if (fisheye) {
      auto* f = new StitchCost<lens::Fisheye>{res.shots[o.shot].predicted.transpose(),
                                              centre_m[o.shot], o.px, cal.lens.fisheye.max_theta};
      return new ceres::AutoDiffCostFunction<StitchCost<lens::Fisheye>, 2, 3, 4,
                                             lens::Fisheye<double>::kParams>(f);
    }
    auto* f = new StitchCost<lens::BrownConrady>{res.shots[o.shot].predicted.transpose(),
                                                 centre_m[o.shot], o.px, std::numbers::pi};
    return new ceres::AutoDiffCostFunction<StitchCost<lens::BrownConrady>, 2, 3, 4,
                                           lens::BrownConrady<double>::kParams>(f);
  };
  auto evaluate = [&](const Obs& o, bool at_origin) -> std::optional<Eigen::Vector2d> {
    const Eigen::Matrix3d r =
        expRot(Eigen::Vector3d(delta[o.shot][0], delta[o.shot][1], delta[o.shot][2])) *
        res.shots[o.shot].predicted;
    const auto& x = points[o.track];
    const double w = at_origin ? 0.0 : x[3];
    const Eigen::Vector3d q = Eigen::Vector3d(x[0], x[1], x[2]) - w * centre_m[o.shot];
    lens::Lens l = cal.lens;
    lensFromArray(l, lens_p.data());
    return l.project(r.transpose() * q);
  };
  std::vector<std::size_t> shot_obs(n, 0);
  // false: a stop ended it (should_stop)
  auto solve = [&](double loss_px, bool depth) -> bool {
    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::TAKE_OWNERSHIP;
    ceres::Problem pr(po);
    std::vector<char> track_used(tracks, 0);
    std::fill(shot_obs.begin(), shot_obs.end(), 0);
    for (const auto& o : obs) {
      if (!o.active) continue;
      pr.AddResidualBlock(makeCost(o),
                          new ceres::ScaledLoss(new ceres::HuberLoss(loss_px * o.sigma),
                                                1.0 / (o.sigma * o.sigma), ceres::TAKE_OWNERSHIP),
                          delta[o.shot].data(), points[o.track].data(), lens_p.data());
      track_used[o.track] = 1;
      ++shot_obs[o.shot];
    }
    if (pr.NumResidualBlocks() == 0) return true;
    const double inv_sigma = 1.0 / degToRad(opt.prior_sigma_deg);
    for (std::size_t i = 0; i < n; ++i) {
      if (shot_obs[i] == 0) continue;
      pr.AddResidualBlock(new ceres::AutoDiffCostFunction<RotationPrior, 3, 3>(
                              new RotationPrior{inv_sigma, prior_centre[i]}),
                          new ceres::HuberLoss(3.0), delta[i].data());
    }
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (std::size_t t = 0; t < tracks; ++t) {
      if (!track_used[t]) continue;
      if (depth) {
        pr.SetManifold(
            points[t].data(),
            new ceres::ProductManifold<ceres::SphereManifold<3>, ceres::EuclideanManifold<1>>());
        pr.AddResidualBlock(new ceres::AutoDiffCostFunction<DepthPrior, 1, 4>(new DepthPrior{0.1}),
                            nullptr, points[t].data());
      } else {
        pr.SetManifold(points[t].data(),
                       new ceres::ProductManifold<ceres::SphereManifold<3>, ceres::SubsetManifold>(
                           ceres::SphereManifold<3>(), ceres::SubsetManifold(1, {0})));
      }
      ordering->AddElementToGroup(points[t].data(), 0);
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (shot_obs[i] > 0) ordering->AddElementToGroup(delta[i].data(), 1);
    }
    ordering->AddElementToGroup(lens_p.data(), 1);
    if (opt.refine_intrinsics) {
      // k3 (and the fisheye's k4) held, as in the rig calibration's default.
      std::vector<int> fixed = fisheye ? std::vector<int>{5, 6} : std::vector<int>{6};
      pr.SetManifold(lens_p.data(), new ceres::SubsetManifold(n_lens, fixed));
    } else {
      pr.SetParameterBlockConstant(lens_p.data());
    }
    ceres::Solver::Options so =
        detail::schurSolverOptions(opt.max_iterations, opt.deterministic ? 1 : opt.threads,
                                   {1e-10, 1e-12, 1e-14}, std::move(ordering));
    StopCallback stop_cb(opt.should_stop);
    if (opt.should_stop) so.callbacks.push_back(&stop_cb);
    ceres::Solver::Summary summary;
    ceres::Solve(so, &pr, &summary);
    if (summary.termination_type == ceres::USER_FAILURE && stopped()) return false;
    say(
        fmt::format("stitch: bundle adjustment (loss {:.1f} px{}): {} iterations ({}), cost "
                    "{:.6g} -> {:.6g} in {:.2f} s",
                    loss_px, depth ? ", depths free" : "", summary.iterations.size(),
                    ceres::TerminationTypeToString(summary.termination_type), summary.initial_cost,
                    summary.final_cost, summary.total_time_in_seconds));
    return true;
  };
  auto residuals = [&]() {
    std::vector<double> r;
    for (auto& o : obs) {
      const auto p = evaluate(o, false);
      o.residual = p ? (*p - o.px).norm() : 1e9;
      if (o.active) r.push_back(o.residual);
    }
    return r;
  };
  using detail::median;
  if (!obs.empty()) {
    const double wide = std::max(10.0 * opt.huber_px, 10.0);
    if (!solve(wide, false)) return stopError("in the bundle adjustment");
    if (opt.refine_depth && !solve(wide, true)) return stopError("in the bundle adjustment");
    const double sigma = median(residuals()) / 1.1774;
    const double cut = std::max(opt.outlier_px, 5.0 * sigma);
    for (auto& o : obs) {
      if (o.residual > cut) {
        o.active = false;
        ++res.outliers;
      }
    }
    if (!solve(opt.huber_px, opt.refine_depth)) return stopError("in the bundle adjustment");
  }
  res.timings.adjust_s = since(t0);
  lensFromArray(res.lens, lens_p.data());

  // ---- Report: shots, pairs, parallax ----
  const std::vector<double> final_res = residuals();
  res.observations = final_res.size();
  res.median_px = median(final_res);
  {
    double ss = 0;
    for (double r : final_res) ss += r * r;
    res.rms_px = final_res.empty() ? 0.0 : std::sqrt(ss / static_cast<double>(final_res.size()));
  }
  std::vector<double> par;
  double max_w = 0;
  std::vector<char> track_seen(tracks, 0);
  for (auto& o : obs) {
    if (!o.active) continue;
    const auto a = evaluate(o, false), b = evaluate(o, true);
    o.parallax = a && b ? (*a - *b).norm() : 0.0;
    par.push_back(o.parallax);
    if (!track_seen[o.track]) {
      track_seen[o.track] = 1;
      max_w = std::max(max_w, points[o.track][3]);
    }
  }
  res.parallax_median_px = median(par);
  res.parallax_max_px = par.empty() ? 0.0 : *std::max_element(par.begin(), par.end());
  // A track closer than 50 m counts as a near feature.
  res.nearest_feature_m = max_w > 0.02 ? 1.0 / max_w : 0.0;

  std::vector<double> shot_ss(n, 0.0);
  for (const auto& o : obs) {
    if (!o.active) continue;
    auto& s = res.shots[o.shot];
    ++s.observations;
    shot_ss[o.shot] += o.residual * o.residual;
    s.max_px = std::max(s.max_px, o.residual);
  }
  for (std::size_t i = 0; i < n; ++i) {
    StitchShot& s = res.shots[i];
    s.from_features = s.observations > 0;
    s.rotation =
        s.from_features
            ? Eigen::Matrix3d(expRot(Eigen::Vector3d(delta[i][0], delta[i][1], delta[i][2])) *
                              s.predicted)
            : s.predicted;
    s.correction_deg = rotationAngleDeg(s.rotation, s.predicted);
    s.rms_px = s.observations ? std::sqrt(shot_ss[i] / static_cast<double>(s.observations)) : 0.0;
  }
  for (const auto& p : pairs) {
    StitchPair sp;
    sp.a = p.a;
    sp.b = p.b;
    sp.predicted_overlap = p.overlap;
    sp.candidates = p.candidates;
    sp.inliers = p.matches.size();
    sp.model_deg = p.measured ? rotationAngleDeg(p.r_ab, res.shots[p.b].predicted.transpose() *
                                                             res.shots[p.a].predicted)
                              : 0.0;
    double ss = 0, pp = 0;
    std::vector<CpCandidate> cps;
    for (const auto& [ka, kb] : p.matches) {
      const long oa = obs_of_key[offset[p.a] + ka], ob = obs_of_key[offset[p.b] + kb];
      if (oa < 0 || ob < 0) continue;
      const Obs& x = obs[static_cast<std::size_t>(oa)];
      const Obs& y = obs[static_cast<std::size_t>(ob)];
      if (!x.active || !y.active || x.track != y.track) continue;
      for (const Obs* z : {&x, &y}) {
        ss += z->residual * z->residual;
        pp += z->parallax * z->parallax;
        sp.max_px = std::max(sp.max_px, z->residual);
        sp.residuals += 1;
      }
      cps.push_back({x.residual + y.residual, x.px, y.px});
    }
    for (const CpCandidate& c : pickControlPoints(cps, cal.width, cal.height)) {
      res.control_points.push_back({p.a, p.b, c.pa, c.pb});
    }
    if (sp.residuals > 0) {
      sp.rms_px = std::sqrt(ss / static_cast<double>(sp.residuals));
      sp.parallax_px = std::sqrt(pp / static_cast<double>(sp.residuals));
    }
    if (p.measured) {
      ++res.shots[p.a].pairs;
      ++res.shots[p.b].pairs;
    }
    sp.flagged = sp.rms_px > opt.flag_residual_px || sp.model_deg > opt.flag_correction_deg;
    res.pairs.push_back(sp);
  }

  // ---- Flags and diagnostics ----
  for (auto& s : res.shots) {
    if (s.keypoints < opt.min_keypoints) {
      s.flags.push_back(
          fmt::format("textureless: {} keypoints (fewer than {})", s.keypoints, opt.min_keypoints));
    }
    if (!s.from_features) {
      s.flags.push_back(
          "placed from the rig model's prediction alone: no feature matches with the shots it "
          "overlaps");
    }
    if (s.correction_deg > opt.flag_correction_deg) {
      s.flags.push_back(fmt::format(
          "rotation corrected by {} from the rig model's prediction (prior {} deg): wrong "
          "commanded angles, a slipped servo or a stale calibration",
          angleText(s.correction_deg), opt.prior_sigma_deg));
    }
    if (s.rms_px > opt.flag_residual_px) {
      s.flags.push_back(
          fmt::format("large residual: RMS {:.2f} px (max {:.2f} px)", s.rms_px, s.max_px));
    }
    for (const auto& f : s.flags) {
      res.diagnostics.push_back(fmt::format("shot {} ({}): {}", s.index, s.file, f));
    }
  }
  for (const auto& p : res.pairs) {
    if (p.flagged) {
      res.diagnostics.push_back(fmt::format(
          "pair {}-{}: relative rotation {} from the rig model, residual RMS {:.2f} px",
          res.shots[p.a].index, res.shots[p.b].index, angleText(p.model_deg), p.rms_px));
    }
  }
  if (!res.missing_plan_shots.empty()) {
    std::string list;
    for (std::size_t k : res.missing_plan_shots)
      list += (list.empty() ? "" : ", ") + std::to_string(k);
    res.diagnostics.push_back(fmt::format("the capture lacks {} of the plan's shots: {}",
                                          res.missing_plan_shots.size(), list));
  }
  say(fmt::format(
      "stitch: {} tracks, {} observations ({} outliers), RMS {:.3f} px, median {:.3f} px; "
      "parallax median {:.3f} px, max {:.2f} px; adjusted in {:.2f} s",
      res.tracks, res.observations, res.outliers, res.rms_px, res.median_px, res.parallax_median_px,
      res.parallax_max_px, res.timings.adjust_s));
  if (stopped()) return stopError("after the bundle adjustment");

  // ---- Photometry and blending ----
  std::vector<detail::PlacedShot> placed(n);
  for (std::size_t i = 0; i < n; ++i) placed[i] = {&images[i], res.shots[i].rotation, exposure[i]};
  t0 = SteadyClock::now();
  const detail::Photometry photo = detail::fitPhotometry(placed, res.lens, cal.width, cal.height,
                                                         theta_max, opt.exposure, opt.vignetting);
  res.timings.photometric_s = since(t0);
  for (std::size_t i = 0; i < n; ++i) res.shots[i].gain = photo.gain[i];
  res.vignetting = photo.b;
  say(fmt::format(
      "stitch: photometry from {} samples (RMS {:.4f} in log), vignetting at the "
      "corner {:.3f}, in {:.2f} s",
      photo.samples, photo.rms_log, std::exp(photo.b[0] + photo.b[1] + photo.b[2] + photo.b[3]),
      res.timings.photometric_s));
  if (stopped()) return stopError("after the photometry");
  if (opt.blend) {
    t0 = SteadyClock::now();
    const int width = stitchWidth(cal, opt);
    detail::BlendOutput bo = detail::blendPanorama(placed, res.lens, cal.width, cal.height, photo,
                                                   theta_max, width, opt.bands, opt.threads);
    res.panorama = std::move(bo.panorama);
    res.coverage = bo.coverage;
    for (auto& h : bo.holes) res.diagnostics.push_back(h);
    res.timings.blend_s = since(t0);
    say(fmt::format("stitch: {} x {} panorama, coverage {:.3f} %, blended in {:.2f} s",
                    res.panorama.width, res.panorama.height, 100.0 * res.coverage,
                    res.timings.blend_s));
  }
  res.timings.total_s = since(t_start);
  return res;
}

}  // namespace relcam::calib
