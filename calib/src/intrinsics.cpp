#include "relcam/calib/intrinsics.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "charuco.h"
#include "median.h"
#include "relcam/common/atomic_file.h"
#include "solver_options.h"

namespace relcam::calib {
namespace {

using Model = lens::Lens::Model;

/// relcam camera frame (x forward, y left, z up) from OpenCV's (x right, y down, z forward).
Eigen::Matrix3d cvToRelcam() {
  Eigen::Matrix3d c;
  c << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  return c;
}

using detail::asMat;

/// One corner's reprojection: the board point through the view's pose (angle-axis and
/// translation in OpenCV's camera frame, mm) and the lens, minus the detected pixel.
template <template <class> class LensT>
struct BoardCornerCost {
  Eigen::Vector3d point;
  Eigen::Vector2d pixel;
  template <class T>
  bool operator()(const T* lens, const T* pose, T* residual) const {
    const T p[3] = {T(point.x()), T(point.y()), T(point.z())};
    T q[3];
    ceres::AngleAxisRotatePoint(pose, p, q);
    const lens::Vec3T<T> cam(q[2] + pose[5], -(q[0] + pose[3]), -(q[1] + pose[4]));
    const auto px = LensT<T>::fromArray(lens).project(cam);
    if (!px) return false;
    residual[0] = px->x() - T(pixel.x());
    residual[1] = px->y() - T(pixel.y());
    return true;
  }
};

struct Start {
  lens::Lens lens;
  std::vector<std::array<double, 6>> poses;  ///< angle-axis, t (OpenCV camera frame, mm)
};

/// Board-frame point of a view's k-th corner (its id, or k where the view has every corner).
Eigen::Vector3d boardPoint(const BoardSpec& b, const BoardView& v, std::size_t k) {
  const int id = v.ids.empty() ? static_cast<int>(k) : v.ids[k];
  return b.corner(id % b.cols, id / b.cols);
}

std::vector<std::vector<cv::Point3f>> objectPoints(const BoardSpec& b,
                                                   const std::vector<BoardView>& views) {
  std::vector<std::vector<cv::Point3f>> out;
  for (const auto& v : views) {
    std::vector<cv::Point3f> one;
    for (std::size_t k = 0; k < v.corners.size(); ++k) {
      const Eigen::Vector3d c = boardPoint(b, v, k);
      one.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()), 0.f);
    }
    out.push_back(std::move(one));
  }
  return out;
}

std::vector<std::vector<cv::Point2f>> imagePoints(const std::vector<BoardView>& views) {
  std::vector<std::vector<cv::Point2f>> out;
  for (const auto& v : views) {
    std::vector<cv::Point2f> pts;
    for (const auto& c : v.corners) {
      pts.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    }
    out.push_back(std::move(pts));
  }
  return out;
}

/// Poses by planar PnP on the corners' normalised coordinates through `l` (corners the lens
/// cannot unproject in front of the camera are left out).
bool posesFromLens(const lens::Lens& l, const BoardSpec& board, const std::vector<BoardView>& views,
                   std::vector<std::array<double, 6>>& poses) {
  poses.clear();
  for (const auto& v : views) {
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> n;
    for (std::size_t k = 0; k < v.corners.size(); ++k) {
      const auto ray = l.unproject(v.corners[k]);
      if (!ray || !((*ray).x() > 1e-3)) continue;
      n.emplace_back(static_cast<float>(-ray->y() / ray->x()),
                     static_cast<float>(-ray->z() / ray->x()));
      const Eigen::Vector3d c = boardPoint(board, v, k);
      o.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()), 0.f);
    }
    if (n.size() < 6) return false;
    cv::Mat rvec, tvec;
    try {
      if (!cv::solvePnP(o, n, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvec, tvec, false,
                        cv::SOLVEPNP_IPPE)) {
        return false;
      }
    } catch (const cv::Exception&) {
      return false;
    }
    poses.push_back({rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2), tvec.at<double>(0),
                     tvec.at<double>(1), tvec.at<double>(2)});
  }
  return true;
}

