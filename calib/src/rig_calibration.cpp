#include "relcam/calib/rig_calibration.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>

#include "median.h"
#include "relcam/calib/rig_cost.h"
#include "relcam/calib/rig_model.h"
#include "solver_options.h"

namespace relcam::calib {
namespace {

using Index = rig::Kinematics::Index;

int lensParamCount(lens::Lens::Model m) {
  return m == lens::Lens::Model::kFisheye ? lens::Fisheye<double>::kParams
                                          : lens::BrownConrady<double>::kParams;
}

/// Everything one solve needs, kept alive while Ceres holds pointers into it.
struct State {
  std::array<double, kKinParams> kin{};
  std::array<double, kMaxLensParams> lens{};
  std::vector<Eigen::Vector4d> points;
};

/// Plain (not robustified) residual of one observation, or nullopt if it cannot be evaluated.
std::optional<Eigen::Vector2d> residualOf(lens::Lens::Model model, const State& st,
                                          const ShotAxes& s, const Observation& o) {
  double r[2];
  bool ok = false;
  const Eigen::Vector4d& p = st.points[o.track];
  if (model == lens::Lens::Model::kFisheye) {
    ok = RigReprojection<lens::Fisheye>{s.pan_cmd_deg, s.tilt_cmd_deg, o.pixel.x(), o.pixel.y()}(
        st.kin.data(), st.lens.data(), p.data(), r);
  } else {
    ok = RigReprojection<lens::BrownConrady>{s.pan_cmd_deg, s.tilt_cmd_deg, o.pixel.x(),
                                             o.pixel.y()}(st.kin.data(), st.lens.data(), p.data(),
                                                          r);
  }
  if (!ok || !std::isfinite(r[0]) || !std::isfinite(r[1])) return std::nullopt;
  return Eigen::Vector2d(r[0], r[1]);
}

struct Built {
  std::unique_ptr<PoseCache> cache;  // outlives the problem, which calls it
  std::unique_ptr<ceres::Problem> problem;
  bool kin_const = false;
  bool lens_const = false;
  std::vector<std::size_t> used_tracks;  ///< tracks with parameter blocks, in order added
};

Built buildProblem(const CalibrationInput& in, const RigCalibrationOptions& opt,
                   const std::vector<bool>& lens_free, const std::vector<Observation>& obs,
                   State& st) {
  Built b;
  b.cache = std::make_unique<PoseCache>(st.kin.data(), in.shots);
  ceres::Problem::Options po;
  po.evaluation_callback = b.cache.get();
  b.problem = std::make_unique<ceres::Problem>(po);
  ceres::Problem& pr = *b.problem;
  const auto model = opt.initial_lens.model;
  const int nl = lensParamCount(model);
  pr.AddParameterBlock(st.kin.data(), kKinParams);
  pr.AddParameterBlock(st.lens.data(), nl);
  std::vector<int> kin_fixed, lens_fixed;
  for (int i = 0; i < kKinParams; ++i) {
    if (!opt.kinematics_free[static_cast<std::size_t>(i)]) kin_fixed.push_back(i);
  }
  for (int i = 0; i < nl; ++i) {
    if (!lens_free[static_cast<std::size_t>(i)]) lens_fixed.push_back(i);
  }
  if (kin_fixed.size() == static_cast<std::size_t>(kKinParams)) {
    pr.SetParameterBlockConstant(st.kin.data());
    b.kin_const = true;
  } else if (!kin_fixed.empty()) {
    pr.SetManifold(st.kin.data(), new ceres::SubsetManifold(kKinParams, kin_fixed));
  }
  if (lens_fixed.size() == static_cast<std::size_t>(nl)) {
    pr.SetParameterBlockConstant(st.lens.data());
    b.lens_const = true;
  } else if (!lens_fixed.empty()) {
    pr.SetManifold(st.lens.data(), new ceres::SubsetManifold(nl, lens_fixed));
  }
  std::vector<int> count(in.track_count, 0);
  for (const auto& o : obs) ++count[o.track];
  std::vector<bool> added(in.track_count, false);
  for (const auto& o : obs) {
    if (count[o.track] < 2) continue;
    double* p = st.points[o.track].data();
    if (!added[o.track]) {
      // A unit bearing and an inverse distance; held distances: a zero-dimensional factor.
      // The first range reference's distance is held at its measured value: that fixes the
      // scale exactly, where a prior would leave the solver a curved valley (lengths x s,
      // inverse distances / s) to creep along.
      const bool anchor = !in.ranges.empty() && in.ranges.front().track == o.track;
      if (anchor && !opt.hold_depths) p[3] = kPointUnitMm / in.ranges.front().distance_mm;
      if (opt.hold_depths || anchor) {
        pr.AddParameterBlock(
            p, 4,
            new ceres::ProductManifold<ceres::SphereManifold<3>, ceres::SubsetManifold>(
                ceres::SphereManifold<3>(), ceres::SubsetManifold(1, {0})));
      } else {
        pr.AddParameterBlock(
            p, 4,
            new ceres::ProductManifold<ceres::SphereManifold<3>, ceres::EuclideanManifold<1>>());
      }
      added[o.track] = true;
      b.used_tracks.push_back(o.track);
    }
    ceres::CostFunction* cost =
        model == lens::Lens::Model::kFisheye
            ? static_cast<ceres::CostFunction*>(
                  new ShotReprojectionCost<lens::Fisheye>(*b.cache, o.shot, o.pixel))
            : new ShotReprojectionCost<lens::BrownConrady>(*b.cache, o.shot, o.pixel);
    pr.AddResidualBlock(cost, new ceres::HuberLoss(opt.huber_px), st.kin.data(), st.lens.data(), p);
  }
  for (std::size_t i = 1; i < in.ranges.size(); ++i) {
    const RangeReference& r = in.ranges[i];
    if (!added[r.track]) continue;
    if (opt.hold_depths) continue;
    pr.AddResidualBlock(new ceres::AutoDiffCostFunction<RangePrior, 1, 4>(
                            new RangePrior{r.distance_mm, r.sigma_mm}),
                        nullptr, st.points[r.track].data());
  }
  return b;
}

bool solve(Built& b, const RigCalibrationOptions& opt, State& st, std::string& summary) {
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (std::size_t t : b.used_tracks) ordering->AddElementToGroup(st.points[t].data(), 0);
  ordering->AddElementToGroup(st.kin.data(), 1);
  ordering->AddElementToGroup(st.lens.data(), 1);
  const ceres::Solver::Options so = detail::schurSolverOptions(
      opt.max_iterations, opt.threads, {1e-10, 1e-10, 1e-12}, std::move(ordering));
  ceres::Solver::Summary sum;
  ceres::Solve(so, b.problem.get(), &sum);
  summary = fmt::format("{} iterations, cost {:.6g} -> {:.6g}, {}", sum.iterations.size(),
                        sum.initial_cost, sum.final_cost, sum.message);
  return sum.IsSolutionUsable();
}

struct CameraCovariance {
  bool ok = false;
  /// Per kinematic / lens parameter: standard deviation (inf where unobservable, 0 fixed).
  std::array<double, kKinParams> kin_std{};
  std::array<double, kMaxLensParams> lens_std{};
  std::vector<std::string> unobservable;
  /// Tracks whose inverse distance is determined to be that of a point nearer than 20 m
  /// (w > 0.05 / m and above 3 of its standard deviations, the point's own block).
  std::size_t near_tracks = 0;
};

/// Marginal covariance of the kinematic and lens parameters: the inverse of the reduced
/// camera matrix S = U - sum_t W_t V_t^-1 W_t^T (the points eliminated track by track), scaled
/// by the residual variance. Its near-null directions are the unobservable combinations.
CameraCovariance covariance(Built& b, const RigCalibrationOptions& opt,
                            const std::vector<bool>& lens_free, State& st) {
  CameraCovariance out;
  const int nl = lensParamCount(opt.initial_lens.model);
  std::vector<int> cols;  // camera tangent column -> parameter (0..15 kin, 16.. lens)
  ceres::Problem::EvaluateOptions eo;
  if (!b.kin_const) {
    eo.parameter_blocks.push_back(st.kin.data());
    for (int i = 0; i < kKinParams; ++i) {
      if (opt.kinematics_free[static_cast<std::size_t>(i)]) cols.push_back(i);
    }
  }
  if (!b.lens_const) {
    eo.parameter_blocks.push_back(st.lens.data());
    for (int i = 0; i < nl; ++i) {
      if (lens_free[static_cast<std::size_t>(i)]) cols.push_back(kKinParams + i);
    }
  }
  const int nc = static_cast<int>(cols.size());
  if (nc == 0) return out;
  // 2 + 1 tangent columns per track (bearing, inverse distance).
  for (std::size_t t : b.used_tracks) eo.parameter_blocks.push_back(st.points[t].data());
  eo.num_threads = std::max(1, opt.threads);
  double cost = 0;
  ceres::CRSMatrix j;
  if (!b.problem->Evaluate(eo, &cost, nullptr, nullptr, &j)) return out;
  const std::size_t ntracks = b.used_tracks.size();
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(nc, nc);
  std::vector<Eigen::MatrixXd> w(ntracks, Eigen::MatrixXd::Zero(nc, 3));
  std::vector<Eigen::Matrix3d> v(ntracks, Eigen::Matrix3d::Zero());
  Eigen::VectorXd jc(nc);
  for (int r = 0; r < j.num_rows; ++r) {
    jc.setZero();
    Eigen::Vector3d jp = Eigen::Vector3d::Zero();
    int track = -1;
    for (int k = j.rows[static_cast<std::size_t>(r)]; k < j.rows[static_cast<std::size_t>(r) + 1];
         ++k) {
      const int c = j.cols[static_cast<std::size_t>(k)];
      const double val = j.values[static_cast<std::size_t>(k)];
      if (c < nc) {
        jc[c] = val;
      } else {
        track = (c - nc) / 3;
        jp[(c - nc) % 3] = val;
      }
    }
    u.selfadjointView<Eigen::Lower>().rankUpdate(jc);
    if (track >= 0) {
      w[static_cast<std::size_t>(track)] += jc * jp.transpose();
      v[static_cast<std::size_t>(track)] += jp * jp.transpose();
    }
  }
  Eigen::MatrixXd s = u.selfadjointView<Eigen::Lower>();
  for (std::size_t t = 0; t < ntracks; ++t) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(v[t]);
    const Eigen::Vector3d ev = es.eigenvalues();
    Eigen::Vector3d inv = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) {
      if (ev[i] > 1e-12 * std::max(1e-300, ev[2])) inv[i] = 1.0 / ev[i];
    }
    const Eigen::Matrix3d vinv =
        es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
    s -= w[t] * vinv * w[t].transpose();
  }
  const std::size_t nres = static_cast<std::size_t>(j.num_rows);
  const std::size_t nparams = static_cast<std::size_t>(nc) + 3 * ntracks;
  const double dof = nres > nparams ? static_cast<double>(nres - nparams) : 1.0;
  const double sigma2 = 2.0 * cost / dof;

