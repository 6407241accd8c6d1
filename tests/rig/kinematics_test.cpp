// The head's kinematic model (rig/kinematics.h): the identity case against common/sphere.h,
// the sign and size of each parameter's effect, the parameter vector, JSON and YAML.
#include "relcam/rig/kinematics.h"

#include <gtest/gtest.h>

#include <unsupported/Eigen/AutoDiff>

#include "relcam/common/sphere.h"
#include "relcam/common/yaml.h"

namespace relcam::rig {
namespace {

using Eigen::Vector3d;

Vector3d opticalAxis(const CameraPose& p) { return p.camera_to_world.col(0); }

TEST(Kinematics, IdentityIsTheNominalModel) {
  const Kinematics k;
  for (double pan = -180; pan <= 180; pan += 22.5) {
    for (double tilt = -90; tilt <= 90; tilt += 15) {
      const CameraPose p = cameraPose(k, pan, tilt);
      const Mat3 expect = cameraToWorld(degToRad(pan), degToRad(tilt), 0.0);
      EXPECT_LT((p.camera_to_world - expect).norm(), 1e-14) << pan << " " << tilt;
      EXPECT_LT(p.centre_mm.norm(), 1e-15);
    }
  }
}

TEST(Kinematics, OpticalCentreOffsetCirclesThePanAxis) {
  Kinematics k;
  k.camera_offset_mm = {8.0, 0.0, 0.0};  // 8 mm in front of the axes
  for (double pan = -180; pan <= 180; pan += 10) {
    const CameraPose p = cameraPose(k, pan, 0.0);
    EXPECT_NEAR(p.centre_mm.norm(), 8.0, 1e-12);
    EXPECT_NEAR(p.centre_mm.z(), 0.0, 1e-12);
    // The centre stays on the optical axis, 8 mm out: it moves with the view direction.
    EXPECT_LT((p.centre_mm - 8.0 * directionFromYawPitch(degToRad(pan), 0)).norm(), 1e-12);
  }
  // Panning right (positive) moves it to the right: -y.
  EXPECT_NEAR(cameraPose(k, 90.0, 0.0).centre_mm.y(), -8.0, 1e-12);
  // Tilting up lifts it: at tilt 90 it is 8 mm above the origin.
  EXPECT_LT((cameraPose(k, 37.0, 90.0).centre_mm - Vector3d(0, 0, 8)).norm(), 1e-12);
  // An offset along the tilt axis (left) turns with pan but not with tilt.
  k.camera_offset_mm = {0.0, 5.0, 0.0};
  for (double tilt : {-60.0, 0.0, 45.0}) {
    EXPECT_LT((cameraPose(k, 0.0, tilt).centre_mm - Vector3d(0, 5, 0)).norm(), 1e-12);
  }
  // The offset does not turn the view.
  EXPECT_LT(
      (cameraPose(k, 30.0, 20.0).camera_to_world - cameraToWorld(degToRad(30.0), degToRad(20.0), 0))
          .norm(),
      1e-14);
}

TEST(Kinematics, TiltAxisOffsetTurnsWithPanOnly) {
  Kinematics k;
  k.tilt_axis_offset_mm = 5.0;
  for (double tilt : {-90.0, -30.0, 0.0, 60.0}) {
    EXPECT_LT((cameraPose(k, 0.0, tilt).centre_mm - Vector3d(5, 0, 0)).norm(), 1e-12);
    EXPECT_LT((cameraPose(k, 180.0, tilt).centre_mm - Vector3d(-5, 0, 0)).norm(), 1e-12);
  }
  // With a camera offset too, the two add at tilt 0 and separate as the tilt turns.
  k.camera_offset_mm = {3.0, 0.0, 0.0};
  EXPECT_NEAR(cameraPose(k, 0.0, 0.0).centre_mm.x(), 8.0, 1e-12);
  EXPECT_LT((cameraPose(k, 0.0, 90.0).centre_mm - Vector3d(5, 0, 3)).norm(), 1e-12);
}

TEST(Kinematics, ServoCorrections) {
  Kinematics k;
  k.pan.offset_deg = 1.5;
  k.tilt.offset_deg = -0.75;
  YawPitch yp = yawPitchFromDirection(opticalAxis(cameraPose(k, 20.0, 10.0)));
  EXPECT_NEAR(radToDeg(yp.yaw), 21.5, 1e-12);
  EXPECT_NEAR(radToDeg(yp.pitch), 9.25, 1e-12);
  k = {};
  k.pan.scale = 1.01;
  k.pan.quadratic_per_deg = 1e-4;
  yp = yawPitchFromDirection(opticalAxis(cameraPose(k, 50.0, 0.0)));
  EXPECT_NEAR(radToDeg(yp.yaw), 50.5 + 0.25, 1e-12);
  yp = yawPitchFromDirection(opticalAxis(cameraPose(k, -50.0, 0.0)));
  EXPECT_NEAR(radToDeg(yp.yaw), -50.5 + 0.25, 1e-12);
}

TEST(Kinematics, AxisErrors) {
  // Tilt axis not perpendicular to the pan axis by d: no effect at tilt 0; looking straight up
  // the view leans by d toward the right (-y).
  Kinematics k;
  k.tilt_axis_nonorthogonality_deg = 2.0;
  EXPECT_LT((opticalAxis(cameraPose(k, 0.0, 0.0)) - Vector3d::UnitX()).norm(), 1e-15);
  Vector3d up = opticalAxis(cameraPose(k, 0.0, 90.0));
  EXPECT_NEAR(radToDeg(angleBetween(up, Vector3d::UnitZ())), 2.0, 1e-12);
  EXPECT_LT(up.y(), 0.0);
  // Pan axis leaning toward +x by l: at pan 0 nothing changes, at pan 90 the horizon tilts up
  // by asin(sin l cos l).
  k = {};
  k.pan_axis_tilt_deg = {1.0, 0.0};
  EXPECT_LT((opticalAxis(cameraPose(k, 0.0, 0.0)) - Vector3d::UnitX()).norm(), 1e-15);
  const double l = degToRad(1.0);
  EXPECT_NEAR(yawPitchFromDirection(opticalAxis(cameraPose(k, 90.0, 0.0))).pitch,
              std::asin(std::sin(l) * std::cos(l)), 1e-13);
  // Leaning toward +y (left): the pan circle rises on the right, so at pan 90 (toward -y) the
  // view is raised by l, and at pan -90 lowered.
  k.pan_axis_tilt_deg = {0.0, 1.0};
  EXPECT_NEAR(yawPitchFromDirection(opticalAxis(cameraPose(k, 90.0, 0.0))).pitch, l, 1e-13);
  EXPECT_NEAR(yawPitchFromDirection(opticalAxis(cameraPose(k, -90.0, 0.0))).pitch, -l, 1e-13);
  EXPECT_NEAR(panAxis(k).norm(), 1.0, 1e-15);
}

TEST(Kinematics, MountRotationComposesOnTheCameraSide) {
  Kinematics k;
  k.camera_mount_deg = {0.4, -0.3, 2.0};
  for (double pan : {-120.0, 0.0, 75.0}) {
    for (double tilt : {-45.0, 0.0, 80.0}) {
      const Mat3 expect = cameraToWorld(degToRad(pan), degToRad(tilt), 0) *
                          cameraToWorld(degToRad(0.4), degToRad(-0.3), degToRad(2.0));
      EXPECT_LT((cameraPose(k, pan, tilt).camera_to_world - expect).norm(), 1e-14);
    }
  }
  // Positive roll turns the image's up vector (camera z) toward its right (-y).
  k.camera_mount_deg = {0, 0, 5.0};
  EXPECT_LT(cameraPose(k, 0.0, 0.0).camera_to_world.col(2).y(), -0.08);
}

Kinematics everything() {
  Kinematics k;
  k.pan_axis_tilt_deg = {0.05, -0.08};
  k.tilt_axis_offset_mm = 1.7;
  k.tilt_axis_nonorthogonality_deg = 0.3;
  k.camera_offset_mm = {8.2, -0.6, 4.1};
  k.camera_mount_deg = {0.35, -0.21, 0.9};
  k.pan = {0.12, 1.003, -2e-6};
  k.tilt = {-0.4, 0.998, 5e-6};
  return k;
}

TEST(Kinematics, ParameterVectorJsonAndYaml) {
  const Kinematics k = everything();
  std::array<double, Kinematics::kParams> v{};
  k.toArray(v.data());
  EXPECT_EQ(v[Kinematics::kCameraOffsetZ], 4.1);
  EXPECT_EQ(v[Kinematics::kTiltScale], 0.998);
  const Kinematics back = Kinematics::fromArray(v.data());
  EXPECT_LT((cameraPose(back, 33.0, -12.0).centre_mm - cameraPose(k, 33.0, -12.0).centre_mm).norm(),
            1e-15);

  auto j = kinematicsFromJson(nlohmann::json::parse(toJson(k).dump()));
  ASSERT_TRUE(j) << j.error().message;
  std::array<double, Kinematics::kParams> w{};
  j->toArray(w.data());
  EXPECT_EQ(v, w);  // exact: JSON doubles round-trip
  nlohmann::json bad = toJson(k);
  bad["extra"] = 1;
  EXPECT_FALSE(kinematicsFromJson(bad));
  bad = toJson(k);
  bad.erase("tilt_servo");
  EXPECT_FALSE(kinematicsFromJson(bad));
  bad = toJson(k);
  bad["camera_offset_mm"] = {1, 2};
  EXPECT_FALSE(kinematicsFromJson(bad));

  auto node = yaml::parseString(
      "camera_offset_mm: [8, 0, 3]\npan_servo: {offset_deg: 0.5}\ntilt_axis_offset_mm: 2\n",
      "k.yaml");
  ASSERT_TRUE(node);
  auto y = parseKinematics(*node);
  ASSERT_TRUE(y) << y.error().message;
  EXPECT_EQ(y->camera_offset_mm[2], 3.0);
  EXPECT_EQ(y->pan.offset_deg, 0.5);
  EXPECT_EQ(y->pan.scale, 1.0);
  EXPECT_EQ(y->tilt_axis_offset_mm, 2.0);
  node = yaml::parseString("camera_offset_mm: [8, 0]\n", "k.yaml");
  ASSERT_TRUE(node);
  auto e = parseKinematics(*node);
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("k.yaml:1:"), std::string::npos) << e.error().message;
  node = yaml::parseString("camera_ofset_mm: [8, 0, 0]\n", "k.yaml");
  ASSERT_TRUE(node);
  EXPECT_FALSE(parseKinematics(*node));
}

TEST(Kinematics, DifferentiableWithAutoDiff) {
  using Ad = Eigen::AutoDiffScalar<Eigen::Matrix<double, Kinematics::kParams, 1>>;
  const Kinematics k = everything();
  std::array<double, Kinematics::kParams> v{};
  k.toArray(v.data());
  std::array<Ad, Kinematics::kParams> va;
  for (int i = 0; i < Kinematics::kParams; ++i) {
    va[static_cast<std::size_t>(i)] = Ad(v[static_cast<std::size_t>(i)], Kinematics::kParams, i);
  }
  const auto ka = KinematicParams<Ad>::fromArray(va.data());
  const auto pa = cameraPose(ka, Ad(40.0), Ad(-25.0));
  const CameraPose p = cameraPose(k, 40.0, -25.0);
  for (int i = 0; i < Kinematics::kParams; ++i) {
    const double h = 1e-6;
    auto q = v;
    q[static_cast<std::size_t>(i)] += h;
    const CameraPose up = cameraPose(Kinematics::fromArray(q.data()), 40.0, -25.0);
    q[static_cast<std::size_t>(i)] -= 2 * h;
    const CameraPose dn = cameraPose(Kinematics::fromArray(q.data()), 40.0, -25.0);
    for (int r = 0; r < 3; ++r) {
      EXPECT_NEAR(pa.centre_mm[r].value(), p.centre_mm[r], 1e-12);
      EXPECT_NEAR(pa.centre_mm[r].derivatives()[i], (up.centre_mm[r] - dn.centre_mm[r]) / (2 * h),
                  1e-5)
          << "parameter " << i;
      EXPECT_NEAR(pa.camera_to_world(r, 0).derivatives()[i],
                  (up.camera_to_world(r, 0) - dn.camera_to_world(r, 0)) / (2 * h), 1e-6)
          << "parameter " << i;
    }
  }
}

}  // namespace
}  // namespace relcam::rig