Expected<Start> startPinhole(int width, int height, const BoardSpec& board,
                             const std::vector<BoardView>& views, const std::vector<bool>& free) {
  int flags = 0;
  if (!free[6]) flags |= cv::CALIB_FIX_K3;
  if (!free[5]) flags |= cv::CALIB_FIX_K2;
  if (!free[4]) flags |= cv::CALIB_FIX_K1;
  if (!free[7] && !free[8]) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  cv::Mat k, d;
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    cv::calibrateCamera(objectPoints(board, views), imagePoints(views), cv::Size(width, height), k,
                        d, rvecs, tvecs, flags);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("the closed-form start failed (OpenCV: {}); the views may be "
                            "degenerate (all parallel, or too few corners)",
                            e.what()));
  }
  Start s;
  s.lens.model = Model::kBrownConrady;
  auto& b = s.lens.brown;
  b.fx = k.at<double>(0, 0), b.fy = k.at<double>(1, 1);
  b.cx = k.at<double>(0, 2), b.cy = k.at<double>(1, 2);
  b.k1 = d.at<double>(0), b.k2 = d.at<double>(1), b.p1 = d.at<double>(2), b.p2 = d.at<double>(3);
  b.k3 = d.total() > 4 ? d.at<double>(4) : 0.0;
  for (std::size_t v = 0; v < views.size(); ++v) {
    s.poses.push_back({rvecs[v].at<double>(0), rvecs[v].at<double>(1), rvecs[v].at<double>(2),
                       tvecs[v].at<double>(0), tvecs[v].at<double>(1), tvecs[v].at<double>(2)});
  }
  return s;
}

Expected<Start> startFisheye(int width, int height, const BoardSpec& board,
                             const std::vector<BoardView>& views, const IntrinsicsOptions& opt,
                             const std::vector<bool>& free) {
  Start s;
  s.lens = lens::Lens::equidistant(width, height, opt.fisheye_fov_deg * std::numbers::pi / 180);
  // OpenCV's fisheye calibration (its own start and Gauss-Newton); it throws on views it
  // finds ill-conditioned, and then the nominal lens is the start.
  try {
    std::vector<std::vector<cv::Point3d>> obj;
    std::vector<std::vector<cv::Point2d>> img;
    for (const auto& view : objectPoints(board, views)) {
      obj.emplace_back(view.begin(), view.end());
    }
    for (const auto& view : imagePoints(views)) img.emplace_back(view.begin(), view.end());
    int flags = cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW;
    if (!free[5]) flags |= cv::fisheye::CALIB_FIX_K3;
    if (!free[6]) flags |= cv::fisheye::CALIB_FIX_K4;
    cv::Matx33d k;
    cv::Vec4d d;
    std::vector<cv::Vec3d> rvecs, tvecs;
    const double rms = cv::fisheye::calibrate(
        obj, img, cv::Size(width, height), k, d, rvecs, tvecs, flags,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-10));
    if (std::isfinite(rms) && rms < 5.0 && k(0, 0) > 0 && k(1, 1) > 0) {
      auto& f = s.lens.fisheye;
      f.f = 0.5 * (k(0, 0) + k(1, 1));
      f.cx = k(0, 2), f.cy = k(1, 2);
      f.k1 = d[0], f.k2 = d[1], f.k3 = d[2], f.k4 = d[3];
      for (std::size_t v = 0; v < views.size(); ++v) {
        s.poses.push_back(
            {rvecs[v][0], rvecs[v][1], rvecs[v][2], tvecs[v][0], tvecs[v][1], tvecs[v][2]});
      }
      return s;
    }
  } catch (const cv::Exception&) {
  }
  if (opt.progress) {
    opt.progress(
        fmt::format("OpenCV's fisheye start did not converge; starting from an "
                    "equidistant lens of {} deg",
                    opt.fisheye_fov_deg));
  }
  if (!posesFromLens(s.lens, board, views, s.poses)) {
    return fail(ErrorCode::kInvalidArgument,
                "the fisheye start failed: give the lens' field of view (--fov-deg)");
  }
  return s;
}

/// Mean of the residual norms per view, the overall statistics.
struct Fit {
  std::vector<std::vector<double>> per_view;  ///< residual norm per corner
};

template <template <class> class LensT>
Fit residuals(const std::vector<BoardView>& views, const BoardSpec& board,
              const std::array<double, kMaxLensParams>& lensp,
              const std::vector<std::array<double, 6>>& poses) {
  Fit f;
  for (std::size_t v = 0; v < views.size(); ++v) {
    std::vector<double> r;
    for (std::size_t k = 0; k < views[v].corners.size(); ++k) {
      const BoardCornerCost<LensT> c{boardPoint(board, views[v], k), views[v].corners[k]};
      double res[2];
      r.push_back(c(lensp.data(), poses[v].data(), res) ? std::hypot(res[0], res[1])
                                                        : std::numeric_limits<double>::infinity());
    }
    f.per_view.push_back(std::move(r));
  }
  return f;
}

using detail::median;

struct Covariance {
  bool ok = false;
  std::array<double, kMaxLensParams> sd{};
  std::vector<bool> weak;
};

