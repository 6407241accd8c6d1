#pragma once
// Shared fixtures of the stitching tests: a feature-rich procedural far environment (value
// noise on the sphere, optionally a textureless sky), simulated full-sphere captures written as
// capture sets with ground truth, the "calibration" that holds the true model, PSNR.
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "calib_fixtures.h"
#include "relcam/calib/rig_calibration.h"
#include "relcam/calib/stitch.h"
#include "relcam/common/sphere.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/sim_scene.h"

namespace relcam::calib::stitch_fixtures {

namespace fs = std::filesystem;

inline float latticeHash(int x, int y, int z, std::uint32_t seed) {
  std::uint32_t h = seed * 0x9E3779B1u ^ static_cast<std::uint32_t>(x) * 0x85EBCA77u ^
                    static_cast<std::uint32_t>(y) * 0xC2B2AE3Du ^
                    static_cast<std::uint32_t>(z) * 0x27D4EB2Fu;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  h *= 0x297A2D39u;
  h ^= h >> 15;
  return static_cast<float>(h & 0xFFFFFFu) / static_cast<float>(0x1000000);
}

inline float valueNoise(const Eigen::Vector3d& p, std::uint32_t seed) {
  const int x = static_cast<int>(std::floor(p.x())), y = static_cast<int>(std::floor(p.y())),
            z = static_cast<int>(std::floor(p.z()));
  auto s = [](double t) { return t * t * (3 - 2 * t); };
  const double fx = s(p.x() - x), fy = s(p.y() - y), fz = s(p.z() - z);
  double acc = 0;
  for (int k = 0; k < 8; ++k) {
    const int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
    const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * (dz ? fz : 1 - fz);
    acc += w * latticeHash(x + dx, y + dy, z + dz, seed);
  }
  return static_cast<float>(acc);
}

/// Multi-octave value noise on the unit sphere, coloured; with `sky`, every direction above
/// pitch 50 deg is one flat colour (a textureless sky).
inline Eigen::Vector3f noiseEnvironment(const Eigen::Vector3d& d, bool sky) {
  if (sky && d.z() > std::sin(degToRad(50.0))) return {0.55f, 0.65f, 0.85f};
  double n = 0, amp = 0.5, freq = 12.0;
  for (int o = 0; o < 4; ++o) {
    n += amp * valueNoise(d * freq + Eigen::Vector3d(11.3, 5.7, 3.1) * o,
                          7u + static_cast<std::uint32_t>(o));
    amp *= 0.6;
    freq *= 2.0;
  }
  // High contrast (blobs with edges SIFT finds), hue varying slowly.
  const double t = std::clamp((n - 0.3) / 0.4, 0.0, 1.0);
  const double hue = valueNoise(d * 2.0, 99u);
  const float v = static_cast<float>(0.05 + 0.85 * t * t * (3 - 2 * t));
  return {v * static_cast<float>(0.6 + 0.4 * hue), v * 0.85f,
          v * static_cast<float>(1.0 - 0.4 * hue)};
}

struct CaptureSpec {
  std::string name;
  int width = 320;
  int height = 240;
  double hfov_deg = 60.0;
  double overlap = 0.25;
  bool near = false;                 ///< the room (near geometry, 0.5-5 m)
  double pointing_sigma_deg = 0.02;  ///< true axes = commanded + this Gaussian per axis
  bool sky = false;
  std::optional<std::size_t> drop;   ///< a plan shot left out of the set
  std::optional<std::size_t> wrong;  ///< a shot recorded with a wrong commanded pan
  double wrong_deg = 4.0;
  int samples_per_axis = 2;
  std::uint64_t seed = 3;
};

struct Capture {
  fs::path dir;
  RigCalibration calibration;          ///< the true lens and head, as if calibrated perfectly
  std::vector<Eigen::Matrix3d> truth;  ///< per recorded shot, camera -> world
  std::vector<std::size_t> index;      ///< per recorded shot, its plan index
  rig::SceneOptions scene;
  bool sky = false;
};

inline Capture writeCapture(const CaptureSpec& spec) {
  Capture c;
  c.sky = spec.sky;
  rig::SceneOptions o = fixtures::trueScene(spec.near, spec.width, spec.height);
  o.lens = lens::Lens::pinhole(spec.width, spec.height, degToRad(spec.hfov_deg));
  o.lens.brown.k1 = -0.18;
  o.lens.brown.k2 = 0.04;
  o.lens.brown.p1 = 0.0006;
  o.lens.brown.p2 = -0.0004;
  o.samples_per_axis = spec.samples_per_axis;
  o.read_noise = 0.002;
  o.shot_noise = 0.0004;
  o.threads = 2;
  c.scene = o;
  const bool sky = spec.sky;
  const rig::SimScene scene(o,
                            [sky](const Eigen::Vector3d& d) { return noiseEnvironment(d, sky); });
  c.dir =
      fs::temp_directory_path() / ("relcam-stitch-" + spec.name + "-" + std::to_string(getpid()));
  fs::remove_all(c.dir);
  rig::PlanRequest req;
  req.hfov_deg = spec.hfov_deg;
  req.vfov_deg = rig::verticalFov(spec.hfov_deg, spec.width, spec.height);
  req.overlap = spec.overlap;
  auto plan = rig::CapturePlan::make(req);
  if (!plan) return c;
  auto w = rig::CaptureSetWriter::open(c.dir, {{"name", "sim-scene"}},
                                       {{"driver", "sim"},
                                        {"width", spec.width},
                                        {"height", spec.height},
                                        {"hfov_deg", spec.hfov_deg}},
                                       plan->toJson(), std::chrono::system_clock::now(), false);
  if (!w) return c;
  std::mt19937_64 rng(spec.seed);
  std::normal_distribution<double> noise(0.0, spec.pointing_sigma_deg);
  for (const auto& s : plan->shots()) {
    const rig::MountPose cmd{s.yaw_deg, s.pitch_deg, {}};
    const rig::MountPose truth{cmd.pan_deg + noise(rng), cmd.tilt_deg + noise(rng), {}};
    if (spec.drop && *spec.drop == s.index) continue;
    rig::ShotRecord r;
    r.index = s.index;
    r.commanded = r.reported = cmd;
    if (spec.wrong && *spec.wrong == s.index) r.commanded.pan_deg += spec.wrong_deg;
    r.truth = truth;
    r.time = "2026-01-01T00:00:00.000Z";
    if (!w->write(r, scene.render(truth, {}))) return c;
    c.truth.push_back(scene.pose(truth).camera_to_world);
    c.index.push_back(s.index);
  }
  (void)w->finish();
  (void)rig::writeGroundTruth(scene, c.dir);
  RigCalibration& cal = c.calibration;
  cal.width = spec.width;
  cal.height = spec.height;
  cal.lens = o.lens;
  cal.lens_free = defaultLensFree(o.lens.model);
  cal.kinematics = o.kinematics;
  cal.kinematics_free = defaultKinematicsFree();
  return c;
}

/// Rotation errors (deg) of the stitch against the truth, per recorded shot.
inline std::vector<double> rotationErrors(const StitchResult& r, const Capture& c) {
  std::vector<double> e;
  for (std::size_t i = 0; i < r.shots.size() && i < c.truth.size(); ++i) {
    e.push_back(rotationAngleDeg(r.shots[i].rotation, c.truth[i]));
  }
  return e;
}

/// The common rotation of the stitch against the truth (deg): the mean over shots of
/// log(R_est R_true^T) in the world frame. Images of a far scene cannot tell it (it is the gauge,
/// set by the priors on the commanded angles), so its floor is the mean pointing noise.
inline Eigen::Vector3d commonRotation(const StitchResult& r, const Capture& c) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t k = 0;
  for (std::size_t i = 0; i < r.shots.size() && i < c.truth.size(); ++i, ++k) {
    const Eigen::AngleAxisd aa(r.shots[i].rotation * c.truth[i].transpose());
    sum += aa.angle() * aa.axis();
  }
  return k ? Eigen::Vector3d(sum / static_cast<double>(k) * 180.0 / 3.14159265358979323846)
           : Eigen::Vector3d::Zero();
}

