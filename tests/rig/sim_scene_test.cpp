// The physically modelled scene camera (rig/sim_scene.h): parallax from the optical-centre
// offset, determinism, vignetting, noise and exposure as configured, motion blur, the ground
// truth file, the rig-config keys and the camera plumbing.
#include "relcam/rig/sim_scene.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>

#include "relcam/common/sphere.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/rig_config.h"

namespace relcam::rig {
namespace {

namespace fs = std::filesystem;
using Eigen::Vector2d;
using Eigen::Vector3d;

Environment constantEnv(float v) {
  return [v](const Vector3d&) { return Eigen::Vector3f::Constant(v); };
}

/// One white disc of radius 4 mm at (500, 0, 0) on a black board facing the rig, black beyond.
SceneOptions spotScene(double offset_mm) {
  SceneOptions o;
  o.width = 640;
  o.height = 480;
  o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(60.0));
  o.lens.brown.k1 = -0.05;
  o.lens.brown.k2 = 0.01;
  o.kinematics.camera_offset_mm = {offset_mm, 0.0, 0.0};
  SceneRect board;
  board.centre_mm = {500, 0, 0};
  board.u = Vector3d::UnitY();
  board.v = Vector3d::UnitZ();
  board.half_u_mm = board.half_v_mm = 200;
  board.texture.kind = SceneTexture::Kind::kSpot;
  board.texture.cell_mm = 4.0;
  board.texture.colour = {1, 1, 1};
  o.near.addRect("board", board);
  o.samples_per_axis = 4;
  o.vignetting_cos_power = 0;
  return o;
}

struct Moments {
  Vector2d centroid = Vector2d::Zero();
  Vector2d variance = Vector2d::Zero();
  double sum = 0;
};

Moments moments(const LinearImage& img) {
  Moments m;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const double v = img.at(x, y).x();
      m.sum += v;
      m.centroid += v * Vector2d(x + 0.5, y + 0.5);
    }
  }
  m.centroid /= m.sum;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const double v = img.at(x, y).x();
      m.variance += v * (Vector2d(x + 0.5, y + 0.5) - m.centroid).cwiseAbs2();
    }
  }
  m.variance /= m.sum;
  return m;
}

TEST(SimScene, OpticalCentreOffsetShowsThePredictedParallax) {
  const Vector3d spot(500, 0, 0);
  for (const double offset : {8.0, 0.0}) {
    const SimScene scene(spotScene(offset), constantEnv(0));
    const auto& l = scene.options().lens;
    Vector2d measured[2], with_offset[2], rotation_only[2];
    int k = 0;
    for (const double pan : {-20.0, 20.0}) {
      const LinearImage img = scene.renderLinear({pan, 0.0, {}}, Exposure{}, false);
      measured[k] = moments(img).centroid;
      // Geometry, independently of the renderer: the centre sits `offset` mm out along the
      // optical axis, the view is cameraToWorld(pan, 0, 0).
      const Mat3 r = cameraToWorld(degToRad(pan), 0, 0);
      const Vector3d c = offset * directionFromYawPitch(degToRad(pan), 0);
      with_offset[k] = *l.project(r.transpose() * (spot - c));
      rotation_only[k] = *l.project(r.transpose() * spot);
      EXPECT_LT((measured[k] - with_offset[k]).norm(), 0.05)
          << "offset " << offset << " pan " << pan << ": measured " << measured[k].transpose()
          << " predicted " << with_offset[k].transpose();
      ++k;
    }
    const double parallax =
        ((with_offset[1] - with_offset[0]) - (rotation_only[1] - rotation_only[0])).norm();
    const double seen =
        ((measured[1] - measured[0]) - (rotation_only[1] - rotation_only[0])).norm();
    if (offset > 0) {
      // 8 mm x sin(20 deg) across 500 mm, twice, at f = 554 px: about 6 px.
      EXPECT_GT(parallax, 5.0);
      EXPECT_NEAR(seen, parallax, 0.07);
    } else {
      EXPECT_LT(parallax, 1e-9);
      EXPECT_LT(seen, 0.07);
    }
  }
}