/// The lens block's marginal covariance: the Gauss-Newton normal matrix over the free lens
/// parameters and every pose, scaled to unit diagonal, inverted on its well-conditioned
/// eigenvectors; parameters that load on the near-null ones are reported undetermined.
Covariance lensCovariance(ceres::Problem& problem, double* lensp, const std::vector<int>& free_cols,
                          std::vector<std::array<double, 6>>& poses, int threads) {
  Covariance out;
  out.weak.assign(free_cols.size(), false);
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks.push_back(lensp);
  for (auto& p : poses) eo.parameter_blocks.push_back(p.data());
  eo.num_threads = std::max(1, threads);
  double cost = 0;
  ceres::CRSMatrix j;
  if (!problem.Evaluate(eo, &cost, nullptr, nullptr, &j)) return out;
  Eigen::MatrixXd jd = Eigen::MatrixXd::Zero(j.num_rows, j.num_cols);
  for (int r = 0; r < j.num_rows; ++r) {
    for (int k = j.rows[static_cast<std::size_t>(r)]; k < j.rows[static_cast<std::size_t>(r) + 1];
         ++k) {
      jd(r, j.cols[static_cast<std::size_t>(k)]) = j.values[static_cast<std::size_t>(k)];
    }
  }
  const Eigen::MatrixXd n = jd.transpose() * jd;
  const int nc = static_cast<int>(n.rows());
  const double dof = std::max(1, j.num_rows - nc);
  const double sigma2 = 2.0 * cost / dof;
  Eigen::VectorXd d(nc);
  for (int i = 0; i < nc; ++i) d[i] = n(i, i) > 0 ? 1.0 / std::sqrt(n(i, i)) : 0.0;
  const Eigen::MatrixXd sn = d.asDiagonal() * n * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(sn);
  const Eigen::VectorXd lam = es.eigenvalues();
  const double lmax = std::max(lam.maxCoeff(), 1e-300);
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(nc);
  const int nl = static_cast<int>(free_cols.size());
  for (int i = 0; i < nc; ++i) {
    if (lam[i] > 1e-10 * lmax) {
      inv[i] = 1.0 / lam[i];
    } else {
      for (int k = 0; k < nl; ++k) {
        if (std::abs(es.eigenvectors()(k, i)) > 0.2) out.weak[static_cast<std::size_t>(k)] = true;
      }
    }
  }
  const Eigen::MatrixXd cov = sigma2 * d.asDiagonal() * es.eigenvectors() * inv.asDiagonal() *
                              es.eigenvectors().transpose() * d.asDiagonal();
  for (int k = 0; k < nl; ++k) {
    if (d[k] == 0) out.weak[static_cast<std::size_t>(k)] = true;
    out.sd[static_cast<std::size_t>(free_cols[static_cast<std::size_t>(k)])] =
        out.weak[static_cast<std::size_t>(k)] ? std::numeric_limits<double>::infinity()
                                              : std::sqrt(std::max(0.0, cov(k, k)));
  }
  out.ok = true;
  return out;
}