  // Scale-free analysis: D S D with D = diag(S)^-1/2.
  Eigen::VectorXd d(nc);
  for (int i = 0; i < nc; ++i) d[i] = s(i, i) > 0 ? 1.0 / std::sqrt(s(i, i)) : 0.0;
  for (std::size_t t = 0; t < ntracks; ++t) {
    const double inv_dist = st.points[b.used_tracks[t]][3];
    const Eigen::Matrix3d vi = v[t].completeOrthogonalDecomposition().pseudoInverse();
    const double sd_inv = std::sqrt(std::max(0.0, sigma2 * vi(2, 2)));
    if (inv_dist > kPointUnitMm / 20000.0 && inv_dist > 3 * sd_inv && vi(2, 2) > 0) {
      ++out.near_tracks;
    }
  }
  const Eigen::MatrixXd sn = d.asDiagonal() * s * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(sn);
  const Eigen::VectorXd lam = es.eigenvalues();
  const double lmax = std::max(lam.maxCoeff(), 1e-300);
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(nc);
  std::vector<bool> weak(static_cast<std::size_t>(nc), false);
  for (int i = 0; i < nc; ++i) {
    if (lam[i] > 1e-10 * lmax) {
      inv[i] = 1.0 / lam[i];
    } else {
      for (int k = 0; k < nc; ++k) {
        if (std::abs(es.eigenvectors()(k, i)) > 0.2) weak[static_cast<std::size_t>(k)] = true;
      }
    }
  }
  for (int k = 0; k < nc; ++k) {
    if (d[k] == 0) weak[static_cast<std::size_t>(k)] = true;
  }
  // Beyond the numerical null space: a standard deviation larger than the parameter's physical
  // range of interest means the data did not determine it either (its value is noise).
  const double f = lensToArray(opt.initial_lens)[0];
  auto bound = [&](int p) {
    if (p >= kKinParams) {
      const int l = p - kKinParams;
      const bool fisheye = opt.initial_lens.model == lens::Lens::Model::kFisheye;
      const int intrinsics = fisheye ? 3 : 4;  // f (fx fy) cx cy
      return l < intrinsics ? 0.02 * f : (!fisheye && l >= 7 ? 0.01 : 0.1);
    }
    switch (p) {
      case Index::kTiltAxisOffset:
      case Index::kCameraOffsetX:
      case Index::kCameraOffsetY:
      case Index::kCameraOffsetZ: return 2.0;  // mm
      case Index::kPanScale:
      case Index::kTiltScale: return 0.005;
      case Index::kPanQuadratic:
      case Index::kTiltQuadratic: return 1e-4;  // per degree
      default: return 0.5;                      // degrees
    }
  };
  const Eigen::MatrixXd cov = sigma2 * d.asDiagonal() * es.eigenvectors() * inv.asDiagonal() *
                              es.eigenvectors().transpose() * d.asDiagonal();
  const auto lens_names = lensParamNames(opt.initial_lens.model);
  for (int k = 0; k < nc; ++k) {
    const int p = cols[static_cast<std::size_t>(k)];
    double sd = weak[static_cast<std::size_t>(k)] ? std::numeric_limits<double>::infinity()
                                                  : std::sqrt(std::max(0.0, cov(k, k)));
    if (!(sd <= bound(p))) weak[static_cast<std::size_t>(k)] = true;
    if (p < kKinParams) {
      out.kin_std[static_cast<std::size_t>(p)] = sd;
      if (weak[static_cast<std::size_t>(k)]) {
        out.unobservable.emplace_back(kinematicParamNames()[static_cast<std::size_t>(p)]);
      }
    } else {
      out.lens_std[static_cast<std::size_t>(p - kKinParams)] = sd;
      if (weak[static_cast<std::size_t>(k)]) {
        out.unobservable.emplace_back(lens_names[static_cast<std::size_t>(p - kKinParams)]);
      }
    }
  }
  out.ok = true;
  return out;
}

