#pragma once
// The physically modelled simulated camera: a shot is rendered by tracing each pixel's rays
// from the TRUE optical centre (the head's kinematic model with ground-truth parameters, fed by
// SimMount's true axis angles) through the TRUE lens model (common/lens.h). A ray first meets
// the near geometry (textured rectangles, boxes and spheres at 0.5-5 m, so that an
// optical-centre offset shows as parallax) and otherwise samples the far environment by
// direction (a function: rig/ does not depend on render/; a caller may bind
// render::PanoramaSource::sample or a synthetic function).
//
// Image formation, per pixel: n x n stratified samples (box filter) of the scene radiance,
// times vignetting cos^p(theta) (1 + a1 r^2 + a2 r^4 + a3 r^6) (theta the ray's angle from the
// optical axis, r the distance from the principal point over the half diagonal), times the
// exposure scale time_us * gain / reference_exposure_us, plus Gaussian sensor noise of variance
// read^2 + shot * signal (full-scale units), clipped to [0, 1] and encoded as 8-bit sRGB.
// Motion blur (optional): the shot integrates uniformly over axis angles from pose - blur/2 to
// pose + blur/2, each sample at its own time.
//
// Determinism: the image is a pure function of the options, the environment and the axis
// angles. Noise is drawn from a counter-based hash of (noise seed, axis angles, dolly position,
// pixel), so it
// does not depend on the thread count or on the order shots are taken.
//
// Units: millimetres in the world frame of common/sphere.h (x forward, y left, z up), origin at
// the head's axes (rig/kinematics.h).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/lens.h"
#include "relcam/rig/camera.h"
#include "relcam/rig/capture_set.h"
#include "relcam/rig/kinematics.h"
#include "relcam/rig/mount.h"
#include "relcam/rig/sim_camera.h"

namespace relcam::rig {

/// Surface pattern of near geometry. kChecker: cells of `cell_mm`, alternating dark and light,
/// each cell's brightness and tint varied by a hash of (seed, cell) so that corners are
/// distinguishable. kSpot: a disc of radius `cell_mm` of `colour` at the rectangle's centre,
/// black elsewhere (for tests that locate one point).
struct SceneTexture {
  enum class Kind { kChecker, kSpot };
  Kind kind = Kind::kChecker;
  double cell_mm = 100.0;
  Eigen::Vector3f colour{0.8f, 0.8f, 0.8f};
  std::uint64_t seed = 1;
};

/// A textured rectangle: centre + s u + t v for |s| <= half_u_mm, |t| <= half_v_mm (u, v unit
/// and perpendicular). Seen from both sides.
struct SceneRect {
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitY();
  Eigen::Vector3d v = Eigen::Vector3d::UnitZ();
  double half_u_mm = 100.0;
  double half_v_mm = 100.0;
  SceneTexture texture;
};

struct SceneSphere {
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();
  double radius_mm = 100.0;
  SceneTexture texture;  ///< a solid (3D) checker of cell_mm
};

/// A group of rectangles with a bounding sphere (a box is six), tested as one.
struct SceneObject {
  std::string name;
  std::vector<SceneRect> faces;
};

struct NearGeometry {
  std::vector<SceneObject> objects;
  std::vector<SceneSphere> spheres;

  /// An axis-aligned box turned by `yaw_deg` about the vertical through its centre.
  void addBox(std::string name, const Eigen::Vector3d& centre_mm, const Eigen::Vector3d& size_mm,
              double yaw_deg, const SceneTexture& texture);
  void addRect(std::string name, const SceneRect& rect);
  /// The built-in room: a floor 1.2 m below the axes, boxes and spheres from 0.5 m to 5 m,
  /// a wall behind.
  static NearGeometry defaultRoom();

  struct Hit {
    double t = 0;  ///< distance along the unit ray, mm
    Eigen::Vector3f albedo = Eigen::Vector3f::Zero();
    double cos_incidence = 1;  ///< |n . d|
  };
  /// Nearest hit of the ray origin + t dir (dir unit, t > 0).
  [[nodiscard]] std::optional<Hit> intersect(const Eigen::Vector3d& origin,
                                             const Eigen::Vector3d& dir) const;

  [[nodiscard]] nlohmann::json toJson() const;
  [[nodiscard]] static Expected<NearGeometry> fromJson(const nlohmann::json& j);