template <template <class> class LensT>
Expected<IntrinsicsCalibration> solve(int width, int height, const BoardSpec& board,
                                      const std::vector<BoardView>& views,
                                      const IntrinsicsOptions& opt, const std::vector<bool>& free,
                                      Start start) {
  constexpr int kL = LensT<double>::kParams;
  const auto t0 = std::chrono::steady_clock::now();
  std::array<double, kMaxLensParams> lensp = lensToArray(start.lens);
  auto& poses = start.poses;
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (std::size_t v = 0; v < views.size(); ++v) {
    for (std::size_t k = 0; k < views[v].corners.size(); ++k) {
      auto* cost = new ceres::AutoDiffCostFunction<BoardCornerCost<LensT>, 2, kL, 6>(
          new BoardCornerCost<LensT>{boardPoint(board, views[v], k), views[v].corners[k]});
      problem.AddResidualBlock(cost, new ceres::HuberLoss(opt.huber_px), lensp.data(),
                               poses[v].data());
    }
  }
  std::vector<int> fixed, free_cols;
  for (int i = 0; i < kL; ++i) {
    (free[static_cast<std::size_t>(i)] ? free_cols : fixed).push_back(i);
  }
  if (free_cols.empty()) {
    problem.SetParameterBlockConstant(lensp.data());
  } else if (!fixed.empty()) {
    problem.SetManifold(lensp.data(), new ceres::SubsetManifold(kL, fixed));
  }
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (auto& p : poses) ordering->AddElementToGroup(p.data(), 0);
  ordering->AddElementToGroup(lensp.data(), 1);
  const ceres::Solver::Options so = detail::schurSolverOptions(
      opt.max_iterations, opt.threads, {1e-12, 1e-12, 1e-14}, std::move(ordering));
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (opt.progress) {
    std::size_t corners = 0;
    for (const auto& v : views) corners += v.corners.size();
    opt.progress(fmt::format("board fit: {} views, {} corners, {} iterations, {}", views.size(),
                             corners, summary.iterations.size(), summary.message));
  }
  if (!summary.IsSolutionUsable()) {
    return fail(ErrorCode::kInvalidArgument, "the board fit failed: " + summary.message);
  }
  IntrinsicsCalibration cal;
  cal.width = width;
  cal.height = height;
  cal.lens.model = start.lens.model;
  cal.lens.fisheye.max_theta = start.lens.fisheye.max_theta;
  lensFromArray(cal.lens, lensp.data());
  cal.lens_free = free;
  if (!free_cols.empty()) {
    const Covariance cv = lensCovariance(problem, lensp.data(), free_cols, poses, opt.threads);
    cal.covariance_ok = cv.ok;
    const auto names = lensParamNames(start.lens.model);
    const double f = lensp[0];
    const bool fisheye = start.lens.model == Model::kFisheye;
    for (std::size_t k = 0; k < free_cols.size(); ++k) {
      const int p = free_cols[k];
      const double sd = cv.sd[static_cast<std::size_t>(p)];
      cal.lens_std[static_cast<std::size_t>(p)] = sd;
      const int intrinsics = fisheye ? 3 : 4;
      const double bound = p < intrinsics ? 0.02 * f : (!fisheye && p >= 7 ? 0.01 : 0.1);
      if (cv.ok && !(sd <= bound))
        cal.unobservable.emplace_back(names[static_cast<std::size_t>(p)]);
    }
  }
  const Fit fit = residuals<LensT>(views, board, lensp, poses);
  std::vector<double> all;
  double sum2 = 0;
  for (std::size_t v = 0; v < views.size(); ++v) {
    ViewFit vf;
    vf.name = views[v].name;
    double s2 = 0;
    for (double r : fit.per_view[v]) {
      s2 += r * r;
      vf.max_px = std::max(vf.max_px, r);
      all.push_back(r);
    }
    sum2 += s2;
    vf.rms_px = std::sqrt(s2 / static_cast<double>(fit.per_view[v].size()));
    Eigen::Vector3d aa(poses[v][0], poses[v][1], poses[v][2]);
    const double angle = aa.norm();
    const Eigen::Matrix3d r_cv = angle > 0 ? Eigen::AngleAxisd(angle, aa / angle).toRotationMatrix()
                                           : Eigen::Matrix3d::Identity();
    vf.board_to_camera = cvToRelcam() * r_cv;
    vf.t_mm = cvToRelcam() * Eigen::Vector3d(poses[v][3], poses[v][4], poses[v][5]);
    const Eigen::Vector3d normal = vf.board_to_camera.col(2);
    vf.tilt_deg = std::acos(std::min(1.0, std::abs(normal.x()))) * 180 / std::numbers::pi;
    cal.views.push_back(std::move(vf));
  }
  cal.corners = all.size();
  cal.rms_px = std::sqrt(sum2 / static_cast<double>(all.size()));
  cal.median_px = median(all);
  cal.max_px = *std::max_element(all.begin(), all.end());

  // Coverage of an 8 x 6 grid of the image.
  std::array<bool, 48> cells{};
  for (const auto& v : views) {
    for (const auto& c : v.corners) {
      const int cx = std::clamp(static_cast<int>(c.x() * 8 / width), 0, 7);
      const int cy = std::clamp(static_cast<int>(c.y() * 6 / height), 0, 5);
      cells[static_cast<std::size_t>(cx + 8 * cy)] = true;
    }
  }
  cal.coverage = static_cast<double>(std::count(cells.begin(), cells.end(), true)) / 48.0;

  // Findings.
  if (cal.coverage < 0.6) {
    cal.diagnostics.push_back(fmt::format(
        "the corners reached only {:.0f} % of the image (an 8 x 6 grid of cells): the "
        "distortion near the edges is extrapolated there; add views with the board in the "
        "image's corners and along its edges",
        100 * cal.coverage));
  }
  double max_tilt = 0;
  for (const auto& v : cal.views) max_tilt = std::max(max_tilt, v.tilt_deg);
  if (max_tilt < 15) {
    cal.diagnostics.push_back(fmt::format(
        "every view has the board within {:.0f} deg of facing the camera: the focal length "
        "trades off against the board's distance; tilt the board 30-45 deg in some views",
        max_tilt));
  }
  if (cal.rms_px > 1.0) {
    cal.diagnostics.push_back(fmt::format(
        "RMS {:.2f} px over all corners: the lens model may not fit (try --model fisheye, or "
        "free k3)",
        cal.rms_px));
  }
  if (!cal.unobservable.empty()) {
    std::string names;
    for (const auto& n : cal.unobservable) names += (names.empty() ? "" : ", ") + n;
    cal.diagnostics.push_back("unobservable parameters (fix them or add views): " + names);
  }
  cal.solve_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return cal;
}

