#pragma once
// The OpenGL backend: one set of GLSL 4.50 core shaders that run headless in an OSMesa
// context (llvmpipe), headless on an EGL device (a GPU, or Mesa's software device; no X, no
// GBM: docs/egl.md), or in a GLFW window. Per pixel, exactly as design.md's contract says:
// view direction (output camera) -> boost (analytic) -> metric frame -> GPU table (texel
// buffer indexed by cos theta_obs; see view_map.h) -> source direction -> cube-map panorama,
// filtered with the mapping's analytic Jacobian.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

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
  /// Makes it current on this thread (an error when that fails, e.g. an EGL context that is
  /// current on another thread).
  [[nodiscard]] virtual Expected<void> makeCurrent() = 0;
};

/// Headless context through OSMesa (llvmpipe). `rasterizer_threads` > 0 sets LP_NUM_THREADS
/// when the process has not set it (llvmpipe reads it once, at its first context).
[[nodiscard]] Expected<std::unique_ptr<GlContext>> createOsMesaContext(int rasterizer_threads = 0);

/// One device of eglQueryDevicesEXT (EGL_EXT_device_enumeration).
struct EglDevice {
  int index = 0;           ///< position in eglQueryDevicesEXT's list
  bool software = false;   ///< EGL_MESA_device_software: Mesa's llvmpipe, not a GPU
  std::string extensions;  ///< the device's extension string
  std::string drm_node;    ///< its DRM render (or primary) node; empty when it has none
  /// "EGL device 0 (hardware, /dev/dri/renderD128)" or "EGL device 1 (Mesa software)".
  [[nodiscard]] std::string describe() const;
};

/// The EGL devices; an error says why there are none (libEGL without the device extensions,
/// eglQueryDevicesEXT failing, no device at all).
[[nodiscard]] Expected<std::vector<EglDevice>> listEglDevices();

struct EglOptions {
  int device = -1;              ///< index into listEglDevices(); -1: automatic
  bool allow_software = false;  ///< automatic: Mesa's software device when no GPU is present
};

/// The device `options` select from `devices`: the index when one is given (any kind),
/// otherwise the first hardware device, else the first software device when allowed. An error
/// says why none fits (index out of range, only a software device, no device).
[[nodiscard]] Expected<int> pickEglDevice(const std::vector<EglDevice>& devices,
                                          const EglOptions& options);

/// Headless OpenGL 4.5 core context on an EGL device (EGL_EXT_platform_device), surfaceless
/// (EGL_KHR_surfaceless_context) or on a small pbuffer. describe() gives vendor, renderer and
/// version, and which EGL device. Every failure is an error that says why. `rasterizer_threads`
/// as for OSMesa (it matters on the software device only).
[[nodiscard]] Expected<std::unique_ptr<GlContext>> createEglContext(const EglOptions& options = {},
                                                                    int rasterizer_threads = 0);

/// Which context renders headless frames.
enum class GlPlatform {
  kAuto,    ///< EGL when a hardware (GPU) EGL device is present, else OSMesa
  kOsMesa,  ///< OSMesa (llvmpipe), the default on machines without a GPU
  kEgl,     ///< EGL, forced: Mesa's software device is allowed when there is no GPU
};
/// auto | osmesa | egl.
[[nodiscard]] Expected<GlPlatform> parseGlPlatform(std::string_view name);
[[nodiscard]] std::string_view glPlatformName(GlPlatform platform);

/// Which platform was (or will be) used, and why.
struct GlPlatformChoice {
  GlPlatform requested = GlPlatform::kAuto;
  GlPlatform platform = GlPlatform::kOsMesa;  ///< kOsMesa or kEgl, never kAuto
  EglOptions egl;                             ///< with kEgl: the device rule
  std::string reason;
  /// "egl (auto: EGL device 0 (hardware, /dev/dri/renderD128) is a GPU)".
  [[nodiscard]] std::string describe() const;
};

/// The selection rule without creating anything (`devices`: listEglDevices()'s answer).
/// kOsMesa: OSMesa. kEgl: EGL, device `egl_device` or automatic with software allowed.
/// kAuto: EGL on the device `pickEglDevice` chooses with software not allowed (with
/// `egl_device` >= 0: that device, if it is hardware), else OSMesa; the reason says which
/// device, or why none (the EGL error, or only Mesa's software device).
[[nodiscard]] GlPlatformChoice chooseGlPlatform(GlPlatform requested,
                                                const Expected<std::vector<EglDevice>>& devices,
                                                int egl_device = -1);

struct GlContextOptions {
  int rasterizer_threads = 0;  ///< LP_NUM_THREADS for llvmpipe (0: its default)
  int egl_device = -1;         ///< EGL device index (-1: automatic)
};

/// A headless context on `platform` (chooseGlPlatform over listEglDevices()). Under kAuto an
/// EGL device that fails (no GL 4.5, a broken driver) falls back to OSMesa, and the reason
/// says so; kEgl and kOsMesa fail instead. `choice`, when given, receives what was used.
[[nodiscard]] Expected<std::unique_ptr<GlContext>> createGlContext(
    GlPlatform platform, const GlContextOptions& options = {}, GlPlatformChoice* choice = nullptr);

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