// The dolly carries the head along dolly_direction: the spot 500 mm ahead moves in the image
// as a point seen from the shifted centre does, and the far environment stays where it was.
TEST(SimScene, TheDollyMovesTheOpticalCentreAlongTheRail) {
  const Vector3d spot(500, 0, 0);
  SceneOptions o = spotScene(0.0);
  o.dolly_direction = Vector3d(0, 1, 0);  // sideways: the spot moves across the image
  const SimScene scene(o, constantEnv(0));
  EXPECT_TRUE(scene.pose({0, 0, 50.0}).centre_mm.isApprox(Vector3d(0, 50, 0)));
  EXPECT_TRUE(scene.pose({0, 0, {}}).centre_mm.isZero());
  const auto& l = scene.options().lens;
  const Vector2d at0 = moments(scene.renderLinear({0, 0, 0.0}, Exposure{}, false)).centroid;
  const Vector2d at50 = moments(scene.renderLinear({0, 0, 50.0}, Exposure{}, false)).centroid;
  const Vector2d want50 = *l.project(spot - Vector3d(0, 50, 0));
  EXPECT_LT((at50 - want50).norm(), 0.05) << at50.transpose() << " against " << want50.transpose();
  // 50 mm across 500 mm at f = 554 px: about 55 px, to the right (y is left).
  EXPECT_GT(at50.x() - at0.x(), 50.0);
  EXPECT_NEAR(at50.y(), at0.y(), 0.05);
  // Far away nothing moves: an environment of one bright direction, seen from both stops.
  const Vector3d star = directionFromYawPitch(degToRad(10.0), degToRad(5.0));
  SceneOptions far = o;
  far.near = {};
  const SimScene sky(far, [&](const Vector3d& d) {
    return Eigen::Vector3f::Constant(d.dot(star) > std::cos(degToRad(0.5)) ? 1.0f : 0.0f);
  });
  const Vector2d s0 = moments(sky.renderLinear({0, 0, 0.0}, Exposure{}, false)).centroid;
  const Vector2d s50 = moments(sky.renderLinear({0, 0, 50.0}, Exposure{}, false)).centroid;
  EXPECT_LT((s0 - s50).norm(), 1e-9);
  // The noise of a shot at dolly 0 is the noise of a head without a dolly.
  far.read_noise = 0.01;
  const SimScene noisy(far, constantEnv(0.5f));
  EXPECT_EQ(noisy.render({5, 0, 0.0}, {}).data, noisy.render({5, 0, {}}, {}).data);
  EXPECT_NE(noisy.render({5, 0, 0.0}, {}).data, noisy.render({5, 0, 50.0}, {}).data);
}

TEST(SimScene, RenderingIsDeterministic) {
  SceneOptions o;
  o.width = 320;
  o.height = 240;
  o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(70.0));
  o.lens.brown.k1 = -0.2;
  o.kinematics.camera_offset_mm = {8, 0, 3};
  o.near = NearGeometry::defaultRoom();
  o.read_noise = 0.01;
  o.shot_noise = 0.001;
  o.threads = 1;
  const SimScene one(o, {});
  o.threads = 3;
  const SimScene three(o, {});
  const MountPose p{-30.0, -25.0, {}};
  const Frame a = one.render(p, Exposure{}), b = one.render(p, Exposure{}), c = three.render(p, {});
  EXPECT_EQ(a.data, b.data);
  EXPECT_EQ(a.data, c.data) << "the thread count must not change a byte";
  o.noise_seed = 2;
  EXPECT_NE(SimScene(o, {}).render(p, {}).data, a.data);
  EXPECT_NE(one.render({-29.0, -25.0, {}}, {}).data, a.data);
  // The near geometry is in the picture: pan -30 tilt -25 looks at the near sphere and floor.
  const LinearImage clean = one.renderLinear(p, {}, false);
  const LinearImage no_near = SimScene(
                                  [&] {
                                    auto q = o;
                                    q.near = {};
                                    return q;
                                  }(),
                                  {})
                                  .renderLinear(p, {}, false);
  EXPECT_NE(clean.rgb, no_near.rgb);
}