/// Views that fit far worse than the rest: RMS above 3 times the median view's and 0.5 px.
std::vector<std::size_t> badViews(const IntrinsicsCalibration& cal, double* typical) {
  std::vector<double> rms;
  for (const auto& v : cal.views) rms.push_back(v.rms_px);
  *typical = median(rms);
  std::vector<std::size_t> bad;
  for (std::size_t i = 0; i < cal.views.size(); ++i) {
    if (cal.views[i].rms_px > std::max(3 * *typical, 0.5)) bad.push_back(i);
  }
  return bad;
}

Expected<IntrinsicsCalibration> startAndSolve(int width, int height, const BoardSpec& board,
                                              const std::vector<BoardView>& views,
                                              const IntrinsicsOptions& opt,
                                              const std::vector<bool>& free) {
  if (opt.model == Model::kFisheye) {
    auto s = startFisheye(width, height, board, views, opt, free);
    if (!s) return std::unexpected(s.error());
    return solve<lens::Fisheye>(width, height, board, views, opt, free, std::move(*s));
  }
  auto s = startPinhole(width, height, board, views, free);
  if (!s) return std::unexpected(s.error());
  return solve<lens::BrownConrady>(width, height, board, views, opt, free, std::move(*s));
}

}  // namespace

Expected<GrayImage> readGray(const std::filesystem::path& path) {
  cv::Mat m;
  try {
    m = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: {}", path.string(), e.what()));
  }
  if (m.empty()) {
    return fail(std::filesystem::exists(path) ? ErrorCode::kCorrupt : ErrorCode::kIo,
                fmt::format("{}: not a readable image", path.string()));
  }
  GrayImage g;
  g.width = m.cols;
  g.height = m.rows;
  g.pixels.resize(static_cast<std::size_t>(m.cols) * static_cast<std::size_t>(m.rows));
  for (int y = 0; y < m.rows; ++y) {
    std::copy_n(m.ptr<std::uint8_t>(y), m.cols,
                g.pixels.begin() + static_cast<std::ptrdiff_t>(y) * m.cols);
  }
  return g;
}

Expected<void> writeGrayPng(const std::filesystem::path& path, const GrayImage& img) {
  std::vector<std::uint8_t> bytes;
  if (!cv::imencode(".png", asMat(img), bytes)) {
    return fail(ErrorCode::kIo, path.string() + ": PNG encoding failed");
  }
  return writeFileAtomic(path, std::string(bytes.begin(), bytes.end()));
}