/// Over the observations of solved tracks (seen in two shots or more).
Residuals residualStats(const CalibrationInput& in, lens::Lens::Model model, const State& st,
                        const std::vector<Observation>& obs,
                        const std::vector<std::size_t>& used_tracks) {
  Residuals r;
  std::vector<bool> used(in.track_count, false);
  for (std::size_t t : used_tracks) used[t] = true;
  const std::size_t tracks = used_tracks.size();
  std::vector<double> norms;
  norms.reserve(obs.size());
  double sum2 = 0;
  for (const auto& o : obs) {
    if (!used[o.track]) continue;
    const auto e = residualOf(model, st, in.shots[o.shot], o);
    if (!e) continue;
    norms.push_back(e->norm());
    sum2 += e->squaredNorm();
  }
  r.observations = norms.size();
  r.tracks = tracks;
  r.shots = in.shots.size();
  if (norms.empty()) return r;
  r.rms_px = std::sqrt(sum2 / static_cast<double>(norms.size()));
  r.max_px = *std::max_element(norms.begin(), norms.end());
  r.median_px = detail::median(norms);
  return r;
}

}  // namespace

const std::array<const char*, kKinParams>& kinematicParamNames() {
  static const std::array<const char*, kKinParams> names{"pan_axis_tilt_x_deg",
                                                         "pan_axis_tilt_y_deg",
                                                         "tilt_axis_offset_mm",
                                                         "tilt_axis_nonorthogonality_deg",
                                                         "camera_offset_x_mm",
                                                         "camera_offset_y_mm",
                                                         "camera_offset_z_mm",
                                                         "camera_mount_yaw_deg",
                                                         "camera_mount_pitch_deg",
                                                         "camera_mount_roll_deg",
                                                         "pan_offset_deg",
                                                         "pan_scale",
                                                         "pan_quadratic_per_deg",
                                                         "tilt_offset_deg",
                                                         "tilt_scale",
                                                         "tilt_quadratic_per_deg"};
  return names;
}