TEST(SimScene, VignettingAndExposureAsConfigured) {
  SceneOptions o;
  o.width = 320;
  o.height = 240;
  o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(70.0));
  o.samples_per_axis = 1;
  o.vignetting_cos_power = 4;
  o.vignetting_poly = {0.1, -0.05, 0.0};
  const SimScene scene(o, constantEnv(0.5f));
  const LinearImage img = scene.renderLinear({0, 0, {}}, Exposure{}, false);
  const double half_diag = 0.5 * std::hypot(320, 240);
  for (const auto& [x, y] : {std::pair{160, 120}, std::pair{0, 0}, std::pair{319, 239},
                             std::pair{300, 30}, std::pair{10, 200}}) {
    const Vector3d ray = *o.lens.unproject({x + 0.5, y + 0.5});
    const double r2 =
        (Vector2d(x + 0.5, y + 0.5) - Vector2d(160, 120)).squaredNorm() / (half_diag * half_diag);
    const double expect = 0.5 * std::pow(ray.x(), 4) * (1 + 0.1 * r2 - 0.05 * r2 * r2);
    EXPECT_NEAR(img.at(x, y).x(), expect, 1e-5) << x << "," << y;
  }
  EXPECT_LT(img.at(0, 0).x(), 0.7 * img.at(160, 120).x());  // cos^4 of 41 degrees: 0.33
  // Exposure scales linearly: time x gain / reference.
  Exposure e;
  e.time_us = 5000;
  e.gain = 1.5;
  const LinearImage dim = scene.renderLinear({0, 0, {}}, e, false);
  EXPECT_NEAR(dim.at(200, 100).y(), 0.75 * img.at(200, 100).y(), 1e-6);
}

TEST(SimScene, NoiseStatisticsAsConfigured) {
  SceneOptions o;
  o.width = 640;
  o.height = 480;
  o.samples_per_axis = 1;
  o.vignetting_cos_power = 0;
  o.read_noise = 0.01;
  o.shot_noise = 1e-4;
  const SimScene scene(o, constantEnv(0.5f));
  const LinearImage img = scene.renderLinear({10, 5, {}}, Exposure{}, true);
  double sum = 0, sum2 = 0, cross = 0;
  const auto n = static_cast<double>(img.rgb.size());
  for (std::size_t k = 0; k < img.rgb.size(); ++k) {
    const double v = img.rgb[k] - 0.5;
    sum += v;
    sum2 += v * v;
    if (k % 3 == 0) cross += v * (img.rgb[k + 1] - 0.5);
  }
  const double sigma = std::sqrt(0.01 * 0.01 + 1e-4 * 0.5);
  EXPECT_NEAR(sum / n, 0.0, 5 * sigma / std::sqrt(n));
  EXPECT_NEAR(std::sqrt(sum2 / n), sigma, 0.01 * sigma);
  EXPECT_LT(std::abs(cross / (n / 3)) / (sigma * sigma), 0.02) << "channels independent";
  // Without noise the same scene is exactly flat.
  const LinearImage flat = scene.renderLinear({10, 5, {}}, Exposure{}, false);
  for (float v : flat.rgb) ASSERT_EQ(v, 0.5f);
  // The 8-bit frame carries the same mean (sRGB decoded).
  const Frame f = scene.render({10, 5, {}}, Exposure{});
  double mean = 0;
  for (auto b : f.data) {
    const double s = b / 255.0;
    mean += s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
  }
  EXPECT_NEAR(mean / static_cast<double>(f.data.size()), 0.5, 0.002);
}

TEST(SimScene, MotionBlurSmearsAlongThePan) {
  SceneOptions o = spotScene(0.0);
  const SimScene sharp(o, constantEnv(0));
  o.blur.pan_deg = 4.0;
  o.blur.samples = 64;
  const SimScene blurred(o, constantEnv(0));
  const Moments a = moments(sharp.renderLinear({0, 0, {}}, {}, false));
  const Moments b = moments(blurred.renderLinear({0, 0, {}}, {}, false));
  // A uniform sweep of w = f * 4 deg adds w^2 / 12 to the horizontal variance.
  const double w = o.lens.brown.fx * degToRad(4.0);
  EXPECT_NEAR(b.variance.x() - a.variance.x(), w * w / 12, 0.05 * w * w / 12);
  EXPECT_NEAR(b.variance.y(), a.variance.y(), 0.15 * a.variance.y());
  EXPECT_LT((b.centroid - a.centroid).norm(), 0.3);
  EXPECT_NEAR(b.sum, a.sum, 0.02 * a.sum);  // the same light, spread out
}