std::optional<std::vector<Eigen::Vector2d>> detectChessboard(const GrayImage& img,
                                                             const BoardSpec& board) {
  if (!detail::validGray(img) || board.cols < 2 || board.rows < 2) {
    return std::nullopt;
  }
  const cv::Mat m = asMat(img);
  const cv::Size size(board.cols, board.rows);
  std::vector<cv::Point2f> corners;
  bool found = false;
  try {
    found = cv::findChessboardCornersSB(
        m, size, corners,
        cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    if (!found) {
      found = cv::findChessboardCorners(
          m, size, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
      if (found) {
        cv::cornerSubPix(
            m, corners, cv::Size(5, 5), cv::Size(-1, -1),
            cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
      }
    }
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  if (!found || corners.size() != static_cast<std::size_t>(board.count())) return std::nullopt;
  // Refine on the saddle's gradient (cornerSubPix, on a float copy smoothed by a 1 px Gaussian)
  // in a window of a third of the smallest square seen: findChessboardCornersSB alone is off by
  // 0.1-0.65 px on sharp rendered boards, cornerSubPix on the raw 8-bit image by up to 0.19 px,
  // smoothed by up to 0.11 px (tests/calib/intrinsics_test.cpp).
  double side = 1e300;
  for (int j = 0; j < board.rows; ++j) {
    for (int i = 0; i < board.cols; ++i) {
      const auto& a = corners[static_cast<std::size_t>(i + board.cols * j)];
      if (i + 1 < board.cols)
        side =
            std::min(side, cv::norm(a - corners[static_cast<std::size_t>(i + 1 + board.cols * j)]));
      if (j + 1 < board.rows)
        side = std::min(side,
                        cv::norm(a - corners[static_cast<std::size_t>(i + board.cols * (j + 1))]));
    }
  }
  if (!detail::refineSaddles(detail::saddleImage(m), corners,
                             std::clamp(static_cast<int>(side / 3), 2, 15))) {
    return std::nullopt;
  }
  std::vector<Eigen::Vector2d> out;
  out.reserve(corners.size());
  for (const auto& c : corners) out.emplace_back(c.x + 0.5, c.y + 0.5);
  return out;
}

Expected<IntrinsicsCalibration> calibrateIntrinsics(int width, int height, const BoardSpec& board,
                                                    const std::vector<BoardView>& views,
                                                    const IntrinsicsOptions& opt) {
  if (width <= 0 || height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "intrinsics: the image size is not positive");
  }
  if (board.cols < 2 || board.rows < 2 || !(board.square_mm > 0)) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("intrinsics: a {}x{} board of {} mm squares is not a chessboard",
                            board.cols, board.rows, board.square_mm));
  }
  for (const auto& v : views) {
    if (v.ids.empty()) {
      if (v.corners.size() != static_cast<std::size_t>(board.count())) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("intrinsics: view {} has {} corners, the {}x{} board {}", v.name,
                                v.corners.size(), board.cols, board.rows, board.count()));
      }
      continue;
    }
    std::vector<char> seen(static_cast<std::size_t>(board.count()), 0);
    if (v.ids.size() != v.corners.size()) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("intrinsics: view {} has {} corners and {} ids", v.name,
                              v.corners.size(), v.ids.size()));
    }
    for (int id : v.ids) {
      if (id < 0 || id >= board.count() || seen[static_cast<std::size_t>(id)]++) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("intrinsics: view {}: corner id {} is {}", v.name, id,
                                id < 0 || id >= board.count()
                                    ? fmt::format("not on the {}x{} board", board.cols, board.rows)
                                    : std::string("repeated")));
      }
    }
    if (v.corners.size() < 6) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("intrinsics: view {} has {} corners; a view needs at least 6", v.name,
                              v.corners.size()));
    }
    // Corners on one line of the board do not fix a pose.
    const auto [c0, c1] = std::minmax_element(
        v.ids.begin(), v.ids.end(), [&](int a, int c) { return a % board.cols < c % board.cols; });
    const auto [r0, r1] = std::minmax_element(
        v.ids.begin(), v.ids.end(), [&](int a, int c) { return a / board.cols < c / board.cols; });
    if (*c0 % board.cols == *c1 % board.cols || *r0 / board.cols == *r1 / board.cols) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("intrinsics: view {}: its {} corners lie on one line of the board",
                              v.name, v.corners.size()));
    }
  }
  if (views.size() < 3) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("intrinsics: the board was found in {} image(s); a calibration "
                            "needs at least 3 views (10-20 is usual), tilted and spread over "
                            "the image",
                            views.size()));
  }
  std::vector<bool> free = opt.lens_free.empty() ? defaultLensFree(opt.model) : opt.lens_free;
  const std::size_t nl = lensParamNames(opt.model).size();
  if (free.size() != nl) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("intrinsics: {} free flags for a lens of {} parameters", free.size(), nl));
  }
  auto cal = startAndSolve(width, height, board, views, opt, free);
  if (!cal) return cal;
  // A view that fits far worse than the others (motion blur, a bent board, a misdetection)
  // pulls the lens even under the robust loss: it is left out and the rest solved again.
  double typical = 0;
  const std::vector<std::size_t> bad = badViews(*cal, &typical);
  if (bad.empty()) return cal;
  std::vector<std::string> notes;
  for (std::size_t i : bad) {
    notes.push_back(fmt::format(
        "view {}: RMS {:.2f} px against a typical {:.2f} px (motion blur, a bent board or a "
        "misdetection): {}",
        cal->views[i].name, cal->views[i].rms_px, typical,
        views.size() - bad.size() >= 3 ? "left out of the solution; retake it"
                                       : "kept, too few views remain without it"));
  }
  if (views.size() - bad.size() >= 3) {
    std::vector<BoardView> kept;
    for (std::size_t i = 0; i < views.size(); ++i) {
      if (std::find(bad.begin(), bad.end(), i) == bad.end()) kept.push_back(views[i]);
    }
    if (opt.progress) {
      opt.progress(fmt::format("{} view(s) fit badly; solving again without them", bad.size()));
    }
    const double first = cal->solve_seconds;
    cal = startAndSolve(width, height, board, kept, opt, free);
    if (!cal) return cal;
    cal->solve_seconds += first;
  }
  cal->diagnostics.insert(cal->diagnostics.begin(), notes.begin(), notes.end());
  return cal;
}

RigCalibration asRigCalibration(const IntrinsicsCalibration& c) {
  RigCalibration r;
  r.width = c.width;
  r.height = c.height;
  r.lens = c.lens;
  r.lens_std = c.lens_std;
  r.lens_free = c.lens_free;
  r.kinematics_free.fill(false);
  r.residuals.rms_px = c.rms_px;
  r.residuals.median_px = c.median_px;
  r.residuals.max_px = c.max_px;
  r.residuals.observations = c.corners;
  r.residuals.tracks = c.views.empty() ? 0 : c.corners / c.views.size();
  r.residuals.shots = c.views.size();
  r.covariance_ok = c.covariance_ok;
  r.unobservable = c.unobservable;
  r.diagnostics = c.diagnostics;
  r.diagnostics.emplace_back(
      "intrinsics only (relcam-calib intrinsics, a board): the head's kinematics are "
      "nominal; relcam-calib rig --intrinsics this file calibrates them with this lens");
  r.solve_seconds = c.solve_seconds;
  return r;
}