/// Rotation errors (deg) per shot with the common rotation removed: the registration's own
/// error, what seams and ghosting show.
inline std::vector<double> alignedErrors(const StitchResult& r, const Capture& c) {
  const Eigen::Vector3d g = commonRotation(r, c) * 3.14159265358979323846 / 180.0;
  const Eigen::Matrix3d inv = g.norm() > 0
                                  ? Eigen::Matrix3d(Eigen::AngleAxisd(-g.norm(), g.normalized()))
                                  : Eigen::Matrix3d::Identity();
  std::vector<double> e;
  for (std::size_t i = 0; i < r.shots.size() && i < c.truth.size(); ++i) {
    e.push_back(rotationAngleDeg(inv * r.shots[i].rotation, c.truth[i]));
  }
  return e;
}

struct Psnr {
  double all = 0, caps = 0, band = 0;  ///< whole sphere, |pitch| > 60 deg, |pitch| <= 60 deg
};

/// PSNR (peak 1) of the panorama's covered pixels against the far environment, weighted by
/// solid angle.
inline Psnr panoramaPsnr(const Panorama& p, bool sky) {
  double se[3] = {0, 0, 0}, w[3] = {0, 0, 0};
  for (int y = 0; y < p.height; ++y) {
    const double pitch = (0.5 - (y + 0.5) / p.height) * 3.14159265358979323846;
    const double cw = std::cos(pitch);
    const int part = std::abs(pitch) > degToRad(60.0) ? 1 : 2;
    for (int x = 0; x < p.width; ++x) {
      const float* px = p.rgba.data() + 4 * (static_cast<std::size_t>(y) * p.width + x);
      if (px[3] < 0.5f) continue;
      const Eigen::Vector3f t =
          noiseEnvironment(directionFromEquirect((x + 0.5) / p.width, (y + 0.5) / p.height), sky);
      double e = 0;
      for (int ch = 0; ch < 3; ++ch) e += (px[ch] - t[ch]) * (px[ch] - t[ch]) / 3.0;
      se[0] += cw * e;
      w[0] += cw;
      se[part] += cw * e;
      w[part] += cw;
    }
  }
  auto db = [](double s, double wt) { return wt > 0 ? -10.0 * std::log10(s / wt) : 0.0; };
  return {db(se[0], w[0]), db(se[1], w[1]), db(se[2], w[2])};
}

}  // namespace relcam::calib::stitch_fixtures
