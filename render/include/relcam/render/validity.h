#pragma once
// Validity of the image-based approximation (paper section 3; issue 7; docs/planning.md
// section 6). A panorama records the light that arrives at one point from every direction, as
// if the scene were at infinity. Two things make a near object land elsewhere than the render
// puts it:
//
// (a) The curved region. The render sends the ray the observer sees at theta_obs out along its
//     asymptotic direction theta_src, but the ray's asymptote does not pass through the
//     observer: it misses it by s (metric units), so an object at distance D along it is seen
//     off by atan(s / D) from where the panorama, shot at the observer's place, records it.
//     Per metric, in the plane of the axis and the ray, with the observer at the tetrad the
//     table uses:
//       Minkowski      s = 0 (no curved region: a boost only changes directions);
//       Schwarzschild  s = |b - r sin theta_src|, b = r sin theta_obs / sqrt(1 - 2/r) the impact
//                      parameter a static observer at r sees at theta_obs (exact: the asymptote
//                      is the line of moment b about the hole, the observer's moment about it is
//                      r sin theta_src);
//       Kerr, on axis  the same with b = (r^2 + a^2) sin theta_obs / sqrt(Delta) and the observer
//                      at sqrt(r^2 + a^2) from the centre (Delta = r^2 - 2r + a^2; exact at a = 0,
//                      an estimate otherwise);
//       Alcubierre     s = (R + 2/sigma) |sin(theta_src - theta_obs)|: the ray runs straight from
//                      the centre to the wall and leaves it bent (a bound: the wall's thickness
//                      is taken as 2/sigma).
//     The largest s over the rays the frames see, times the metric's unit of length in metres
//     (`unit_m`: M, or the length the warp's R is measured in), over the scene depth.
// (b) The rig. A capture whose optical centre sits `centre_offset_mm` from the head's rotation
//     centre (what calibration left, or what the stitch could not remove) records an object at
//     depth D up to atan(offset / D) off.
// Either angle becomes output pixels through the mapping's magnification (output pixels per
// source radian: 1 / the smaller singular value of the map's Jacobian at a pixel, by differences
// one pixel across). The job's figure uses the 95th percentile over a grid of every frame's
// pixels: at a caustic (the rim of a hole's shadow, the Einstein ring) the magnification grows
// without bound over a vanishing part of the image, so the largest is reported beside it, not
// used. rigParallaxPxAt takes one direction's region of render/visibility.h instead.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere.h"
#include "relcam/physics/metric_params.h"
#include "relcam/render/pipeline.h"
#include "relcam/render/visibility.h"

namespace relcam::render {

struct ParallaxInputs {
  double scene_depth_m = 0.0;     ///< the nearest scene object's distance from the observer, > 0
  double centre_offset_mm = 0.0;  ///< the capture's optical centre from the rotation centre, >= 0
  double unit_m = 0.0;            ///< the metric's unit of length in metres; 0: unknown
  double max_parallax_px = 1.0;   ///< above this the job is warned (or refused when strict)
};

struct ParallaxEstimate {
  ParallaxInputs inputs;
  /// Output pixels per source radian over the sampled pixels: the 95th percentile (used) and
  /// the largest (at a caustic it is unbounded).
  double magnification = 0.0;
  double magnification_max = 0.0;
  std::size_t pixels = 0;  ///< sampled pixels whose ray escaped
  double rig_rad = 0.0, rig_px = 0.0;
  /// Largest distance between the observer and an escaping ray's asymptote (metric units), and
  /// the viewing angle where it is reached.
  double asymptote_offset = 0.0;
  double asymptote_theta_obs = 0.0;
  bool flat = false;          ///< every frame is flat space: there is no curved region
  bool curved_known = false;  ///< unit_m given (else curved_rad and curved_px are 0)
  double curved_rad = 0.0, curved_px = 0.0;
  [[nodiscard]] double totalPx() const { return rig_px + curved_px; }
  /// For an estimate made on frames scaled down by 1 / factor (the same fields of view): the
  /// pixel figures of the full-size frames.
  void scaleOutput(double factor) {
    magnification *= factor;
    magnification_max *= factor;
    rig_px *= factor;
    curved_px *= factor;
  }
  [[nodiscard]] bool exceeds() const { return totalPx() > inputs.max_parallax_px; }
  /// One line each for the rig and the curved region, with the numbers.
  [[nodiscard]] std::vector<std::string> describe() const;
  [[nodiscard]] nlohmann::json toJson() const;
};

/// s of (a) above for one ray: the distance, in metric units, between the observer and the
/// asymptote of the ray it sees at theta_obs that escapes towards theta_src (unwrapped).
[[nodiscard]] double asymptoteOffset(const physics::MetricParams& p, double theta_obs,
                                     double theta_src);

/// The estimate for a job's frames: a 49 x 28 grid of each frame's pixels.
[[nodiscard]] Expected<ParallaxEstimate> estimateParallax(
    const std::vector<FrameRenderer::Frame>& frames, const ParallaxInputs& in);

/// The rig's parallax (b) in output pixels for a scene point in one source direction, through
/// the magnification of that direction's region (0 where no frame samples it).
[[nodiscard]] double rigParallaxPxAt(const Visibility& vis, const Vec3& source_direction,
                                     const ParallaxInputs& in);

}  // namespace relcam::render