lens::Lens exampleBoardLens(lens::Lens::Model model, int width, int height, double fov_deg) {
  const double deg = std::numbers::pi / 180;
  if (model == Model::kFisheye) {
    lens::Lens l = lens::Lens::equidistant(width, height, (fov_deg > 0 ? fov_deg : 160) * deg);
    l.fisheye.cx += 3.2;
    l.fisheye.cy -= 2.1;
    l.fisheye.k1 = -0.01;
    l.fisheye.k2 = 0.002;
    return l;
  }
  lens::Lens l = lens::Lens::pinhole(width, height, (fov_deg > 0 ? fov_deg : 70) * deg);
  l.brown.fy *= 1.002;
  l.brown.cx += 4.3;
  l.brown.cy -= 2.7;
  l.brown.k1 = -0.12;
  l.brown.k2 = 0.03;
  l.brown.p1 = 5e-4;
  l.brown.p2 = -3e-4;
  return l;
}

std::vector<std::optional<Eigen::Vector2d>> projectBoard(const lens::Lens& l,
                                                         const BoardSpec& board,
                                                         const BoardPose& pose) {
  std::vector<std::optional<Eigen::Vector2d>> out;
  for (int j = 0; j < board.rows; ++j) {
    for (int i = 0; i < board.cols; ++i) {
      out.push_back(l.project(pose.board_to_camera * board.corner(i, j) + pose.t_mm));
    }
  }
  return out;
}

