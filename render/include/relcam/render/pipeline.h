#pragma once
// One frame from start to end: the panorama (a file or procedural), the map's GPU table sized
// to the error budget, and a backend (OpenGL through OSMesa or EGL, or the CPU reference).

#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "relcam/physics/aberration.h"
#include "relcam/physics/lut.h"
#include "relcam/render/camera.h"
#include "relcam/render/cpu_renderer.h"
#include "relcam/render/cube_map.h"
#include "relcam/render/gl_backend.h"
#include "relcam/render/image.h"
#include "relcam/render/panorama.h"
#include "relcam/render/tables.h"
#include "relcam/render/view_map.h"

namespace relcam::render {

/// A panorama source: an image file (equirectangular, or a cube map in one of cube_map.h's
/// layouts), or "grid" / "grid:WIDTH" (the test grid) or "directions" (RGB = direction; exact,
/// for geometry checks).
struct PanoramaSource {
  std::string spec;
  Image equirect;      ///< empty for "directions" and cube maps
  bool exact = false;  ///< procedural content evaluated per direction
  GridSpec grid;
  bool is_grid = false;
  PanoramaLayout layout = PanoramaLayout::kEquirect;  ///< the file's layout
  /// A cube-map file's faces (the renderer's orientation, the file's face size); null otherwise.
  std::shared_ptr<const CubeFaces> faces;
  [[nodiscard]] Rgba sample(const Vec3& d) const;
  [[nodiscard]] CubeFaces cube(int face_size) const;
  /// Face size for the GL backend: width/4 of the equirect, a cube map's own (1024 for exact
  /// content).
  [[nodiscard]] int faceSize() const;
};
[[nodiscard]] Expected<PanoramaSource> loadPanoramaSource(const std::string& spec);

/// The direction budget (rad) for `budget_px` output pixels of `camera`.
[[nodiscard]] double cameraBudgetRad(const OutputCamera& camera, double budget_px);

/// The exact map for the CPU reference: the closed form, or for metrics without one an
/// adaptive table at `budget_rad` / 100 (interpolation error far below a pixel; a per-sample
/// ODE solve would cost minutes per frame).
[[nodiscard]] Expected<PolarMap> makeReferenceMap(const physics::MetricParams& params,
                                                  physics::MapMethod method, double budget_rad);

enum class Backend { kGl, kCpu };

/// Renders frames of one panorama with one backend; tables are cached by their parameters.
class FrameRenderer {
 public:
  struct Options {
    Backend backend = Backend::kGl;
    /// GL: the context (createGlContext): auto takes EGL on a GPU, else OSMesa.
    GlPlatform gl_platform = GlPlatform::kAuto;
    int egl_device = -1;         ///< GL on EGL: the device index (-1: automatic)
    int rasterizer_threads = 0;  ///< GL: LP_NUM_THREADS (0: llvmpipe's default)
    int reference_samples = 4;   ///< CPU: N x N samples per pixel
    int cpu_threads = 0;
    std::filesystem::path table_cache_dir;  ///< empty: tables live only in memory
  };
  [[nodiscard]] static Expected<std::unique_ptr<FrameRenderer>> create(PanoramaSource panorama,
                                                                       const Options& options);
  ~FrameRenderer();

  struct Frame {
    ViewSpec view;
    physics::MapMethod method = physics::MapMethod::kAuto;
    FrameSettings settings;
    double budget_px = 0.05;
  };
  struct FrameReport {
    TableReport table;
    FrameTiming timing;
    double total_ms = 0.0;
    std::string backend;
  };
  [[nodiscard]] Expected<Image> render(const Frame& frame, FrameReport* report = nullptr);
  /// Plans the tables of a sequence before its frames render (planSequenceTables): frames that
  /// vary one metric parameter then read a sweep's tables. Deterministic in the frames alone,
  /// so a sequence rendered in parts (resumed, or one range a task) writes the same bytes. The
  /// CPU reference builds its maps per frame and plans nothing.
  [[nodiscard]] Expected<SweepReport> planTables(
      const std::vector<Frame>& frames, const std::function<void(int, int)>& progress = {});
  /// A plan made elsewhere (planSequenceTables; null: none), shared by renderers of one sequence.
  void setTablePlan(std::shared_ptr<const TableSweep> sweep) {
    sweep_ = std::move(sweep);
    cached_key_.clear();
  }
  [[nodiscard]] const PanoramaSource& panorama() const { return panorama_; }
  [[nodiscard]] std::string describeBackend() const;
  /// GL: which context platform was taken and why (for the CPU backend: default, no reason).
  [[nodiscard]] const GlPlatformChoice& glPlatform() const { return platform_; }

 private:
  FrameRenderer(PanoramaSource p, const Options& o) : panorama_(std::move(p)), options_(o) {}
  PanoramaSource panorama_;
  Options options_;
  GlPlatformChoice platform_;
  std::unique_ptr<GlContext> context_;
  std::unique_ptr<GlRenderer> gl_;
  std::shared_ptr<const TableSweep> sweep_;
  std::string cached_key_;
  GpuTable cached_table_;
  TableReport cached_report_;
};

/// What each frame's table depends on (planSequenceTables' input).
[[nodiscard]] std::vector<SequenceFrameKey> sequenceTableKeys(
    const std::vector<FrameRenderer::Frame>& frames);

/// What a frame depends on, as image metadata (metric, axis, boost, camera, filter, budget, map
/// method and table hash, backend, panorama): no times, so a re-render writes the same bytes.
[[nodiscard]] Metadata frameMetadata(const FrameRenderer::Frame& f,
                                     const FrameRenderer::FrameReport& report,
                                     const std::string& panorama);

}  // namespace relcam::render
