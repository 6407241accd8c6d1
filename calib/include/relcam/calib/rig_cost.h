#pragma once
// The rig calibration's Ceres cost with analytic chaining (includes Ceres: for calib/ and its
// tests). The residual is rig_model.h's RigReprojection, but the head's pose, which depends only
// on the kinematic parameters and the shot, is evaluated once per shot and evaluation point
// (PoseCache, a ceres::EvaluationCallback: value and 16-column Jacobian by ceres::Jet), and each
// residual chains it with the lens projection's derivatives (ceres::Jet over the camera-frame
// point and the lens parameters). The same numbers as autodiff of RigReprojection, about an
// order of magnitude less work per residual.

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <array>
#include <vector>

#include "relcam/calib/rig_calibration.h"
#include "relcam/calib/rig_model.h"

namespace relcam::calib {

class PoseCache : public ceres::EvaluationCallback {
 public:
  struct Entry {
    Eigen::Matrix3d r = Eigen::Matrix3d::Identity();  ///< camera -> world
    Eigen::Vector3d c = Eigen::Vector3d::Zero();      ///< centre, mm
    std::array<Eigen::Matrix3d, kKinParams> dr;       ///< d r / d kin_j
    Eigen::Matrix<double, 3, kKinParams> dc = Eigen::Matrix<double, 3, kKinParams>::Zero();
  };

  /// `kin`: the kinematic parameter block Ceres evaluates at (it writes the point there first).
  PoseCache(const double* kin, std::vector<ShotAxes> shots) : kin_(kin), shots_(std::move(shots)) {
    entries_.resize(shots_.size());
    update();
  }
  void PrepareForEvaluation(bool /*evaluate_jacobians*/, bool new_evaluation_point) override {
    if (new_evaluation_point || !valid_) update();
  }
  [[nodiscard]] const Entry& at(std::size_t shot) const { return entries_[shot]; }
  /// Recomputes every shot's pose at the current parameters.
  void update() {
    using J = ceres::Jet<double, kKinParams>;
    std::array<J, kKinParams> k;
    for (int i = 0; i < kKinParams; ++i) {
      k[static_cast<std::size_t>(i)] = J(kin_[i], i);
    }
    const auto params = rig::KinematicParams<J>::fromArray(k.data());
    for (std::size_t s = 0; s < shots_.size(); ++s) {
      const auto pose =
          rig::cameraPose(params, J(shots_[s].pan_cmd_deg), J(shots_[s].tilt_cmd_deg));
      Entry& e = entries_[s];
      for (int a = 0; a < 3; ++a) {
        e.c[a] = pose.centre_mm[a].a;
        e.dc.row(a) = pose.centre_mm[a].v.transpose();
        for (int b = 0; b < 3; ++b) {
          e.r(a, b) = pose.camera_to_world(a, b).a;
          for (int j = 0; j < kKinParams; ++j) {
            e.dr[static_cast<std::size_t>(j)](a, b) = pose.camera_to_world(a, b).v[j];
          }
        }
      }
    }
    valid_ = true;
  }

 private:
  const double* kin_;
  std::vector<ShotAxes> shots_;
  std::vector<Entry> entries_;
  bool valid_ = false;
};

/// One observation's reprojection residual (2) over the blocks kin (16), lens (LensT) and the
/// point (X, w) (4): a unit bearing X and the inverse distance w (1/m), the point at
/// kPointUnitMm X / w mm.
template <template <class> class LensT>
class ShotReprojectionCost
    : public ceres::SizedCostFunction<2, kKinParams, LensT<double>::kParams, 4> {
 public:
  static constexpr int kLens = LensT<double>::kParams;
  ShotReprojectionCost(const PoseCache& cache, std::size_t shot, const Eigen::Vector2d& pixel)
      : cache_(cache), shot_(shot), pixel_(pixel) {}

  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const PoseCache::Entry& e = cache_.at(shot_);
    const double* x = params[2];
    const double w = x[3];
    const Eigen::Vector3d q = kPointUnitMm * Eigen::Vector3d(x[0], x[1], x[2]) - w * e.c;
    const Eigen::Vector3d p = e.r.transpose() * q;
    using J = ceres::Jet<double, 3 + kLens>;
    rig::Vec3T<J> pj;
    for (int i = 0; i < 3; ++i) pj[i] = J(p[i], i);
    std::array<J, kLens> lj;
    for (int i = 0; i < kLens; ++i) lj[static_cast<std::size_t>(i)] = J(params[1][i], 3 + i);
    const auto px = LensT<J>::fromArray(lj.data()).project(pj);
    if (!px) return false;
    residuals[0] = px->x().a - pixel_.x();
    residuals[1] = px->y().a - pixel_.y();
    if (jacobians == nullptr) return true;
    Eigen::Matrix<double, 2, 3> jp;
    for (int r = 0; r < 2; ++r) {
      const J& v = r == 0 ? px->x() : px->y();
      for (int i = 0; i < 3; ++i) jp(r, i) = v.v[i];
      if (jacobians[1] != nullptr) {
        for (int i = 0; i < kLens; ++i) jacobians[1][r * kLens + i] = v.v[3 + i];
      }
    }
    if (jacobians[0] != nullptr) {
      // d p / d kin_j = dR_j^T q - w R^T dC_j
      Eigen::Matrix<double, 3, kKinParams> m;
      for (int j = 0; j < kKinParams; ++j) {
        m.col(j) =
            e.dr[static_cast<std::size_t>(j)].transpose() * q - w * (e.r.transpose() * e.dc.col(j));
      }
      Eigen::Map<Eigen::Matrix<double, 2, kKinParams, Eigen::RowMajor>> jk(jacobians[0]);
      jk = jp * m;
    }
    if (jacobians[2] != nullptr) {
      Eigen::Matrix<double, 3, 4> dx;
      dx.leftCols<3>() = kPointUnitMm * e.r.transpose();
      dx.col(3) = -(e.r.transpose() * e.c);
      Eigen::Map<Eigen::Matrix<double, 2, 4, Eigen::RowMajor>> jx(jacobians[2]);
      jx = jp * dx;
    }
    return true;
  }

 private:
  const PoseCache& cache_;
  std::size_t shot_;
  Eigen::Vector2d pixel_;
};

}  // namespace relcam::calib
