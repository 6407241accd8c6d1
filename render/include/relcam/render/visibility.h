#pragma once
// The visible-region planner (issue 7; docs/planning.md): which source directions a job's frames
// sample, and the panorama resolution at which the panorama is never the limiting factor
// (design.md, "Model only what a scene needs").
//
// Per frame, the output image is tiled into quads of pixel corners; each corner's view
// direction goes through the map the renderer uses (makeGpuTable + evalGpuTable: the shader's
// CPU mirror, or the closed form for flat space). A quad whose source corners lie farther apart
// than the target spacing, or whose centre departs from the corners' mean by more than a
// quarter of it, is split (down to `max_depth` levels). Each leaf's corners are marked with a
// radius: the leaf's own source diameter (any point between the corners lies within it) plus
// the filter's reach (`filter_support_px` times the local source size of an output pixel) plus
// the calibration margin. A leaf that straddles a status edge at which the map diverges (the
// shadow of a hole, where theta_src grows without bound and the rays near it see every
// direction of their plane) marks the whole sphere; one that straddles a jump edge (the warp's
// blind cone) marks its escaped corners. Rays that are captured or trapped sample nothing.
//
// Magnification: per leaf, the map's Jacobian by differences across the leaf gives the source
// angle per output pixel along its minor axis, sigma_min; the magnification is 1 / sigma_min
// output pixels per source radian. The panorama's equirectangular texel (2 pi / W at the
// equator, also the cube face's centre texel) must not exceed sigma_min / k over all but 5% of
// each frame's area (`magnification_percentile`; a caustic's magnification is unbounded over a
// vanishing area):
//   W = 2 pi k x that magnification, rounded up to a multiple of 64 and clamped to max_width,
// k = texels_per_footprint, by default from each frame's filter (texelsPerFootprint). k = 1 (a
// texel per footprint) still lost 1.2 dB against twice the width in the resolution test
// (bilinear reconstruction attenuates detail near its own Nyquist limit); k = 1.5 loses none
// measurable for filters of up to 2 x 2 samples a pixel, but renders of 4 x 4 samples, which
// come close to the pixel's box, lost up to 4.6 dB at it against twice the width
// (bench/SCENE.md): they get k = 3 (docs/planning.md).

#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/common/sphere_mask.h"
#include "relcam/render/keyframes.h"
#include "relcam/render/pipeline.h"

namespace relcam::render {

struct VisibilityOptions {
  int mask_width = 1440;                ///< mask cells around the equator (0.25 deg)
  double calibration_margin_deg = 0.5;  ///< added to every marked direction
  /// How far the filter reads beyond a pixel, in output pixels (footprint taps and mip levels
  /// reach about one pixel's footprint past the pixel).
  double filter_support_px = 1.0;
  /// Target source spacing between neighbouring samples (rad); 0: the mask's cell angle.
  double spacing_rad = 0.0;
  int max_depth = 6;        ///< a quad is split at most this many times
  int initial_step_px = 0;  ///< quad size in pixels before splitting; 0: from the spacing
  int max_width = 32768;    ///< the recommended panorama width is clamped to this
  /// k: panorama texels per output pixel's minor axis; 0: each frame's texelsPerFootprint.
  double texels_per_footprint = 0.0;
  /// The panorama is sized for this fraction of each frame's area, by magnification (1: the
  /// largest). At a caustic (a fold of the map: the Einstein ring, the blind cone's rim) the
  /// magnification is unbounded over a vanishing area; sizing for it would ask for the clamp.
  double magnification_percentile = 0.95;
  int magnification_width = 72;  ///< grid of the per-region magnification (5 deg cells)
};

struct Visibility {
  SphereMask mask;           ///< every source direction the frames sample, dilated by the margins
  bool full_sphere = false;  ///< a diverging edge was seen: the whole sphere is needed
  double coverage = 0.0;     ///< mask.coverage()
  /// Largest magnification over the frames, output pixels per source radian, and where.
  double max_magnification = 0.0;
  Vec3 max_magnification_source = Vec3::UnitX();
  int max_magnification_frame = 0;
  /// Per region of the source sphere: an equirectangular grid (magnification_width x half)
  /// of the largest magnification of the output pixels whose source falls in the cell (0: none).
  std::vector<double> magnification;
  int magnification_width = 0;
  /// The magnification the width is sized for: the largest of the frames' area percentiles.
  double sizing_magnification = 0.0;
  int recommended_width = 0;          ///< equirect panorama width (height = width / 2)
  double texels_per_footprint = 0.0;  ///< the largest k of the frames'
  bool width_clamped = false;
  /// The whole sphere was needed, which stops the scan: the width is sized from the frames and
  /// rows scanned until then (the first frame's rows up to the shadow's rim, say).
  bool width_from_partial_scan = false;
  std::size_t frames = 0, samples = 0, escaped = 0;
  double largest_radius_rad = 0.0;  ///< largest marking radius used (margins included)
  double ms = 0.0;
  [[nodiscard]] nlohmann::json summaryJson() const;  ///< everything but the mask and grid
};

/// The frames of `relcam render`: one frame (`frames` = 0 or 1 without keys) or `frames` frames
/// at t = k / (frames - 1) with the keyframes applied, exactly as the sequence renders them.
[[nodiscard]] Expected<std::vector<FrameRenderer::Frame>> sequenceFrames(
    const FrameRenderer::Frame& base, const Keyframes* keys, int frames);

/// Panorama texels per output pixel's footprint that a filter needs: 1.5 for nearest, bilinear,
/// trilinear, footprint and ss2 (their own sampling error hides a finer panorama's gain), 3 for
/// ssN with N >= 3.
[[nodiscard]] double texelsPerFootprint(const FilterSpec& filter);

/// The equirectangular width at which one texel (2 pi / W) is no larger than 1 / magnification:
/// a multiple of 64, at least 256, clamped to `max_width` (clamped set when it was).
[[nodiscard]] int panoramaWidthFor(double magnification, int max_width, bool* clamped = nullptr);

[[nodiscard]] Expected<Visibility> computeVisibility(
    const std::vector<FrameRenderer::Frame>& frames, const VisibilityOptions& options = {});

/// Evaluates a frame's view directions through the renderer's map (GPU table; closed form for
/// flat space): what computeVisibility samples. Built once per frame.
class FrameMap {
 public:
  [[nodiscard]] static Expected<FrameMap> make(const FrameRenderer::Frame& frame);
  /// Source of the continuous pixel position (x, y); status kTrapped outside a fisheye circle.
  [[nodiscard]] SourceSample at(double x, double y) const;
  /// cos theta_obs (after the boost) of the pixel position, and whether it has a ray at all.
  [[nodiscard]] std::optional<double> cosine(double x, double y) const;
  [[nodiscard]] const GpuTable& table() const { return table_; }
  [[nodiscard]] const FrameRenderer::Frame& frame() const { return frame_; }

 private:
  FrameMap(const FrameRenderer::Frame& frame, GpuTable table);
  FrameRenderer::Frame frame_;
  GpuTable table_;
  MetricFrame metric_frame_;
  Mat3 to_world_;
};

}  // namespace relcam::render