std::vector<const char*> lensParamNames(lens::Lens::Model model) {
  if (model == lens::Lens::Model::kFisheye) return {"f", "cx", "cy", "k1", "k2", "k3", "k4"};
  return {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "p1", "p2"};
}

std::array<double, kMaxLensParams> lensToArray(const lens::Lens& l) {
  std::array<double, kMaxLensParams> a{};
  if (l.model == lens::Lens::Model::kFisheye) {
    l.fisheye.toArray(a.data());
  } else {
    l.brown.toArray(a.data());
  }
  return a;
}

void lensFromArray(lens::Lens& l, const double* p) {
  if (l.model == lens::Lens::Model::kFisheye) {
    const double max_theta = l.fisheye.max_theta;
    l.fisheye = lens::Fisheye<double>::fromArray(p);
    l.fisheye.max_theta = max_theta;
  } else {
    l.brown = lens::BrownConrady<double>::fromArray(p);
  }
}

std::array<bool, kKinParams> defaultKinematicsFree() {
  std::array<bool, kKinParams> f{};
  f.fill(true);
  f[Index::kPanAxisTiltX] = false;
  f[Index::kPanAxisTiltY] = false;
  f[Index::kPanOffset] = false;
  f[Index::kTiltOffset] = false;
  return f;
}

