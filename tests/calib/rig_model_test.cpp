// The rig calibration's residual (calib/rig_model.h): zero at the truth, sensitive to the
// optical-centre offset only through near points, and differentiated correctly by Ceres.
#include "relcam/calib/rig_model.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "calib_fixtures.h"
#include "relcam/calib/rig_cost.h"

namespace relcam::calib {
namespace {

using fixtures::planAxes;
using fixtures::trueScene;

std::array<double, 2> residual(const rig::Kinematics& k, const lens::Lens& l, const ShotAxes& s,
                               const Observation& o, const Eigen::Vector4d& point) {
  std::array<double, kKinParams> kin;
  k.toArray(kin.data());
  const auto la = lensToArray(l);
  const Eigen::Vector4d p = point.normalized();
  std::array<double, 2> r{1e9, 1e9};
  const RigReprojection<lens::BrownConrady> f{s.pan_cmd_deg, s.tilt_cmd_deg, o.pixel.x(),
                                              o.pixel.y()};
  EXPECT_TRUE(f(kin.data(), la.data(), p.data(), r.data()));
  return r;
}

TEST(RigModel, ResidualIsZeroAtTheTruth) {
  const rig::SimScene scene(trueScene(), {});
  SyntheticOptions so;
  so.points = 400;
  so.pixel_sigma = 0.0;
  const SyntheticCapture cap = synthesizeObservations(scene, planAxes(), so);
  ASSERT_GT(cap.input.observations.size(), 500u);
  ASSERT_GT(cap.near_tracks, 50u);
  double worst = 0;
  for (const auto& o : cap.input.observations) {
    const auto r = residual(scene.options().kinematics, scene.options().lens,
                            cap.input.shots[o.shot], o, cap.points[o.track]);
    worst = std::max({worst, std::abs(r[0]), std::abs(r[1])});
  }
  EXPECT_LT(worst, 1e-8);
}

TEST(RigModel, OffsetMovesNearPointsOnly) {
  const rig::SimScene scene(trueScene(), {});
  SyntheticOptions so;
  so.points = 400;
  so.pixel_sigma = 0.0;
  const SyntheticCapture cap = synthesizeObservations(scene, planAxes(), so);
  rig::Kinematics moved = scene.options().kinematics;
  moved.camera_offset_mm = {0.0, 0.0, 0.0};
  double near_max = 0, far_max = 0;
  for (const auto& o : cap.input.observations) {
    const auto r =
        residual(moved, scene.options().lens, cap.input.shots[o.shot], o, cap.points[o.track]);
    const double n = std::hypot(r[0], r[1]);
    (cap.points[o.track][3] > 0 ? near_max : far_max) =
        std::max(cap.points[o.track][3] > 0 ? near_max : far_max, n);
  }
  EXPECT_GT(near_max, 1.0);  // 8 mm at 0.5-5 m: pixels of parallax
  EXPECT_LT(far_max, 1e-8);  // points at infinity do not see where the centre is
}

TEST(RigModel, AutomaticDerivativesMatchCentralDifferences) {
  const rig::SceneOptions o = trueScene();
  const RigReprojection<lens::BrownConrady> f{35.0, -20.0, 300.0, 200.0};
  std::array<double, kKinParams> kin;
  o.kinematics.toArray(kin.data());
  auto la = lensToArray(o.lens);
  // A near point in front of that shot.
  const rig::CameraPose pose = rig::cameraPose(o.kinematics, 35.0, -20.0);
  const Eigen::Vector3d x =
      (pose.centre_mm +
       900.0 * (pose.camera_to_world * Eigen::Vector3d(1, 0.1, -0.05).normalized())) /
      kPointUnitMm;
  Eigen::Vector4d p(x.x(), x.y(), x.z(), 1.0);
  p.normalize();
  ceres::AutoDiffCostFunction<RigReprojection<lens::BrownConrady>, 2, kKinParams, 9, 4> cost(
      new RigReprojection<lens::BrownConrady>(f));
  const double* params[3] = {kin.data(), la.data(), p.data()};
  double r[2];
  std::array<double, 2 * kKinParams> jk;
  std::array<double, 2 * 9> jl;
  std::array<double, 2 * 4> jp;
  double* jac[3] = {jk.data(), jl.data(), jp.data()};
  ASSERT_TRUE(cost.Evaluate(params, r, jac));
  auto central = [&](double* block, int i, int row, double h) {
    const double keep = block[i];
    double rp[2], rm[2];
    block[i] = keep + h;
    EXPECT_TRUE(f(kin.data(), la.data(), p.data(), rp));
    block[i] = keep - h;
    EXPECT_TRUE(f(kin.data(), la.data(), p.data(), rm));
    block[i] = keep;
    return (rp[row] - rm[row]) / (2 * h);
  };
  for (int row = 0; row < 2; ++row) {
    for (int i = 0; i < kKinParams; ++i) {
      const double h =
          i == rig::Kinematics::kPanQuadratic || i == rig::Kinematics::kTiltQuadratic ? 1e-9 : 1e-6;
      const double num = central(kin.data(), i, row, h);
      EXPECT_NEAR(jk[static_cast<std::size_t>(row * kKinParams + i)], num,
                  1e-5 * (1 + std::abs(num)))
          << "kinematic parameter " << kinematicParamNames()[static_cast<std::size_t>(i)];
    }
    for (int i = 0; i < 9; ++i) {
      const double num = central(la.data(), i, row, 1e-6);
      EXPECT_NEAR(jl[static_cast<std::size_t>(row * 9 + i)], num, 1e-4 * (1 + std::abs(num)));
    }
    for (int i = 0; i < 4; ++i) {
      const double num = central(p.data(), i, row, 1e-8);
      EXPECT_NEAR(jp[static_cast<std::size_t>(row * 4 + i)], num, 1e-4 * (1 + std::abs(num)));
    }
  }
  // And the offset matters for this near point.
  EXPECT_GT(std::abs(jk[rig::Kinematics::kCameraOffsetX]) +
                std::abs(jk[kKinParams + rig::Kinematics::kCameraOffsetY]),
            0.01);
}

}  // namespace
}  // namespace relcam::calib

