#pragma once
// The OpenGL backend: one set of GLSL 4.50 core shaders that run headless in an OSMesa
// context (llvmpipe) or in a GLFW window. Per pixel, exactly as design.md's contract says:
// view direction (output camera) -> boost (analytic) -> metric frame -> GPU table (texel
// buffer indexed by cos theta_obs; see view_map.h) -> source direction -> cube-map panorama,
// filtered with the mapping's analytic Jacobian.

#include <memory>
#include <string>
#include <string_view>

#include "relcam/common/error.h"
#include "relcam/render/camera.h"
#include "relcam/render/image.h"
#include "relcam/render/panorama.h"
#include "relcam/render/view_map.h"

namespace relcam::render {

enum class Filter {
  kNearest = 0,
  kBilinear = 1,    ///< the paper's filter: bilinear on the base level
  kTrilinear = 2,   ///< mipmapped, LOD from the analytic Jacobian (textureGrad)
  kFootprint = 3,   ///< anisotropic: Gaussian-weighted taps along the footprint's major axis
  kSupersample = 4  ///< N x N samples per pixel, each mapped and bilinearly sampled
};

struct FilterSpec {
  Filter filter = Filter::kBilinear;
  int supersample = 2;  ///< N of kSupersample
  int max_taps = 8;     ///< kFootprint: at most this many taps along the major axis
};

/// nearest | bilinear | trilinear | footprint | footprintN (N taps at most) | ssN (N x N).
[[nodiscard]] Expected<FilterSpec> parseFilter(std::string_view name);
[[nodiscard]] std::string filterName(const FilterSpec& f);

/// A current OpenGL 4.5 core context with its functions loaded.
class GlContext {
 public:
  virtual ~GlContext() = default;
  [[nodiscard]] virtual std::string describe() const = 0;  ///< renderer and version strings
  virtual void makeCurrent() = 0;
};

/// Headless context through OSMesa (llvmpipe). `rasterizer_threads` > 0 sets LP_NUM_THREADS
/// when the process has not set it (llvmpipe reads it once, at its first context).
[[nodiscard]] Expected<std::unique_ptr<GlContext>> createOsMesaContext(int rasterizer_threads = 0);

struct FrameSettings {
  OutputCamera camera;
  FilterSpec filter;
  Rgba no_source = Rgba(0, 0, 0, 1);
  double lod_bias = 0.0;
  /// Doppler and gravitational colour shift from freq_ratio (docs/colour.md), off by default;
  /// `searchlight` also scales radiance by ratio^4.
  bool doppler = false, searchlight = true;
};

struct FrameTiming {
  double draw_ms = 0.0, readback_ms = 0.0;
};

class GlRenderer {
 public:
  /// Compiles the shaders in the current context.
  [[nodiscard]] static Expected<std::unique_ptr<GlRenderer>> create();
  ~GlRenderer();
  GlRenderer(const GlRenderer&) = delete;
  GlRenderer& operator=(const GlRenderer&) = delete;

  /// Uploads a cube-map panorama (half floats, or full floats for exact content) and builds
  /// its mipmaps.
  [[nodiscard]] Expected<void> setPanorama(const CubeFaces& faces, bool full_float = false);
  /// The observer: the map (GPU table), axis and boost.
  [[nodiscard]] Expected<void> setView(const GpuTable& table, const ViewSpec& spec);
  /// Draws into an offscreen float framebuffer and reads it back (row 0 at the top).
  [[nodiscard]] Expected<Image> render(const FrameSettings& settings,
                                       FrameTiming* timing = nullptr);
  /// Draws into the currently bound framebuffer (a window), without readback. `flip_rows`:
  /// image row 0 at the framebuffer's bottom (what glReadPixels returns first).
  [[nodiscard]] Expected<void> draw(const FrameSettings& settings, int viewport_w, int viewport_h,
                                    bool flip_rows = false);

  struct Impl;

 private:
  explicit GlRenderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// The fragment shader's source (for documentation and tests).
[[nodiscard]] std::string_view fragmentShaderSource();

}  // namespace relcam::render