std::vector<bool> defaultLensFree(lens::Lens::Model model) {
  if (model == lens::Lens::Model::kFisheye) {
    return {true, true, true, true, true, false, false};
  }
  return {true, true, true, true, true, true, false, true, true};
}

Expected<RigCalibration> calibrateRig(const CalibrationInput& in,
                                      const RigCalibrationOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  auto say = [&](const std::string& s) {
    if (opt.progress) opt.progress(s);
  };
  if (in.width <= 0 || in.height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "rig calibration: the image size is not set");
  }
  if (in.shots.size() < 2) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("rig calibration needs at least 2 shots, got {}", in.shots.size()));
  }
  for (const auto& o : in.observations) {
    if (o.shot >= in.shots.size() || o.track >= in.track_count) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("rig calibration: observation of track {} in shot {} is out of "
                              "range ({} tracks, {} shots)",
                              o.track, o.shot, in.track_count, in.shots.size()));
    }
  }
  for (const auto& r : in.ranges) {
    if (r.track >= in.track_count || !(r.distance_mm > 0) || !(r.sigma_mm > 0)) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("rig calibration: bad range reference (track {}, {} mm +- {} mm)",
                              r.track, r.distance_mm, r.sigma_mm));
    }
  }
  const auto model = opt.initial_lens.model;
  const int nl = lensParamCount(model);
  std::vector<bool> lens_free = opt.lens_free.empty() ? defaultLensFree(model) : opt.lens_free;
  if (lens_free.size() != static_cast<std::size_t>(nl)) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format("rig calibration: lens_free has {} entries, the {} model has {}",
                    lens_free.size(),
                    model == lens::Lens::Model::kFisheye ? "fisheye" : "brown-conrady", nl));
  }

  State st;
  opt.initial_kinematics.toArray(st.kin.data());
  st.lens = lensToArray(opt.initial_lens);
  // Each track starts at initial_depth_mm along its first observation's ray (nominal model).
  st.points.assign(in.track_count, Eigen::Vector4d::Zero());
  std::vector<bool> seeded(in.track_count, false);
  for (const auto& o : in.observations) {
    if (seeded[o.track]) continue;
    const auto ray = opt.initial_lens.unproject(o.pixel);
    if (!ray) continue;
    const ShotAxes& s = in.shots[o.shot];
    const rig::CameraPose pose =
        rig::cameraPose(opt.initial_kinematics, s.pan_cmd_deg, s.tilt_cmd_deg);
    const Eigen::Vector3d x =
        (pose.centre_mm + opt.initial_depth_mm * (pose.camera_to_world * *ray)) / kPointUnitMm;
    const Eigen::Vector3d d = x.normalized();
    st.points[o.track] = Eigen::Vector4d(d.x(), d.y(), d.z(), 1.0 / x.norm());
    seeded[o.track] = true;
  }
  std::vector<Observation> obs;
  obs.reserve(in.observations.size());
  std::size_t unusable = 0;
  for (const auto& o : in.observations) {
    if (seeded[o.track] && residualOf(model, st, in.shots[o.shot], o)) {
      obs.push_back(o);
    } else {
      ++unusable;
    }
  }
  if (obs.empty()) {
    return fail(ErrorCode::kInvalidArgument, "rig calibration: no usable observations");
  }
  say(
      fmt::format("rig calibration: {} shots, {} tracks, {} observations ({} unusable at the "
                  "start), {} range reference(s)",
                  in.shots.size(), in.track_count, obs.size(), unusable, in.ranges.size()));

  std::string summary;
  // Stage 1: the rotations alone (offsets held at their starting values), so that the lens and
  // the angles are right before the small parallax is asked to move the offsets.
  const std::array<int, 4> offsets{Index::kCameraOffsetX, Index::kCameraOffsetY,
                                   Index::kCameraOffsetZ, Index::kTiltAxisOffset};
  if (opt.rotation_stage && std::any_of(offsets.begin(), offsets.end(), [&](int i) {
        return opt.kinematics_free[static_cast<std::size_t>(i)];
      })) {
    RigCalibrationOptions o1 = opt;
    for (int i : offsets) o1.kinematics_free[static_cast<std::size_t>(i)] = false;
    o1.hold_depths = true;  // no parallax without offsets: the distances are undetermined
    // The parallax the held offsets cannot explain reaches several pixels: a loss that is still
    // quadratic there keeps Gauss-Newton's model good (in Huber's linear part it converges
    // slowly).
    o1.huber_px = std::max(opt.huber_px, 20.0);
    Built b1 = buildProblem(in, o1, lens_free, obs, st);
    if (!solve(b1, o1, st, summary)) {
      return fail(ErrorCode::kNumerical, "rig calibration: the solver failed: " + summary);
    }
    say("rotation stage: " + summary);
  }
  // Stage 2: everything, still with the wide loss (the offsets start far from their values).
  RigCalibrationOptions o2 = opt;
  o2.huber_px = std::max(opt.huber_px, 20.0);
  Built b = buildProblem(in, o2, lens_free, obs, st);
  if (b.used_tracks.empty()) {
    return fail(ErrorCode::kInvalidArgument,
                "rig calibration: no track is seen in two shots; the shots do not overlap or the "
                "features were not matched");
  }
  if (!solve(b, o2, st, summary)) {
    return fail(ErrorCode::kNumerical, "rig calibration: the solver failed: " + summary);
  }
  say("full model: " + summary);
  std::size_t outliers = 0;
  if (opt.outlier_px > 0) {
    // A robust scale: the median residual length (a 2-D Gaussian's median length is 1.18
    // sigma), so that the outliers themselves do not widen the cut.
    const Residuals r0 = residualStats(in, model, st, obs, b.used_tracks);
    const double cut = std::max(opt.outlier_px, 5.0 * r0.median_px / 1.1774);
    std::vector<Observation> kept;
    kept.reserve(obs.size());
    for (const auto& o : obs) {
      const auto e = residualOf(model, st, in.shots[o.shot], o);
      if (e && e->norm() <= cut) {
        kept.push_back(o);
      } else {
        ++outliers;
      }
    }
    say(fmt::format("outliers: {} observations above {:.2f} px dropped", outliers, cut));
    obs = std::move(kept);
  }
  // Stage 3: the robust loss as asked, without the outliers.
  b = buildProblem(in, opt, lens_free, obs, st);
  if (!solve(b, opt, st, summary)) {
    return fail(ErrorCode::kNumerical, "rig calibration: the solver failed: " + summary);
  }
  say("final: " + summary);

  RigCalibration cal;
  cal.width = in.width;
  cal.height = in.height;
  cal.lens = opt.initial_lens;
  lensFromArray(cal.lens, st.lens.data());
  cal.kinematics = rig::Kinematics::fromArray(st.kin.data());
  cal.kinematics_free = opt.kinematics_free;
  cal.lens_free = lens_free;
  cal.residuals = residualStats(in, model, st, obs, b.used_tracks);
  cal.residuals.outliers = outliers;
  cal.points = st.points;

  std::size_t near_tracks = 0;
  if (opt.covariance) {
    const CameraCovariance cv = covariance(b, opt, lens_free, st);
    cal.covariance_ok = cv.ok;
    cal.kinematics_std = cv.kin_std;
    cal.lens_std = cv.lens_std;
    cal.unobservable = cv.unobservable;
    near_tracks = cv.near_tracks;
    if (!cv.ok) cal.diagnostics.emplace_back("the covariance could not be evaluated");
  }

  // Diagnoses, in the user's terms.
  const bool offset_free =
      opt.kinematics_free[Index::kCameraOffsetX] || opt.kinematics_free[Index::kCameraOffsetY] ||
      opt.kinematics_free[Index::kCameraOffsetZ] || opt.kinematics_free[Index::kTiltAxisOffset];
  double offset_std = 0;
  for (int i = Index::kCameraOffsetX; i <= Index::kCameraOffsetZ; ++i) {
    if (opt.kinematics_free[static_cast<std::size_t>(i)]) {
      offset_std = std::max(offset_std, cal.kinematics_std[static_cast<std::size_t>(i)]);
    }
  }
  if (offset_free && in.ranges.empty()) {
    cal.diagnostics.emplace_back(
        "no range reference: images of a turning camera fix the optical-centre offset only up to "
        "scale; give the measured distance of one near feature from the head");
  }
  if (offset_free && (near_tracks < 20 || !(offset_std < 1.0))) {
    cal.diagnostics.emplace_back(fmt::format(
        "the optical-centre offset is not determined (standard deviation {:.3g} mm, {} tracks "
        "found nearer than 20 m): the parallax of near features reveals it, so put objects at "
        "0.5-3 m "
        "in view of several shots at different pan and tilt angles",
        offset_std, near_tracks));
  }
  if (!cal.unobservable.empty()) {
    std::string names;
    for (const auto& n : cal.unobservable) names += (names.empty() ? "" : ", ") + n;
    cal.diagnostics.emplace_back("unobservable parameters (fix them or add data): " + names);
  }
  cal.solve_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  say(fmt::format("rig calibration: RMS {:.3f} px over {} observations, {:.2f} s",
                  cal.residuals.rms_px, cal.residuals.observations, cal.solve_seconds));
  return cal;
}