namespace relcam::calib {
namespace {

TEST(RigModel, CachedAnalyticCostMatchesAutodiff) {
  const rig::SceneOptions o = fixtures::trueScene();
  std::array<double, kKinParams> kin;
  o.kinematics.toArray(kin.data());
  auto la = lensToArray(o.lens);
  const std::vector<ShotAxes> shots{{35.0, -20.0}, {-120.0, 60.0}};
  PoseCache cache(kin.data(), shots);
  for (std::size_t s = 0; s < shots.size(); ++s) {
    const rig::CameraPose pose =
        rig::cameraPose(o.kinematics, shots[s].pan_cmd_deg, shots[s].tilt_cmd_deg);
    for (const double depth : {700.0, 1e12}) {
      const Eigen::Vector3d dir =
          (pose.camera_to_world * Eigen::Vector3d(1, 0.2, -0.1)).normalized();
      const Eigen::Vector3d x = pose.centre_mm + depth * dir;
      Eigen::Vector4d p;
      p << x.normalized(), kPointUnitMm / x.norm();
      const Eigen::Vector2d pixel(250.0, 300.0);
      ShotReprojectionCost<lens::BrownConrady> analytic(cache, s, pixel);
      ceres::AutoDiffCostFunction<RigReprojection<lens::BrownConrady>, 2, kKinParams, 9, 4> autod(
          new RigReprojection<lens::BrownConrady>{shots[s].pan_cmd_deg, shots[s].tilt_cmd_deg,
                                                  pixel.x(), pixel.y()});
      const double* params[3] = {kin.data(), la.data(), p.data()};
      std::array<double, 2> ra, rb;
      std::array<double, 2 * kKinParams> ka, kb;
      std::array<double, 18> lja, ljb;
      std::array<double, 8> pa, pb;
      double* ja[3] = {ka.data(), lja.data(), pa.data()};
      double* jb[3] = {kb.data(), ljb.data(), pb.data()};
      ASSERT_TRUE(analytic.Evaluate(params, ra.data(), ja));
      ASSERT_TRUE(autod.Evaluate(params, rb.data(), jb));
      for (int i = 0; i < 2; ++i) EXPECT_NEAR(ra[i], rb[i], 1e-9);
      for (std::size_t i = 0; i < ka.size(); ++i)
        EXPECT_NEAR(ka[i], kb[i], 1e-7 * (1 + std::abs(kb[i])));
      for (std::size_t i = 0; i < lja.size(); ++i)
        EXPECT_NEAR(lja[i], ljb[i], 1e-7 * (1 + std::abs(ljb[i])));
      for (std::size_t i = 0; i < pa.size(); ++i)
        EXPECT_NEAR(pa[i], pb[i], 1e-7 * (1 + std::abs(pb[i])));
    }
  }
}

}  // namespace
}  // namespace relcam::calib