GrayImage renderBoard(const lens::Lens& l, int width, int height, const BoardSpec& board,
                      const BoardPose& pose, double noise, std::uint64_t seed) {
  const std::size_t w = static_cast<std::size_t>(std::max(0, width));
  const std::size_t h = static_cast<std::size_t>(std::max(0, height));
  // Board coordinates (mm) of every pixel centre; NaN off the board's plane.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Eigen::Vector2d> uv(w * h, Eigen::Vector2d(nan, nan));
  const Eigen::Vector3d normal = pose.board_to_camera.col(2);
  const double nt = normal.dot(pose.t_mm);
  for (std::size_t y = 0; y < h; ++y) {
    for (std::size_t x = 0; x < w; ++x) {
      const auto ray = l.unproject({static_cast<double>(x) + 0.5, static_cast<double>(y) + 0.5});
      if (!ray) continue;
      const double nd = normal.dot(*ray);
      if (std::abs(nd) < 1e-12) continue;
      const double s = nt / nd;
      if (!(s > 0)) continue;
      const Eigen::Vector3d p = pose.board_to_camera.transpose() * (s * *ray - pose.t_mm);
      uv[x + w * y] = p.head<2>();
    }
  }
  const double sq = board.square_mm;
  // A ChArUco board's squares and markers: OpenCV's drawing, nearest texel (kTex texels a
  // square, far finer than the 16 samples a pixel resolve at the boards' sizes in the image).
  constexpr int kTex = 64;
  const cv::Mat tex =
      board.kind == BoardSpec::Kind::kCharuco ? detail::charucoImage(board, kTex) : cv::Mat();
  auto shade = [&](const Eigen::Vector2d& p) {
    const double i = std::floor(p.x() / sq), j = std::floor(p.y() / sq);
    if (i < -2 || j < -2 || i > board.cols || j > board.rows) return 128.0;          // background
    if (i < -1 || j < -1 || i > board.cols - 1 || j > board.rows - 1) return 230.0;  // margin
    if (!tex.empty()) {
      const int u =
          std::clamp(static_cast<int>(std::floor((p.x() / sq + 1) * kTex)), 0, tex.cols - 1);
      const int v =
          std::clamp(static_cast<int>(std::floor((p.y() / sq + 1) * kTex)), 0, tex.rows - 1);
      return tex.at<std::uint8_t>(v, u) < 128 ? 20.0 : 230.0;
    }
    return (static_cast<long long>(i + j) % 2 == 0) ? 20.0 : 230.0;
  };
  GrayImage img;
  img.width = width;
  img.height = height;
  img.pixels.assign(w * h, 128);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  auto at = [&](std::size_t x, std::size_t y) -> const Eigen::Vector2d& { return uv[x + w * y]; };
  for (std::size_t y = 0; y < h; ++y) {
    for (std::size_t x = 0; x < w; ++x) {
      const Eigen::Vector2d& c = at(x, y);
      double v = 128;
      if (std::isfinite(c.x())) {
        // The pixel's footprint on the board from its neighbours (central differences where
        // both exist), sampled 4 x 4.
        auto diff = [&](bool horizontal) -> Eigen::Vector2d {
          const std::size_t lo = horizontal ? x : y, n = horizontal ? w : h;
          const Eigen::Vector2d* a = lo > 0 ? &(horizontal ? at(x - 1, y) : at(x, y - 1)) : nullptr;
          const Eigen::Vector2d* b =
              lo + 1 < n ? &(horizontal ? at(x + 1, y) : at(x, y + 1)) : nullptr;
          if (a && !std::isfinite(a->x())) a = nullptr;
          if (b && !std::isfinite(b->x())) b = nullptr;
          if (a && b) return 0.5 * (*b - *a);
          if (b) return *b - c;
          if (a) return c - *a;
          return Eigen::Vector2d::Zero();
        };
        const Eigen::Vector2d dx = diff(true), dy = diff(false);
        // 16 samples on an n-rooks pattern (every row and column of a 16 x 16 grid once): an
        // edge's position is resolved to 1/16 px whatever its direction (a 4 x 4 grid leaves
        // steps of 1/4 px on edges along the pixel grid, which bias a corner detector).
        double sum = 0;
        for (int k = 0; k < 16; ++k) {
          const double ox = (k + 0.5) / 16 - 0.5, oy = ((5 * k) % 16 + 0.5) / 16 - 0.5;
          sum += shade(c + ox * dx + oy * dy);
        }
        v = sum / 16;
      }
      if (noise > 0) v += noise * gauss(rng);
      img.pixels[x + w * y] = static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return img;
}

std::vector<BoardPose> boardPoses(const lens::Lens& l, int width, int height,
                                  const BoardSpec& board, int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double f = lensToArray(l)[0];
  const double board_w = (board.cols + 1) * board.square_mm;
  const Eigen::Vector3d centre_b((board.cols - 1) * board.square_mm / 2,
                                 (board.rows - 1) * board.square_mm / 2, 0);
  // Facing the camera: board x to the image's right (-y), board y down (-z), z away (+x).
  Eigen::Matrix3d r0;
  r0.col(0) = Eigen::Vector3d(0, -1, 0);
  r0.col(1) = Eigen::Vector3d(0, 0, -1);
  r0.col(2) = Eigen::Vector3d(1, 0, 0);
  // Centre first, then towards the edges and the corners, then at random.
  const std::array<std::array<double, 2>, 9> spots = {
      {{0, 0}, {-1, -1}, {1, -1}, {-1, 1}, {1, 1}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}}};
  const double deg = std::numbers::pi / 180;
  std::vector<BoardPose> out;
  for (int n = 0; n < count; ++n) {
    const auto& s = spots[static_cast<std::size_t>(n) % spots.size()];
    double sx = n < static_cast<int>(spots.size()) ? s[0] : uni(rng);
    double sy = n < static_cast<int>(spots.size()) ? s[1] : uni(rng);
    const double yaw = (n % 3 == 0 ? 35.0 : 20.0) * (n % 2 == 0 ? 1 : -1) + 5 * uni(rng);
    const double pitch = (n % 4 < 2 ? 30.0 : -25.0) + 5 * uni(rng);
    const double roll = 10 * uni(rng);
    const Eigen::Matrix3d r = (Eigen::AngleAxisd(yaw * deg, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch * deg, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll * deg, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix() *
                              r0;
    double dist = f * board_w / (0.45 * width);
    double reach = 0.3;
    BoardPose pose;
    for (int attempt = 0; attempt < 40; ++attempt) {
      const Eigen::Vector2d target(width * (0.5 + reach * sx), height * (0.5 + reach * sy));
      const auto ray = l.unproject(target);
      // Within 50 deg of the optical axis (a fisheye's rim squeezes the board past detection).
      if (!ray || ray->x() < std::cos(50 * deg)) {
        reach *= 0.8;
        continue;
      }
      // Tilted about the line of sight, as a user holds a board towards the camera.
      const Eigen::Matrix3d sight =
          Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitX(), *ray).toRotationMatrix();
      pose.board_to_camera = sight * r;
      pose.t_mm = dist * *ray - pose.board_to_camera * centre_b;
      // Every corner, and a square's margin around the board, inside the image.
      bool inside = true;
      for (int j = -2; j <= board.rows + 1 && inside; ++j) {
        for (int i = -2; i <= board.cols + 1 && inside; ++i) {
          const auto px = l.project(pose.board_to_camera * board.corner(i, j) + pose.t_mm);
          inside = px && px->x() > 2 && px->y() > 2 && px->x() < width - 2 && px->y() < height - 2;
        }
      }
      if (inside) break;
      if (attempt % 2 == 0) {
        reach *= 0.9;
      } else {
        dist *= 1.08;
      }
    }
    out.push_back(pose);
  }
  return out;
}

}  // namespace relcam::calib