SceneOptions everything() {
  SceneOptions o;
  o.width = 160;
  o.height = 120;
  o.lens = lens::Lens::pinhole(160, 120, degToRad(66.0));
  o.lens.brown.k1 = -0.12;
  o.lens.brown.p2 = 0.0007;
  o.kinematics.camera_offset_mm = {8.5, -0.4, 2.5};
  o.kinematics.pan.offset_deg = 0.3;
  o.kinematics.tilt_axis_nonorthogonality_deg = 0.2;
  o.near = NearGeometry::defaultRoom();
  o.read_noise = 0.003;
  return o;
}

TEST(SimScene, GroundTruthRoundTrips) {
  const SimScene scene(everything(), {});
  const fs::path dir = fs::temp_directory_path() / ("relcam-gt-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto w = CaptureSetWriter::open(dir, {{"name", "t"}}, {{"driver", "sim"}}, {{"kind", "manual"}},
                                  std::chrono::system_clock::now(), false);
  ASSERT_TRUE(w) << w.error().message;
  const std::vector<MountPose> truths{{0.02, -0.01, {}}, {44.97, 30.05, {}}, {-90.1, -60.0, {}}};
  for (std::size_t i = 0; i < truths.size(); ++i) {
    ShotRecord r;
    r.index = i;
    r.commanded = r.reported = {std::round(truths[i].pan_deg), std::round(truths[i].tilt_deg), {}};
    r.truth = truths[i];
    r.time = "2026-01-01T00:00:00.000Z";
    ASSERT_TRUE(w->write(r, scene.render(truths[i], {})));
  }
  ASSERT_TRUE(writeGroundTruth(scene, dir));
  auto g = readGroundTruth(dir);
  ASSERT_TRUE(g) << g.error().message;
  ASSERT_EQ(g->shots.size(), 3u);
  for (std::size_t i = 0; i < truths.size(); ++i) {
    const CameraPose p = scene.pose(truths[i]);
    EXPECT_EQ(g->shots[i].axes.pan_deg, truths[i].pan_deg);
    EXPECT_EQ(g->shots[i].pose.camera_to_world, p.camera_to_world);  // exact through JSON
    EXPECT_EQ(g->shots[i].pose.centre_mm, p.centre_mm);
    EXPECT_NEAR(p.centre_mm.norm(), Vector3d(8.5, -0.4, 2.5).norm(), 1e-9);
    EXPECT_EQ(g->shots[i].file, w->set().shots[i].file);
  }
  // Everything else comes back equal too: the file rewritten from what was read is identical.
  EXPECT_EQ(toJson(*g), toJson(makeGroundTruth(scene, w->set().shots)));
  EXPECT_EQ(g->lens.brown.p2, 0.0007);
  EXPECT_EQ(g->near.objects.size(), scene.options().near.objects.size());
  // A scene rebuilt from the ground truth renders the same bytes.
  SceneOptions o = everything();
  o.lens = g->lens;
  o.kinematics = g->kinematics;
  o.near = g->near;
  EXPECT_EQ(SimScene(o, {}).render(truths[1], {}).data, scene.render(truths[1], {}).data);
  // Damaged files are refused.
  auto j = toJson(*g);
  j["lens"]["model"] = "anamorphic";
  EXPECT_FALSE(groundTruthFromJson(j));
  j = toJson(*g);
  j["shots"][0].erase("centre_mm");
  EXPECT_FALSE(groundTruthFromJson(j));
  fs::remove_all(dir);
}

constexpr const char* kSceneRig = R"(name: sim-scene
mount:
  driver: sim
  settle_ms: 100
  axes:
    pan: {channel: 0, us_per_unit: 5.5556, min: -180, max: 180, min_pulse_us: 490, max_pulse_us: 2510}
    tilt: {channel: 1, us_per_unit: 11.111, min: -90, max: 90, min_pulse_us: 490, max_pulse_us: 2510}
camera:
  driver: sim
  width: 160
  height: 120
  hfov_deg: 70
  sim:
    frame_interval_ms: 33
    scene:
      lens: {model: brown-conrady, k1: -0.15, k2: 0.02, p1: 0.0004}
      kinematics:
        camera_offset_mm: [8, 0, 2]
        pan_servo: {offset_deg: 0.25}
      near: room
      samples_per_axis: 2
      vignetting: {cos_power: 4, poly: [0.05, 0, 0]}
      noise: {read: 0.002, shot: 0.0004, seed: 9}
      motion_blur: {pan_deg: 0, samples: 8}
      threads: 2
)";