std::string plateAdvice(const RigCalibration& cal, double threshold_mm) {
  const auto& c = cal.kinematics.camera_offset_mm;
  const auto& sd = cal.kinematics_std;
  const double sx = sd[Index::kCameraOffsetX], sy = sd[Index::kCameraOffsetY],
               sz = sd[Index::kCameraOffsetZ];
  if (!cal.kinematics_free[Index::kCameraOffsetX] && !cal.kinematics_free[Index::kCameraOffsetY] &&
      !cal.kinematics_free[Index::kCameraOffsetZ]) {
    return "The optical-centre offset was held, not estimated (a lens-only calibration, or "
           "--fix), so there is no advice on moving the camera: run relcam-calib rig on a "
           "capture of a scene with near features.";
  }
  if (!(std::max({sx, sy, sz}) < 1e6) ||
      std::find(cal.unobservable.begin(), cal.unobservable.end(), "camera_offset_x_mm") !=
          cal.unobservable.end()) {
    return "The optical-centre offset could not be determined from this capture, so there is no "
           "advice on moving the camera: capture a scene with near features (0.5-3 m) and give a "
           "range reference.";
  }
  std::vector<std::string> moves;
  auto move = [&](double v, const char* pos, const char* neg) {
    // The camera moves by -v to bring the centre onto the axis.
    if (std::abs(v) < threshold_mm) return;
    moves.push_back(fmt::format("{:.1f} mm {}", std::abs(v), v > 0 ? neg : pos));
  };
  move(c[0], "forward", "back");
  move(c[1], "left", "right");
  move(c[2], "up", "down");
  std::string out;
  if (moves.empty()) {
    out = fmt::format(
        "The optical centre is on the tilt axis within {:.1f} mm (offset {:+.2f}, {:+.2f}, "
        "{:+.2f} mm; forward, left, up): no adjustment needed.",
        threshold_mm, c[0], c[1], c[2]);
  } else {
    std::string list;
    for (std::size_t i = 0; i < moves.size(); ++i) {
      list += (i == 0 ? "" : (i + 1 == moves.size() ? " and " : ", ")) + moves[i];
    }
    out = fmt::format(
        "Slide the camera {} on its plate (the optical centre is {:+.2f} +- {:.2f} mm forward, "
        "{:+.2f} +- {:.2f} mm left, {:+.2f} +- {:.2f} mm up of the tilt axis, in the tilt arm's "
        "frame); then capture again and verify.",
        list, c[0], sx, c[1], sy, c[2], sz);
  }
  const double o = cal.kinematics.tilt_axis_offset_mm;
  if (std::abs(o) >= threshold_mm) {
    out += fmt::format(
        " The tilt axis itself passes {:.1f} mm {} of the pan axis: a fork-arm offset the camera "
        "plate cannot correct.",
        std::abs(o), o > 0 ? "in front" : "behind");
  }
  return out;
}

}  // namespace relcam::calib