  // Derived, filled by addBox/addRect/fromJson/finalise(): bounding spheres of the objects
  // and the faces' normals u x v.
  std::vector<Eigen::Vector4d> bounds;  ///< centre xyz, radius
  std::vector<std::vector<Eigen::Vector3d>> normals;
  /// Recomputes the derived data after editing `objects` directly.
  void finalise();
};

struct MotionBlur {
  double pan_deg = 0.0;   ///< total pan swept during the exposure
  double tilt_deg = 0.0;  ///< total tilt swept
  int samples = 16;       ///< time samples per pixel (at least the antialiasing samples)
  [[nodiscard]] bool enabled() const { return pan_deg != 0.0 || tilt_deg != 0.0; }
};

struct SceneOptions {
  int width = 640;
  int height = 480;
  lens::Lens lens = lens::Lens::pinhole(640, 480, 60.0 * 3.14159265358979323846 / 180.0);
  Kinematics kinematics;
  /// The dolly rail in the world frame (unit): a dolly position of d mm moves the whole head,
  /// and so the optical centre, by d * dolly_direction. Along world x (forward) by default.
  Eigen::Vector3d dolly_direction = Eigen::Vector3d::UnitX();
  NearGeometry near;
  int samples_per_axis = 2;  ///< antialiasing: n x n per pixel
  double vignetting_cos_power = 4.0;
  std::array<double, 3> vignetting_poly{0.0, 0.0, 0.0};
  double read_noise = 0.0;  ///< sigma, full scale = 1
  double shot_noise = 0.0;  ///< variance per unit signal
  std::uint64_t noise_seed = 1;
  MotionBlur blur;
  double reference_exposure_us = 10000.0;  ///< exposure mapping radiance 1 to full scale
  int threads = 0;                         ///< 0 = std::thread::hardware_concurrency()

  /// Every option (lens, kinematics, near geometry, image formation) as JSON.
  [[nodiscard]] nlohmann::json toJson() const;
};

/// Linear RGB, rows top first, 3 floats per pixel.
struct LinearImage {
  int width = 0;
  int height = 0;
  std::vector<float> rgb;
  [[nodiscard]] Eigen::Vector3f at(int x, int y) const {
    const auto k = 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                        static_cast<std::size_t>(x));
    return {rgb[k], rgb[k + 1], rgb[k + 2]};
  }
};

class SimScene {
 public:
  /// `far` colours the rays that miss the near geometry (linear RGB); empty = defaultEnvironment.
  SimScene(SceneOptions options, Environment far);

  [[nodiscard]] const SceneOptions& options() const { return options_; }
  /// The camera's true pose for the head's true axis angles (and dolly position).
  [[nodiscard]] CameraPose pose(const MountPose& axes) const;
  /// Where a world point (mm) appears in the image, by the true pose and lens.
  [[nodiscard]] std::optional<Eigen::Vector2d> projectWorld(const MountPose& axes,
                                                            const Eigen::Vector3d& world_mm) const;

  /// The shot before noise and quantisation when `noise` is false; with it, noisy and clipped.
  [[nodiscard]] LinearImage renderLinear(const MountPose& axes, const Exposure& exposure,
                                         bool noise = true) const;
  /// The shot as the camera delivers it (rgb8, sRGB).
  [[nodiscard]] Frame render(const MountPose& axes, const Exposure& exposure) const;

 private:
  void buildRayTable();

  SceneOptions options_;
  Environment far_;
  /// Camera-frame unit rays at the pixel corners ((W+1) x (H+1)); NaN where the lens has none.
  std::vector<Eigen::Vector3f> corner_rays_;
};

[[nodiscard]] std::uint8_t linearToSrgb8(float linear);

/// Lens parameters as JSON: {"model": "brown-conrady", fx, fy, cx, cy, k1, k2, k3, p1, p2} or
/// {"model": "fisheye", f, cx, cy, k1, k2, k3, k4, max_theta_deg}.
[[nodiscard]] nlohmann::json toJson(const lens::Lens& l);
[[nodiscard]] Expected<lens::Lens> lensFromJson(const nlohmann::json& j);

// ---- Ground truth (docs/rig.md "Ground truth") ----

inline constexpr const char* kGroundTruthJson = "ground-truth.json";
inline constexpr const char* kGroundTruthFormat = "relcam.sim-ground-truth";
inline constexpr int kGroundTruthSchemaVersion = 1;

struct GroundTruthShot {
  std::size_t index = 0;
  std::string file;
  MountPose axes;  ///< the head's true axis angles (capture.json "truth")
  CameraPose pose;
};

struct GroundTruth {
  int width = 0;
  int height = 0;
  lens::Lens lens;
  Kinematics kinematics;
  NearGeometry near;
  nlohmann::json render;  ///< image-formation options (informative)
  std::vector<GroundTruthShot> shots;
};

/// Ground truth for the given shots (their `truth` poses; shots without one are skipped).
[[nodiscard]] GroundTruth makeGroundTruth(const SimScene& scene,
                                          const std::vector<ShotRecord>& shots);
[[nodiscard]] nlohmann::json toJson(const GroundTruth& g);
[[nodiscard]] Expected<GroundTruth> groundTruthFromJson(const nlohmann::json& j);
/// Reads the capture set in `dir` and writes dir/ground-truth.json atomically.
[[nodiscard]] Expected<void> writeGroundTruth(const SimScene& scene,
                                              const std::filesystem::path& dir);
[[nodiscard]] Expected<GroundTruth> readGroundTruth(const std::filesystem::path& dir);

}  // namespace relcam::rig