TEST(SimScene, RigConfigSelectsTheSceneCamera) {
  auto c = parseRigConfig(kSceneRig, "scene.yaml");
  ASSERT_TRUE(c) << c.error().message;
  ASSERT_TRUE(c->sim_scene);
  EXPECT_EQ(c->sim_scene->lens.brown.k1, -0.15);
  EXPECT_NEAR(c->sim_scene->lens.brown.fx, 80 / std::tan(degToRad(35.0)), 1e-9);
  EXPECT_EQ(c->sim_scene->kinematics.camera_offset_mm[2], 2.0);
  EXPECT_EQ(c->sim_scene->noise_seed, 9u);
  EXPECT_FALSE(c->sim_scene->near.objects.empty());
  EXPECT_EQ(c->toJson()["camera"]["sim_scene"]["near"], "room");
  // Without the scene section the pinhole camera stays.
  std::string plain = kSceneRig;
  plain.resize(plain.find("    scene:"));
  auto p = parseRigConfig(plain, "plain.yaml");
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_FALSE(p->sim_scene);
  // Strict: an unknown key names its line.
  std::string bad = kSceneRig;
  bad.replace(bad.find("      near: room"), 16, "      nearby: room");
  auto e = parseRigConfig(bad, "bad.yaml");
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("bad.yaml:"), std::string::npos) << e.error().message;
  bad = kSceneRig;
  bad.replace(bad.find("model: brown-conrady"), 20, "model: tilt-shift");
  EXPECT_FALSE(parseRigConfig(bad, "bad.yaml"));

  // The rig's camera renders the scene at the mount's true pose.
  ManualClock clock;
  auto rig = makeRig(*c, clock);
  ASSERT_TRUE(rig) << rig.error().message;
  ASSERT_TRUE(rig->scene);
  ASSERT_TRUE(rig->mount->moveTo({30, -10, {}}));
  ASSERT_TRUE(rig->camera->open());
  auto f = rig->camera->capture(clock.now());
  ASSERT_TRUE(f) << f.error().message;
  EXPECT_EQ(f->data, rig->scene->render(rig->sim_mount->truePose(), c->camera.exposure).data);
}

TEST(SimScene, RenderTime1280x720) {
  SceneOptions o;
  o.width = 1280;
  o.height = 720;
  o.lens = lens::Lens::pinhole(o.width, o.height, degToRad(70.0));
  o.lens.brown.k1 = -0.25;
  o.lens.brown.k2 = 0.07;
  o.kinematics.camera_offset_mm = {8, 0, 0};
  o.near = NearGeometry::defaultRoom();
  o.read_noise = 0.002;
  const auto t0 = std::chrono::steady_clock::now();
  o.threads = 1;
  const SimScene one(o, {});
  const auto t1 = std::chrono::steady_clock::now();
  const MountPose p{20, -20, {}};
  // CPU time too: the wall time suffers when the machine is shared.
  const std::clock_t c1 = std::clock();
  const Frame a = one.render(p, {});
  const std::clock_t c2 = std::clock();
  const auto t2 = std::chrono::steady_clock::now();
  o.threads = 2;
  const SimScene two(o, {});
  const auto t3 = std::chrono::steady_clock::now();
  const Frame b = two.render(p, {});
  const auto t4 = std::chrono::steady_clock::now();
  EXPECT_EQ(a.data, b.data);
  auto ms = [](auto d) { return std::chrono::duration<double, std::milli>(d).count(); };
  const double cpu_ms = 1e3 * static_cast<double>(c2 - c1) / CLOCKS_PER_SEC;
  std::printf(
      "1280x720, 2x2 samples, room: ray table %.0f ms; shot %.0f ms wall (%.0f ms CPU) on 1 "
      "thread, %.0f ms wall on 2\n",
      ms(t1 - t0), ms(t2 - t1), cpu_ms, ms(t4 - t3));
  RecordProperty("shot_cpu_ms_1_thread", std::to_string(cpu_ms));
  RecordProperty("shot_ms_1_thread", std::to_string(ms(t2 - t1)));
  RecordProperty("shot_ms_2_threads", std::to_string(ms(t4 - t3)));
}

}  // namespace
}  // namespace relcam::rig
