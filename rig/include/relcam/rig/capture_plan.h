#pragma once
// CapturePlan: where the head points for each shot.
//
// A full-sphere plan is a grid of rows of constant pitch from the nadir (-90) to the zenith
// (+90), one shot at each pole. A frame of the lens' field of view shrunk by (1 - overlap)
// is the "effective" frame; the grid is laid out so that the effective frames cover every
// direction of the sphere (tests check this by sampling), hence neighbouring real frames share
// at least `overlap` of their field of view. The row spacing is at most the effective vertical
// field (and horizontal, so a pole shot covers its cap); in each row the yaw step is twice the
// narrowest half-width that the effective frame covers over the row's band of latitudes.
// A region plan covers a yaw/pitch box instead. A mask plan (PlanRequest::mask, the visible
// region of a job: render/visibility.h) keeps only the full-sphere grid's shots whose effective
// frame comes within reach of a masked cell, so every masked direction stays inside at least
// one kept effective frame (docs/planning.md). Shots are ordered as a serpentine (yaw
// ascending, then descending on the next row; a pole shot takes its neighbour's yaw) and each
// dolly stop reverses the previous one's order, so the head never sweeps back across a row.
// Angles in degrees, conventions of common/sphere.h (yaw positive turning right).

#include <Eigen/Core>
#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere_mask.h"
#include "relcam/rig/mount.h"

namespace relcam::rig {

/// A yaw/pitch box, degrees. yaw_min < yaw_max (span up to 360), -90 <= pitch_min < pitch_max
/// <= 90.
struct Region {
  double yaw_min_deg = -180.0;
  double yaw_max_deg = 180.0;
  double pitch_min_deg = -90.0;
  double pitch_max_deg = 90.0;
};

struct PlanRequest {
  double hfov_deg = 60.0;        ///< lens horizontal field of view (pinhole), (0, 180)
  double vfov_deg = 45.0;        ///< lens vertical field of view, (0, 180)
  double overlap = 0.25;         ///< fraction of the field shared by neighbours, [0, 0.9]
  std::optional<Region> region;  ///< nullopt: the full sphere
  /// The directions to cover (not with `region`): the full-sphere grid's shots that reach it.
  std::optional<SphereMask> mask;
  std::vector<double> dolly_stops_mm;  ///< empty: one stop, no dolly move
};

struct PlannedShot {
  std::size_t index = 0;  ///< position in the capture order
  std::size_t stop = 0;   ///< dolly stop index
  std::optional<double> dolly_mm;
  double yaw_deg = 0.0;
  double pitch_deg = 0.0;
  int row = 0;  ///< row within the stop, from the lowest pitch
};

class CapturePlan {
 public:
  static Expected<CapturePlan> make(const PlanRequest& request);
  /// Rebuilds a plan from its JSON (capture.json "plan"); the shots are recomputed and must
  /// match the stored ones.
  static Expected<CapturePlan> fromJson(const nlohmann::json& j);

  [[nodiscard]] const std::vector<PlannedShot>& shots() const { return shots_; }
  [[nodiscard]] const PlanRequest& request() const { return request_; }
  [[nodiscard]] std::size_t stopCount() const;
  [[nodiscard]] nlohmann::json toJson() const;
  /// Head travel in degrees: the sum over moves of the larger axis change (pan and tilt move
  /// at once), from the first shot.
  [[nodiscard]] double travelDeg() const;
  /// Shots of the full-sphere plan with the same lens and stops (what a mask plan saves on).
  [[nodiscard]] std::size_t fullSphereShotCount() const { return full_sphere_shots_; }
  /// Fails naming the first shot the mount cannot reach.
  [[nodiscard]] Expected<void> checkLimits(const MountLimits& limits) const;

 private:
  PlanRequest request_;
  std::vector<PlannedShot> shots_;
  std::size_t full_sphere_shots_ = 0;
};

/// A simple capture-time model (docs/planning.md): per shot, the move from the previous shot
/// (pan, tilt and dolly at once at constant speed, acceleration ignored), the settle time and
/// the time to expose, read out and store a frame.
struct CaptureTimeModel {
  double pan_deg_per_s = 60.0;   ///< > 0
  double tilt_deg_per_s = 60.0;  ///< > 0
  double dolly_mm_per_s = 20.0;  ///< > 0
  double settle_s = 0.3;         ///< rig config settle_ms
  double shot_s = 0.2;           ///< exposure, readout and write
};

/// Predicted capture time of a plan, seconds (the first shot is reached from its own pose).
[[nodiscard]] double estimateCaptureSeconds(const CapturePlan& plan, const CaptureTimeModel& m);

/// `n` stops evenly from `a_mm` to `b_mm` inclusive (n = 1: a_mm).
[[nodiscard]] Expected<std::vector<double>> dollyStops(int n, double a_mm, double b_mm);

/// Parses "YAW_MIN:YAW_MAX:PITCH_MIN:PITCH_MAX" (degrees).
[[nodiscard]] Expected<Region> parseRegion(std::string_view text);

/// Whether world direction `dir` falls inside a pinhole frame of the given field of view
/// looking at (yaw, pitch) with zero roll.
[[nodiscard]] bool frameContains(double yaw_deg, double pitch_deg, double hfov_deg, double vfov_deg,
                                 const Eigen::Vector3d& dir);

/// Vertical field of view of a pinhole with horizontal field `hfov_deg` and the given aspect.
[[nodiscard]] double verticalFov(double hfov_deg, int width, int height);

/// The equirectangular width at which a pinhole lens of `hfov_deg` over `width_px` pixels puts
/// one texel per pixel at its centre: ceil(2 pi f), f = width_px / 2 / tan(hfov / 2) (the
/// stitch's default width, before its clamp).
[[nodiscard]] int lensPanoramaWidth(double hfov_deg, int width_px);
/// The widest horizontal field of view at which a lens of `width_px` pixels resolves an
/// equirectangular panorama `panorama_width` wide (the inverse of lensPanoramaWidth).
[[nodiscard]] double hfovForPanoramaWidth(int panorama_width, int width_px);

}  // namespace relcam::rig
